"""The report's header, table of contents and its one way of writing a figure with a unit
(``sea_fmu.report.text``)."""

import datetime as dt
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from sea_fmu import __version__
from sea_fmu.report.text import (
    anchor,
    contents_lines,
    git_commit,
    header_lines,
    machine_text,
    quantity,
)

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("x, unit, kw, text", [
    (-3.3e-12, "s", {}, "-3.3 ps"),             # the identified delay's error (was -3.3e-09 ms)
    (-2.5e-12, "s", {"signed": True}, "-2.5 ps"),
    (0.0015, "s", {"signed": True}, "+1.5 ms"),
    (1.5, "s", {}, "1.5 s"),
    (12.16e3, "Hz", {"digits": 4}, "12.16 kHz"),
    (999.96e-6, "s", {}, "1 ms"),                # rounding carries to the next prefix
    (-1.29e-4, "N.m.s/rad", {"digits": 3}, "-129 µN.m.s/rad"),
    (1e-20, "s", {}, "< 1 fs"),
    (0.0, "s", {"signed": True}, "0 s"),
    (0.0046, "%", {"signed": True}, "+0.46 %"),  # a fraction, written in %
    (-4.8e-8, "%", {"signed": True}, "-48 ppb"),  # was -4.8e-06 %
    (2.5e-5, "%", {}, "25 ppm"),
    (1e-13, "%", {}, "< 1 ppb"),
    (float("nan"), "s", {}, "n/a"),
    (float("inf"), "%", {}, "n/a"),
])
def test_quantity(x, unit, kw, text):
    assert quantity(x, unit, **kw) == text


def test_contents_link_the_github_anchors():
    titles = ["The design (Section III-A)",
              "Closing the hardware loop: identify a rig, redesign, verify"]
    assert anchor(titles[0]) == "the-design-section-iii-a"
    assert contents_lines(titles) == [
        "## Contents", "",
        "- [The design (Section III-A)](#the-design-section-iii-a)",
        "- [Closing the hardware loop: identify a rig, redesign, verify]"
        "(#closing-the-hardware-loop-identify-a-rig-redesign-verify)", ""]


def test_header_says_date_version_commit_and_machine():
    now = dt.datetime(2026, 12, 22, 4, 30, 5, tzinfo=dt.UTC)
    lines = header_lines("A report", now)
    assert lines[:3] == ["# A report", "", "- Date: 2026-12-22 04:30:05 UTC"]
    assert lines[3] == f"- sea-fmu: {__version__}"
    assert lines[4] == f"- Commit: {git_commit()}"
    assert lines[5] == f"- Machine: {machine_text()}"
    assert f"{os.cpu_count()} CPU" in machine_text()


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(),
                    reason="not run from a git checkout")
def test_the_commit_of_a_checkout():
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    got = git_commit(ROOT)
    assert re.fullmatch(r"[0-9a-f]{40}( \(modified\))?", got)
    assert got.split()[0] == head


def test_not_a_checkout(tmp_path):
    (tmp_path / "sea_fmu").mkdir()    # a copy of the package without .git
    assert git_commit(tmp_path) == "not a checkout"
    (tmp_path / ".git").mkdir()       # a .git that git does not accept
    assert git_commit(tmp_path) == "not a checkout"


@pytest.mark.skipif(shutil.which("git") is None, reason="no git")
def test_a_folder_inside_another_repository_is_not_a_checkout(tmp_path):
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    inner = tmp_path / "site-packages"
    (inner / "sea_fmu").mkdir(parents=True)
    (inner / ".git").mkdir()
    assert git_commit(inner) == "not a checkout"
