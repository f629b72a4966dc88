"""``sea-fmu report`` from short runs: it builds, and its numbers are the library's."""

import json

import numpy as np
import pytest

from sea_fmu.analysis.loop import bandwidth
from sea_fmu.core.impedance import compensator, largest_passive_stiffness
from sea_fmu.core.synthesis import design_two_dof
from sea_fmu.report.paper import PAPER_C1, PAPER_C2, build_report

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    numbers = build_report(out, quick=True)
    return out, numbers


def test_report_files(report):
    out, _ = report
    text = (out / "report.md").read_text()
    for name in ("bode.png", "noise.png", "stiffness.png", "pulse.png", "passivity.png",
                 "tradeoff.png", "robustness.png", "robustness_sensitivity.png"):
        assert (out / name).stat().st_size > 1000
        assert f"]({name})" in text
    for title in ("Fig. 10", "Fig. 9", "Figs. 8 and 11", "Fig. 12", "passivity", "trade-off",
                  "robustness to model mismatch"):
        assert title in text
    assert json.loads((out / "numbers.json").read_text())
    assert not list(out.parent.glob(".report-*"))  # no temp folder left behind


def test_design_numbers_are_the_library_s(report):
    _, n = report
    d = design_two_dof()
    pairs = [(d.C1.num, PAPER_C1["num"]), (d.C1.den, PAPER_C1["den"]),
             (d.C2.num, PAPER_C2["num"]), (d.C2.den, PAPER_C2["den"])]
    worst = max(abs(a / b - 1) for ours, paper in pairs for a, b in zip(ours, paper, strict=True))
    assert n["The 2-DOF design beside the paper"]["max_coefficient_difference"] == \
        pytest.approx(worst, rel=1e-12)
    assert worst < 0.01  # within 1 % of the paper's print
    theory = n["Fig. 10: closed-loop frequency response, theory and co-simulation"]["theory"]
    assert theory["bandwidth_hz"] == pytest.approx(bandwidth(d.G1)[0] / (2 * np.pi))


def test_cosim_bandwidth_close_to_theory(report):
    _, n = report
    sec = n["Fig. 10: closed-loop frequency response, theory and co-simulation"]
    assert sec["chirp_wide"]["bandwidth_hz"] == pytest.approx(sec["theory"]["bandwidth_hz"],
                                                              rel=0.01)


def test_stiffness_table_matches_theory(report):
    _, n = report
    sec = n["Figs. 8 and 11: impedance rendering"]
    for name, row in sec.items():
        if isinstance(row, dict) and "cosim" in row:
            assert row["cosim"] == pytest.approx(row["theory"], rel=0.01), name
    # the improved compensator beats the paper's across 0.2..1.4 K_s
    assert sec["worst_error"]["inverse"] < sec["worst_error"]["compensated"]


def test_passivity_numbers_are_the_library_s(report):
    _, n = report
    d = design_two_dof()
    largest = n["Beyond the paper: passivity of the rendered impedance"]["largest_passive_ratio"]
    expected = largest_passive_stiffness(d, compensator(d, 0), 3 * d.sea.K_s, n=121) / d.sea.K_s
    assert largest["paper C_L = G2"] == pytest.approx(expected)


def test_noise_comparison(report):
    _, n = report
    sec = n["Fig. 9: 2-DOF vs PI with noise on the torque feedback"]
    assert sec["pi"]["command_noise_std"] > 100 * sec["two_dof"]["command_noise_std"]
    for k in ("two_dof", "pi"):
        assert sec[k]["command_noise_std"] == pytest.approx(sec[k]["command_noise_theory"],
                                                            rel=0.1)


def test_header_and_contents(report):
    """The header says date, version, commit and machine; the contents link every section
    in order; no figure is written as a tiny number in a large unit (e.g. -3.3e-09 ms)."""
    import re

    from sea_fmu import __version__
    from sea_fmu.report.text import anchor, git_commit

    out, _ = report
    text = (out / "report.md").read_text()
    lines = text.splitlines()
    assert lines[0].startswith("# sea-fmu report")
    assert re.fullmatch(r"- Date: \d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", lines[2])
    assert lines[3] == f"- sea-fmu: {__version__}"
    assert lines[4] == f"- Commit: {git_commit()}"
    assert lines[5].startswith("- Machine: ") and "CPU" in lines[5]
    sections = [ln[3:] for ln in lines if ln.startswith("## ") and ln != "## Contents"]
    assert len(sections) >= 9
    start = lines.index("## Contents")
    assert lines[start + 2:start + 2 + len(sections)] == [f"- [{t}](#{anchor(t)})"
                                                          for t in sections]
    assert not re.search(r"\de-\d+ (ms|%)", text)
    t_d = next(ln for ln in lines if ln.startswith("| T_d |"))
    assert re.search(r"\| (< 1 fs|[-+]?[\d.]+ [fpnµm]?s) \|$", t_d), t_d
