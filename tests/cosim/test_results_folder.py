"""Results folders replaced whole (sea_fmu.cosim.results_folder, issue 26 item 4).

The folder operations alone (the swap, what a failure keeps, the clean-up after a kill,
what is refused), then ``sea-fmu run`` in a subprocess: a re-run leaves exactly the new
results, a SIGTERM mid-run leaves the old folder as it was, and an ``--out`` that is a
file, inside a file or holding other files is exit 2 naming it for run, sweep, report and
identify.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sea_fmu.cosim.results_folder import (
    OutputError,
    Staging,
    check_out,
    incomplete_path,
    temp_prefix,
)

ROOT = Path(__file__).resolve().parents[2]
SINE = ROOT / "scenarios" / "load_fixed_sine.yaml"
SWEEP = ROOT / "scenarios" / "robustness.yaml"
CLI = [sys.executable, "-m", "sea_fmu.cli"]


def tree(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder``: relative path -> content."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def old_results(out: Path) -> dict[str, bytes]:
    """A previous run's results with a sweep's folder nested in them."""
    (out / "sweep").mkdir(parents=True)
    (out / "two_dof.csv").write_text("time\n0.0\n")
    (out / "two_dof.parquet").write_bytes(b"PAR1")
    (out / "metrics.json").write_text("{}\n")
    (out / "sweep" / "rows.jsonl").write_text("journal\n")
    (out / "sweep" / "sweep.csv").write_text("sample\n")
    return tree(out)


def hidden(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


# ----------------------------------------------------------------------------- the folder


def test_commit_replaces_the_folder_whole_and_keeps_nested_results(tmp_path):
    out = tmp_path / "res"
    old_results(out)
    incomplete_path(out).mkdir()
    (incomplete_path(out) / "metrics.json").write_text("older failure\n")
    with Staging(out) as new:
        (new.path / "pi.csv").write_text("time\n1.0\n")
        (new.path / "metrics.json").write_text('{"new": 1}\n')
        assert new.commit() == out
    assert tree(out) == {"metrics.json": b'{"new": 1}\n', "pi.csv": b"time\n1.0\n",
                         "sweep/rows.jsonl": b"journal\n", "sweep/sweep.csv": b"sample\n"}
    assert not incomplete_path(out).exists()  # the older failure's results: superseded
    assert hidden(tmp_path) == []


def test_keep_after_a_failure_leaves_the_old_folder_and_fills_incomplete(tmp_path):
    out = tmp_path / "res"
    before = old_results(out)
    with Staging(out) as new:
        (new.path / "two_dof.csv").write_text("new\n")
        assert new.keep() == incomplete_path(out)
    assert tree(out) == before
    assert tree(incomplete_path(out)) == {"two_dof.csv": b"new\n"}
    assert hidden(tmp_path) == []


def test_keep_goes_into_out_when_it_held_no_results(tmp_path):
    out = tmp_path / "res"
    (out / "sweep").mkdir(parents=True)
    (out / "sweep" / "rows.jsonl").write_text("journal\n")  # another command's, nested
    with Staging(out) as new:
        (new.path / "metrics.json").write_text("partial\n")
        assert new.keep() == out
    assert tree(out) == {"metrics.json": b"partial\n", "sweep/rows.jsonl": b"journal\n"}
    assert not incomplete_path(out).exists()


def test_keep_of_nothing_leaves_everything_as_it_was(tmp_path):
    out = tmp_path / "res"
    before = old_results(out)
    with Staging(out) as new:
        assert new.keep() is None
    assert tree(out) == before and not incomplete_path(out).exists()
    assert hidden(tmp_path) == []


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_swap_killed_between_its_renames_is_undone_by_the_next_check(tmp_path):
    """SIGKILL after the old folder went aside and before the new one came in: --out is
    missing; the next command puts the old folder back. Killed after moving a nested
    sweep into the new folder: it goes back into --out. The rest of the dead process's
    folders are removed."""
    out = tmp_path / "res"
    dead = dead_pid()
    old = tmp_path / f"{temp_prefix(out, 'old')}{dead}-x"
    old_results(old)
    new = tmp_path / f"{temp_prefix(out, 'new')}{dead}-y"
    (new / "ident").mkdir(parents=True)
    (new / "ident" / "params.json").write_text("{}\n")
    (new / "half.csv").write_text("x\n")
    assert check_out(out) == out.resolve()
    assert sorted(tree(out)) == ["ident/params.json", "metrics.json", "sweep/rows.jsonl",
                                 "sweep/sweep.csv", "two_dof.csv", "two_dof.parquet"]
    assert hidden(tmp_path) == []


@pytest.mark.parametrize(("make", "culprit"), [
    (lambda out: (out / "notes.txt").write_text("mine"), "notes.txt"),
    (lambda out: (out / ".git").mkdir(), ".git"),
    (lambda out: ((out / "src").mkdir(), (out / "src" / "model.c").write_text("")),
     "src/model.c"),
    (lambda out: (out / "metrics.json").mkdir(), "metrics.json (a folder"),
], ids=["a-text-file", "a-git-folder", "a-source-tree", "a-folder-for-a-file"])
def test_a_folder_that_holds_what_sea_fmu_does_not_write_is_refused(tmp_path, make, culprit):
    out = tmp_path / "res"
    out.mkdir()
    (out / "a.csv").write_text("x\n")
    make(out)
    before = tree(out)
    with pytest.raises(OutputError, match="sea-fmu did not write") as e:
        Staging(out)
    assert str(out / culprit) in str(e.value)
    assert tree(out) == before and hidden(tmp_path) == []


def test_what_sea_fmu_leaves_behind_is_not_foreign(tmp_path):
    """Files a killed writer left (``.sweep.csv.tmp-<pid>``, ``.params.json.<x>.tmp``), a
    sweep's journal the caller reads itself, and results nested two deep are accepted;
    the folder is replaced."""
    out = tmp_path / "res"
    (out / "a" / "b").mkdir(parents=True)
    (out / "a" / "b" / "x_tracking.png").write_bytes(b"png")
    (out / ".sweep.csv.tmp-123").write_text("")
    (out / ".params.json.ab12cd.tmp").write_text("")
    os.mkfifo(out / "rows.jsonl")  # a journal: the sweep's Journal refuses a FIFO itself
    with pytest.raises(OutputError, match="rows.jsonl \\(not a file\\)"):
        check_out(out)
    assert check_out(out, own=("rows.jsonl",)) == out.resolve()
    (out / "rows.jsonl").unlink()
    with Staging(out) as new:
        new.commit()
    assert tree(out) == {} and hidden(tmp_path) == []


# ----------------------------------------------------------------------------- the CLI


def cli(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=ROOT, **kw)


@pytest.mark.slow
def test_a_rerun_leaves_exactly_the_new_results(tmp_path):
    """Two variants, 1.2 s, with Parquet; then one variant, 1.1 s, without: the folder
    holds exactly what the second run writes into a new folder (same bytes), the first
    run's Parquet files and pi.csv are gone, the longer CSV is replaced, and a nested
    sweep folder stays."""
    out, fresh = tmp_path / "res", tmp_path / "fresh"
    first = cli("run", str(SINE), "--native", "--stop-time", "1.2", "--parquet",
                "--no-plots", "--out", str(out))
    assert first.returncode == 0, first.stderr
    assert {"pi.csv", "pi.parquet", "two_dof.csv", "two_dof.parquet"} <= set(os.listdir(out))
    (out / "sweep").mkdir()
    (out / "sweep" / "rows.jsonl").write_text("journal\n")
    args = ["run", str(SINE), "--native", "--stop-time", "1.1", "--variant", "two_dof",
            "--no-plots"]
    again = cli(*args, "--out", str(out))
    assert again.returncode == 0, again.stderr
    alone = cli(*args, "--out", str(fresh))
    assert alone.returncode == 0, alone.stderr
    got = tree(out)
    assert got.pop("sweep/rows.jsonl") == b"journal\n"
    assert got == tree(fresh)
    assert sorted(got) == ["metrics.json", "two_dof.csv", "units.json"]
    assert hidden(tmp_path) == []


@pytest.mark.slow
def test_sigterm_mid_run_leaves_the_old_folder_as_it_was(tmp_path):
    """A paced 60 s run (the signal lands while it steps, once the pacer has said so):
    exit 143, the previous results byte for byte as they were, no hidden folder left;
    the interrupted run's metrics.json (its pacing figures) is in res.incomplete."""
    import json

    out = tmp_path / "res"
    before = old_results(out)
    proc = subprocess.Popen([*CLI, "run", str(SINE), "--native", "--realtime",
                             "--stop-time", "60", "--overrun-budget", "1000", "--variant",
                             "two_dof", "--no-plots", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()  # "realtime: C pacer, ..." once the loop is paced
        assert line.startswith("realtime: C pacer"), line
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)  # the run would last 60 s: the bound
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    assert "interrupted (SIGTERM)" in err and "Traceback" not in err
    assert tree(out) == before
    doc = json.loads((incomplete_path(out) / "metrics.json").read_text())
    assert doc["incomplete"]["failed"]["variant"] == "two_dof"
    assert doc["incomplete"]["failed"]["realtime"]["steps"] > 0
    assert hidden(tmp_path) == []


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A chirp's CSV for identify (1.2 s, native)."""
    folder = tmp_path_factory.mktemp("rec")
    r = cli("run", str(ROOT / "scenarios" / "identify_chirp.yaml"), "--native",
            "--no-plots", "--out", str(folder / "chirp"))
    assert r.returncode == 0, r.stderr
    return next((folder / "chirp").glob("*.csv"))


def command(name: str, out: Path, recorded: Path | None) -> list[str]:
    return {"run": ["run", str(SINE), "--native", "--stop-time", "1.1", "--out", str(out)],
            "sweep": ["sweep", str(SWEEP), "--native", "--samples", "2", "--stop-time", "1.1",
                      "--workers", "1", "--out", str(out)],
            "report": ["report", "--quick", "--native", "--out", str(out)],
            "identify": ["identify", str(recorded), "--scenario",
                         str(ROOT / "scenarios" / "identify_chirp.yaml"), "--no-plots",
                         "--out", str(out)]}[name]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["a-file", "inside-a-file", "holds-other-files"])
@pytest.mark.parametrize("name", ["run", "sweep", "report", "identify"])
def test_an_out_that_cannot_take_results_is_exit_2_naming_it(tmp_path, name, case, request):
    rec = request.getfixturevalue("recorded") if name == "identify" else None
    if case == "holds-other-files":
        target = tmp_path / "mine"
        target.mkdir()
        (target / "thesis.tex").write_text("keep me")
        named = str(target / "thesis.tex")
    else:
        (tmp_path / "afile").write_text("keep me")
        target = tmp_path / "afile" if case == "a-file" else tmp_path / "afile" / "res"
        named = str(target)
    before = tree(tmp_path)
    r = cli(*command(name, target, rec))
    assert r.returncode == 2, r.stderr
    assert named in r.stderr and "Traceback" not in r.stderr
    assert tree(tmp_path) == before and hidden(tmp_path) == []
