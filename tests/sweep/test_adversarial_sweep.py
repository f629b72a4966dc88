"""Adversarial cases for ``sea-fmu sweep``: what a reviewer would try.

* the journal is evidence, not trust: every row of ``rows.jsonl`` checked against the
  sweep on ``--resume`` (sample, variant, values, fields and types, duplicates), damaged
  lines refused with ``file:line`` (the last line cut short by a kill still resumes);
* the fingerprint covers every input the runs read (the ``params:`` file, a table
  file, an FMU given by path, the options), a refusal says what changed, and no worker
  (forked, spawned, Dask) reads those files again after the check;
* swept values are type- and range-checked before any run;
* ``MAX_TOTAL_STEPS`` and ``MAX_SWEEP_RUNS`` bound a sweep before any work;
* the journal and the named files are read as regular files within a size limit.

The sweeps are small (3 samples x 2 variants of a 0.3 s loop, native FMUs). CLI cases
run ``python -m sea_fmu.cli`` in a subprocess and check the exit code, the message and
that there is no traceback; the subprocess timeouts guard against a hang only and are
generous (120 s for a command that takes about 2 s on an idle machine).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from test_sweep import SCENARIO

from sea_fmu.cosim import limits
from sea_fmu.sweep.results import JOURNAL, MAX_LINE_BYTES, JournalError, changes
from sea_fmu.sweep.run import DaskExecutor, LocalExecutor, default_start_method, run_sweep
from sea_fmu.sweep.spec import SweepError, load_sweep

pytestmark = pytest.mark.slow

#: A hang guard for a subprocess, not a measure of speed (see the module docstring).
HANG_GUARD = 120

#: test_sweep's Fig. 9 loop, shortened to 0.3 s (the metric window from 0.1 s) and with a
#: 0.02 N.m reference.
LOOP = SCENARIO.replace("stop: 1.2", "stop: 0.3").replace("after: 0.2", "after: 0.1").replace(
    "amplitude: 0.033", "amplitude: 0.02")
SWEEP = """\
sweep:
  method: lhs
  samples: 3
  seed: 5
  noise_seeds: [plant.seed]
  parameters:
    plant.J_A: {kind: uniform, relative: 0.2}
"""
SINE = "{kind: sine, amplitude: 0.02, frequency: 2.0}"
assert SINE in LOOP


def scenario(folder: Path, sweep: str = SWEEP, name: str = "s.yaml", files: bool = False,
             stop: float | None = None) -> Path:
    """The test sweep; with ``files`` its plant FMU, a parameter file and the reference
    are files beside it (``plant.fmu``, ``plant.json``, ``ref.csv``)."""
    text = LOOP
    if files:
        from sea_fmu.fmu.native import native_fmu_path

        if not (folder / "plant.fmu").exists():
            shutil.copyfile(native_fmu_path("SeaPlant"), folder / "plant.fmu")
            params_file(folder / "plant.json", K_s=0.0484)
            table_file(folder / "ref.csv", 0.02)
        text = text.replace("fmu: SeaPlant\n    native: true", "fmu: plant.fmu\n    params: "
                            "plant.json").replace(SINE, "{kind: table, file: ref.csv}")
        assert "plant.fmu" in text and "ref.csv" in text
    if stop is not None:
        text = text.replace("stop: 0.3", f"stop: {stop}")
    path = folder / name
    path.write_text(text + textwrap.dedent(sweep))
    return path


def params_file(path: Path, **values: float) -> None:
    path.write_text(json.dumps({"format": "sea-fmu-params", "version": 1,
                                "parameters": values}))


def table_file(path: Path, height: float) -> None:
    path.write_text(f"time,value\n0.0,0.0\n0.1,{height}\n0.3,{height}\n")


def cli(*args: str | Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", "sweep", *map(str, args)],
                          capture_output=True, text=True, timeout=HANG_GUARD)


def refused(p: subprocess.CompletedProcess, *fragments: str) -> None:
    """Exit 2, each fragment in one ``sea-fmu:`` message, no traceback."""
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert "Traceback" not in out, out
    for f in fragments:
        assert f in out, out


def resume_refused(path: Path, out: Path, *fragments: str, **load) -> str:
    """The library's refusal of ``--resume`` (what the CLI prints with exit 2; a test per
    class below runs the CLI itself)."""
    with pytest.raises((JournalError, SweepError)) as err:
        run_sweep(load_sweep(path, **load), out, LocalExecutor(1), resume=True,
                  progress=False, plots=False)
    text = "\n".join(getattr(err.value, "problems", None) or [str(err.value)])
    for f in fragments:
        assert f in text, text
    assert not (out / "sweep.csv").exists()
    return text


def metric(rows, name="tracking.rms_error") -> dict:
    return {(r["sample"], r["variant"]): r[name] for r in rows}


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """The test sweep run once (fork): its file and its finished output folder."""
    folder = tmp_path_factory.mktemp("done")
    path = scenario(folder)
    res = run_sweep(load_sweep(path), folder / "out", LocalExecutor(2), progress=False,
                    plots=False)
    assert res.counts == {"ok": 6}
    return path, folder / "out", res


def journal_copy(done, tmp_path: Path) -> tuple[Path, Path, list[str]]:
    """A copy of the finished sweep's journal in a fresh folder: (scenario, out, lines)."""
    path, out, _ = done
    mine = tmp_path / "out"
    mine.mkdir()
    shutil.copyfile(out / JOURNAL, mine / JOURNAL)
    return path, mine, (mine / JOURNAL).read_text().splitlines()


def rewrite(out: Path, lines: list[str]) -> None:
    (out / JOURNAL).write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------- the journal

def _row(lines, i=1) -> dict:
    return json.loads(lines[i])


ROW_EDITS = {  # name -> (edit of the first row, fragment of the refusal)
    "sample-outside": (lambda r: {**r, "sample": 999}, "sample 999 is not a sample of this sweep"),
    "sample-negative": (lambda r: {**r, "sample": -1}, "sample -1 is not a sample"),
    "sample-bool": (lambda r: {**r, "sample": True}, "sample: expected int"),
    "sample-text": (lambda r: {**r, "sample": "0"}, "sample: expected int"),
    "variant-foreign": (lambda r: {**r, "variant": "bogus"},
                        "variant 'bogus' is not a variant of this sweep"),
    "values-other": (lambda r: {**r, "parameters": {"plant.J_A": 1.0}},
                     "sample 0's plant.J_A is"),
    "values-extra": (lambda r: {**r, "parameters": {**r["parameters"], "plant.K_s": 1.0}},
                     "parameters: plant.J_A, plant.K_s; sample 0 of this sweep sets plant.J_A"),
    "seed-other": (lambda r: {**r, "seeds": {"plant.seed": 7}}, "sample 0's plant.seed is"),
    "field-missing": (lambda r: {k: v for k, v in r.items() if k != "metrics"},
                      "missing metrics"),
    "field-extra": (lambda r: {**r, "trust": "me"}, "unknown 'trust'"),
    "metric-text": (lambda r: {**r, "metrics": {"tracking.rms_error": "0.001"}},
                    "metrics: tracking.rms_error: expected a number"),
    "metric-foreign": (lambda r: {**r, "metrics": {"other.rms_error": 0.001}},
                       "'other.rms_error' is no figure of this scenario's metrics"),
    "status-unknown": (lambda r: {**r, "status": "great"}, "status 'great' is none of"),
    "seconds-negative": (lambda r: {**r, "seconds": -1.0}, "seconds: expected a finite time"),
    "not-an-object": (lambda r: [1, 2, 3], "expected a row (a JSON object), got list"),
}


@pytest.mark.parametrize("edit", sorted(ROW_EDITS))
def test_a_row_the_sweep_could_not_have_written_is_refused(done, tmp_path, edit):
    path, out, lines = journal_copy(done, tmp_path)
    change, fragment = ROW_EDITS[edit]
    first = next(i for i in range(1, len(lines)) if _row(lines, i)["sample"] == 0)
    lines[first] = json.dumps(change(_row(lines, first)))
    rewrite(out, lines)
    with pytest.raises(JournalError, match="the journal is not this sweep's") as err:
        run_sweep(load_sweep(path), out, LocalExecutor(1), resume=True, progress=False,
                  plots=False)
    assert fragment in str(err.value), err.value
    assert f"{out / JOURNAL}:{first + 1}: " in str(err.value)
    assert not (out / "sweep.csv").exists()


def test_foreign_rows_through_the_cli_exit_2_naming_file_and_line(done, tmp_path):
    """The corpus's case: rows of samples and variants the sweep does not have, appended to
    a journal whose header is right, were kept and counted (exit 0)."""
    path, out, lines = journal_copy(done, tmp_path)
    lines.append(json.dumps({**_row(lines), "sample": 7}))
    rewrite(out, lines)
    p = cli(path, "--out", out, "--resume", "--no-plots")
    refused(p, f"{out / JOURNAL}:{len(lines)}: sample 7 is not a sample of this sweep "
               f"(it has 0 to 2)")
    assert not (out / "sweep.csv").exists()


def test_a_duplicate_row_is_refused(done, tmp_path):
    path, out, lines = journal_copy(done, tmp_path)
    lines.append(lines[3])
    rewrite(out, lines)
    p = cli(path, "--out", out, "--resume", "--no-plots")
    row = _row(lines, 3)
    refused(p, f"{out / JOURNAL}:{len(lines)}: a second row of sample {row['sample']} in "
               f"variant {row['variant']}")


DAMAGE = {  # name -> (bytes of a line put in the middle, fragment of the refusal)
    "garbage": (b"this is not json", "not a journal line"),
    "truncated-json": (b'{"sample": 0, "variant": "pi"', "not a journal line"),
    "bad-utf8": (b'{"sample": "\xff\xfe"}', "not a journal line"),
    "deep": (b"[" * 200_000 + b"]" * 200_000, "not a journal line"),
    "huge-integer": (b'{"sample": ' + b"9" * 5000 + b"}", "not a journal line"),
    "huge-line": (b'{"error": "' + b"x" * (MAX_LINE_BYTES + 10) + b'"}',
                  f"a journal line is at most {MAX_LINE_BYTES}"),
    "nan-sample": (b'{"sample": NaN}', "not a row of a sweep"),
    "empty-line": (b"", "not a journal line"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_line_in_the_middle_exits_2_without_a_traceback(done, tmp_path, damage):
    path, out, lines = journal_copy(done, tmp_path)
    bad, fragment = DAMAGE[damage]
    data = ("\n".join(lines[:2]) + "\n").encode() + bad + b"\n" + \
        ("\n".join(lines[2:]) + "\n").encode()
    (out / JOURNAL).write_bytes(data)
    if damage == "deep":  # the user's boundary once: exit 2, no traceback
        refused(cli(path, "--out", out, "--resume", "--no-plots"), f"{out / JOURNAL}:3: ",
                fragment)
    else:
        resume_refused(path, out, f"{out / JOURNAL}:3: ", fragment)
    assert (out / JOURNAL).read_bytes() == data, "a refused journal is left as it was"


@pytest.mark.parametrize("tail", [b'{"sample": 2, "variant": "p', b"\0" * 300,
                                  b"\0" * 300 + b"\n", b'{"sample": 2, "vari\n'],
                         ids=["cut-by-a-kill", "zeros", "zeros-newline", "cut-newline"])
def test_a_damaged_last_line_is_dropped_and_its_run_made_again(done, tmp_path, tail):
    path, out, lines = journal_copy(done, tmp_path)
    kept = lines[:-2]  # two rows lost, then the damage
    (out / JOURNAL).write_bytes(("\n".join(kept) + "\n").encode() + tail)
    if tail.startswith(b'{"sample": 2, "variant": "p'):  # through the CLI once
        p = cli(path, "--out", out, "--resume", "--no-plots", "--workers", "1")
        assert p.returncode == 0, p.stdout + p.stderr
        assert "6 rows: 6 ok; 2 run now" in p.stdout, p.stdout
    else:
        res = run_sweep(load_sweep(path), out, LocalExecutor(1), resume=True,
                        progress=False, plots=False)
        assert res.ran == 2 and res.counts == {"ok": 6}
    again = [json.loads(line) for line in (out / JOURNAL).read_text().splitlines()[1:]]
    ref = done[2].table.rows
    assert len(again) == 6
    for r in again:  # the same runs on the same machine: the same figures
        want = metric(ref)[(r["sample"], r["variant"])]
        assert r["metrics"]["tracking.rms_error"] == pytest.approx(want, rel=1e-12)


def test_a_journal_of_another_kind_is_refused(done, tmp_path):
    path, out, lines = journal_copy(done, tmp_path)
    rewrite(out, ['{"journal": "something else", "fingerprint": "x"}'] + lines[1:])
    refused(cli(path, "--out", out, "--resume"), f"{out / JOURNAL}:1: not a sea-fmu sweep "
                                                 f"journal")
    (out / JOURNAL).write_bytes(b"")
    refused(cli(path, "--out", out, "--resume"), "empty; remove it")


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder", "too-large"])
def test_the_journal_is_read_as_a_regular_file_within_its_limit(done, tmp_path, kind):
    path = done[0]
    out = tmp_path / "out"
    out.mkdir()
    j = out / JOURNAL
    if kind == "fifo":
        os.mkfifo(j)  # nobody writes: a plain open would wait forever
    elif kind == "dev-zero":
        j.symlink_to("/dev/zero")  # read whole it fills the memory
    elif kind == "folder":
        j.mkdir()
    else:
        with open(j, "wb") as fh:  # sparse: no disk used
            fh.truncate(limits.MAX_JOURNAL_BYTES + 1)
    why = {"fifo": "not a regular file", "dev-zero": "not a regular file",
           "folder": "not a regular file",
           "too-large": f"larger than MAX_JOURNAL_BYTES = {limits.MAX_JOURNAL_BYTES}"}[kind]
    if kind == "fifo":  # a hang would be met by the user: through the CLI
        refused(cli(path, "--out", out, "--resume", "--no-plots"),
                f"{j}: cannot read the journal: {why}")
    else:
        resume_refused(path, out, f"{j}: cannot read the journal: {why}")


# ----------------------------------------------------------------------------- fingerprint


@pytest.fixture(scope="module")
def with_files(tmp_path_factory):
    """The sweep with its plant FMU, parameter file and reference table as files, run once."""
    folder = tmp_path_factory.mktemp("files")
    path = scenario(folder, files=True)
    sweep = load_sweep(path)
    res = run_sweep(sweep, folder / "out", LocalExecutor(2), progress=False, plots=False)
    assert res.counts == {"ok": 6}
    return folder, path, sweep, res


def fresh(with_files, tmp_path) -> tuple[Path, Path]:
    """A copy of the files sweep (scenario, files, finished journal) to change."""
    folder = tmp_path / "f"
    shutil.copytree(with_files[0], folder)
    for name in ("sweep.csv", "sweep.parquet", "sweep.json"):  # the journal alone
        (folder / "out" / name).unlink()
    return folder / "s.yaml", folder / "out"


CHANGES = {  # what is changed -> (the change, fragment of the refusal)
    "params-file": (lambda f: params_file(f / "plant.json", K_s=0.06),
                    "instances.plant.params: {f}/plant.json changed (SHA-256"),
    "table-file": (lambda f: table_file(f / "ref.csv", 0.01),
                   "sources['controller.tau_ref'].file: {f}/ref.csv changed"),
    "fmu-archive": (lambda f: open(f / "plant.fmu", "ab").write(b"\0" * 16),
                    "instances.plant.fmu: {f}/plant.fmu changed"),
    "scenario": (lambda f: (f / "s.yaml").write_text(
        (f / "s.yaml").read_text().replace("after: 0.1", "after: 0.15")),
        "the scenario (outside its sweep: section) changed"),
    "section": (lambda f: (f / "s.yaml").write_text(
        (f / "s.yaml").read_text().replace("seed: 5", "seed: 6")), "the sweep: section changed"),
}


@pytest.mark.parametrize("what", sorted(CHANGES))
def test_resume_after_an_input_changed_exits_2_saying_what(with_files, tmp_path, what):
    path, out = fresh(with_files, tmp_path)
    change, fragment = CHANGES[what]
    change(path.parent)
    expect = (f"{out / JOURNAL}: made by another sweep: ", fragment.format(f=path.parent),
              "--resume continues only the same sweep")
    if what == "params-file":
        refused(cli(path, "--out", out, "--resume", "--no-plots"), *expect)
        assert not (out / "sweep.csv").exists()
    else:
        resume_refused(path, out, *expect)


@pytest.mark.parametrize(("args", "fragment"), [  # (the CLI's options, as the library takes them)
    (["--stop-time", "0.25"], "--stop-time changed (the journal's: None, now: 0.25)"),
    (["--samples", "2"], "the samples (--samples) changed (the journal's: 3, now: 2)"),
], ids=["stop-time", "samples"])
def test_resume_with_other_options_says_which(done, tmp_path, args, fragment):
    path, out, _ = journal_copy(done, tmp_path)
    load = {"stop_time": 0.25} if args[0] == "--stop-time" else {"samples": 2}
    resume_refused(path, out, fragment, **load)


def test_changes_names_the_version_and_files_gone_or_new():
    new = {"scenario": "a", "section": "b", "samples": 3, "native": False, "stop_time": None,
           "version": "9.9", "files": {"instances.plant.params": {"path": "/p.json",
                                                                  "sha256": "1" * 64}}}
    old = {**new, "version": "0.1", "files": {"instances.plant.fmu": {
        "path": "/x.fmu", "sha256": "2" * 64}}}
    what = changes(old, new)
    assert "the sea-fmu version changed (the journal's: '0.1', now: '9.9')" in what
    assert any(w.startswith("instances.plant.fmu no longer names a file") for w in what)
    assert "instances.plant.params names /p.json, which the journal's sweep did not read" in what
    assert changes("not a dict", new) == []


def test_the_same_inputs_in_a_moved_folder_are_the_same_sweep(with_files, tmp_path):
    """Only the bytes count, not where the files are."""
    path, out = fresh(with_files, tmp_path)
    assert load_sweep(path).fingerprint == with_files[2].fingerprint
    res = run_sweep(load_sweep(path), out, LocalExecutor(1), resume=True, progress=False,
                    plots=False)
    assert res.ran == 0 and res.counts == {"ok": 6}


def _spoil(folder: Path) -> None:
    """After the check: other plant parameters, another reference, a broken FMU."""
    params_file(folder / "plant.json", K_s=0.2)
    table_file(folder / "ref.csv", 0.005)
    (folder / "plant.fmu").write_bytes(b"not an FMU any more")


EXECUTORS = {
    "fork": lambda: LocalExecutor(2, start_method="fork"),
    "spawn": lambda: LocalExecutor(2, start_method="spawn"),
    "dask": lambda: DaskExecutor("local", 2),
}


@pytest.mark.parametrize("kind", sorted(EXECUTORS))
def test_workers_run_the_checked_inputs_not_the_files(with_files, tmp_path, kind):
    """Change every file the scenario names after the check and before the workers start:
    the rows are those of the checked content (the files as they were), on every executor.
    Had a worker read the FMU again it would fail; the parameter file and the table, the
    figures would differ by far more than the tolerance (shown by a sweep of the new
    files)."""
    if kind == "fork" and default_start_method() != "fork":
        pytest.skip("fork is not available here")
    folder = tmp_path / "f"
    shutil.copytree(with_files[0], folder, ignore=shutil.ignore_patterns("out"))
    sweep = load_sweep(folder / "s.yaml")  # the check: reads each file once
    assert sweep.fingerprint == with_files[2].fingerprint
    _spoil(folder)
    res = run_sweep(sweep, tmp_path / "out", EXECUTORS[kind](), progress=False, plots=False)
    assert res.counts == {"ok": 6}, [r["error"] for r in res.table.rows]
    for name in ("tracking.rms_error", "tracking.rms_reference", "tracking.command_rms"):
        want, got = metric(with_files[3].table.rows, name), metric(res.table.rows, name)
        assert got.keys() == want.keys()
        for key, value in want.items():  # same machine, same inputs: equal to 1e-12
            assert got[key] == pytest.approx(value, rel=1e-12), (name, key)


def test_a_sweep_of_the_changed_files_differs(with_files, tmp_path):
    """The counterpart of the test above: the new files do change the rows (so equal rows
    there mean the checked content ran), and the new sweep is another sweep."""
    folder = tmp_path / "f"
    shutil.copytree(with_files[0], folder, ignore=shutil.ignore_patterns("out"))
    params_file(folder / "plant.json", K_s=0.2)
    table_file(folder / "ref.csv", 0.005)
    sweep = load_sweep(folder / "s.yaml")
    assert sweep.fingerprint != with_files[2].fingerprint
    res = run_sweep(sweep, tmp_path / "out", LocalExecutor(2), progress=False, plots=False)
    old, new = with_files[3].table.rows, res.table.rows
    ref_old, ref_new = metric(old, "tracking.rms_reference"), metric(new, "tracking.rms_reference")
    assert all(ref_new[k] == pytest.approx(ref_old[k] / 4, rel=1e-9) for k in ref_old)  # table
    err_old, err_new = metric(old), metric(new)  # K_s 0.0484 -> 0.2 N.m/rad: the 2-DOF loop
    assert all(abs(err_new[k] - err_old[k]) > 0.5 * err_old[k] for k in err_old
               if k[1] == "two_dof")


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "missing"])
@pytest.mark.parametrize("which", ["plant.json", "ref.csv"])
def test_a_named_file_that_is_no_regular_file_is_refused(with_files, tmp_path, kind, which):
    folder = tmp_path / "f"
    shutil.copytree(with_files[0], folder, ignore=shutil.ignore_patterns("out"))
    target = folder / which
    target.unlink()
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "dev-zero":  # named by its absolute path (a relative one may not leave
        target.symlink_to("/dev/zero")  # the scenario's folder, links followed)
        text = (folder / "s.yaml").read_text()
        (folder / "s.yaml").write_text(text.replace(f" {which}", f" {target}"))
    expect = (f"cannot read {target}: ", "not a regular file" if kind != "missing"
              else "No such file")
    if kind == "fifo":  # a hang would be met by the user: through the CLI
        refused(cli(folder / "s.yaml", "--out", tmp_path / "out", "--no-plots"), *expect)
    else:
        with pytest.raises(SweepError) as err:
            load_sweep(folder / "s.yaml")
        assert all(e in str(err.value) for e in expect), err.value
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- values


VALUES = {  # name -> (sweep parameters, fragment of the refusal)
    "bool-into-real": ("plant.J_A: {kind: values, values: [0.00069, true]}",
                       "sweep.parameters['plant.J_A'].values[1]: plant.J_A: expected a "
                       "number, got True"),
    "text-into-real": ("plant.J_A: {kind: values, values: ['0.0007']}",
                       "plant.J_A: expected a number, got '0.0007'"),
    "fraction-into-integer": ("plant.load_mode: {kind: values, values: [0, 2.5]}",
                              "sweep.parameters['plant.load_mode'].values[1]: "
                              "plant.load_mode: expected an integer, got 2.5"),
    "bool-into-integer": ("plant.load_mode: {kind: values, values: [false]}",
                          "plant.load_mode: expected an integer, got False"),
    "huge-integer": ("plant.seed: {kind: values, values: [100000000000000000000]}",
                     "plant.seed: must be <= 2147483647"),
    "number-into-boolean": ("controller.compensator: {kind: values, values: [1]}",
                            "controller.compensator: expected true or false, got 1"),
    "negative-inertia": ("plant.J_A: {kind: values, values: [0.00069, -0.001]}",
                         "sample 1 (plant.J_A = -0.001) is refused: in variant two_dof: "
                         "plant: J_A: must be > 0, got -0.001"),
    "delay-too-long": ("plant.T_d: {kind: linspace, start: 0.0, stop: 0.2, num: 5}",
                       "sample 4 (plant.T_d = 0.2) is refused: in variant two_dof: plant: "
                       "T_d: must be <= 0.05, got 0.2; 2 more samples are refused likewise "
                       "(plant.T_d >= 0.1)"),
}


@pytest.mark.parametrize("case", sorted(VALUES))
def test_a_swept_value_of_the_wrong_type_or_range_exits_2_before_any_run(tmp_path, case):
    swept, fragment = VALUES[case]
    noise = "  noise_seeds: [plant.seed]\n" if "plant.seed" not in swept else ""
    path = scenario(tmp_path, f"sweep:\n  method: grid\n{noise}  parameters:\n    {swept}\n")
    if case == "bool-into-real":  # the corpus's case (it ran as 1.0), through the CLI
        refused(cli(path, "--out", tmp_path / "out"), fragment)
    else:
        with pytest.raises(SweepError) as err:
            load_sweep(path)
        assert fragment in str(err.value), err.value
    assert not (tmp_path / "out").exists(), "nothing ran"


def test_a_distribution_reaching_outside_the_range_names_the_sample_and_counts_the_rest(
        tmp_path):
    """A normal K_s of relative std 0.6 is negative in some samples: refused, the most
    negative named, the others counted exactly (K_s > 0 is the core's bound)."""
    section = "sweep:\n  samples: 64\n  seed: 1\n  parameters:\n" \
              "    plant.K_s: {kind: normal, relative_std: REL}\n"
    with pytest.raises(SweepError) as err:
        load_sweep(scenario(tmp_path, section.replace("REL", "0.6")))
    text = str(err.value)
    # the same unit samples with std 0.1 (all positive) give each sample's z
    narrow = load_sweep(scenario(tmp_path, section.replace("REL", "0.1"), "narrow.yaml"))
    nominal = narrow.nominal["plant.K_s"]
    wide = [nominal * (1 + 6 * (s["plant.K_s"] / nominal - 1)) for s in narrow.samples]
    negative = sorted(range(64), key=wide.__getitem__)[:sum(x <= 0 for x in wide)]
    assert len(negative) >= 2
    assert f"sweep.parameters['plant.K_s']: sample {negative[0]} (plant.K_s = " in text
    assert "K_s: must be > 0" in text
    assert f"; {len(negative) - 1} more samples are refused likewise (plant.K_s <= " in text


def test_an_integral_real_into_an_integer_runs_as_the_integer(tmp_path):
    path = scenario(tmp_path, "sweep:\n  method: grid\n  parameters:\n"
                              "    plant.load_mode: {kind: values, values: [0.0]}\n")
    sweep = load_sweep(path)
    assert [s["plant.load_mode"] for s in sweep.samples] == [0]
    assert type(sweep.samples[0]["plant.load_mode"]) is int


def test_a_declared_min_and_max_bound_a_swept_value():
    """A third-party FMU's declared range (the built-in ones declare none)."""
    from types import SimpleNamespace

    from sea_fmu.sweep import adapter

    var = SimpleNamespace(name="k", type="Real", min="0", max="1", declaredType=None)
    prep = SimpleNamespace(infos={"m": SimpleNamespace(variables={"k": var})})
    assert adapter.typed_value(prep, "m.k", 0.5) == 0.5
    with pytest.raises(ValueError, match=r"m\.k: must be <= 1, got 1\.5"):
        adapter.typed_value(prep, "m.k", 1.5)
    with pytest.raises(ValueError, match=r"m\.k: must be >= 0"):
        adapter.typed_value(prep, "m.k", -0.1)


# ----------------------------------------------------------------------------- limits


def test_total_steps_of_a_sweep_are_bounded_before_any_work(tmp_path):
    """1 001 samples x 2 variants x 100 000 steps = 2.002e8 > MAX_TOTAL_STEPS (2e8)."""
    path = scenario(tmp_path, "sweep:\n  samples: 1001\n  parameters:\n"
                              "    plant.J_A: {kind: uniform, relative: 0.2}\n", stop=100.0)
    p = cli(path, "--out", tmp_path / "out")
    refused(p, "sweep.samples: 1001 samples x 2 variants x 100000 steps make 200200000 steps; "
               f"the limit is MAX_TOTAL_STEPS = {limits.MAX_TOTAL_STEPS}")
    assert not (tmp_path / "out").exists()
    assert load_sweep(path, stop_time=50.0).n_runs == 2002  # half the steps: within it
    p = cli(scenario(tmp_path, SWEEP, "small.yaml", stop=100.0), "--out", tmp_path / "o",
            "--samples", "1001")
    refused(p, "MAX_TOTAL_STEPS")


def test_runs_of_a_sweep_are_bounded_by_max_sweep_runs_not_max_runs(tmp_path):
    """A sweep's run is a journal line and a table row, not result files: the 1 024 runs
    of a robustness sweep are more than MAX_RUNS and fine; MAX_SWEEP_RUNS bounds them."""
    root = Path(__file__).resolve().parents[2]
    robust = load_sweep(root / "scenarios" / "robustness.yaml")
    assert robust.n_runs == 1024 > limits.MAX_RUNS
    n = limits.MAX_SWEEP_RUNS // 2 + 1
    path = scenario(tmp_path, f"sweep:\n  samples: {n}\n  parameters:\n"
                              f"    plant.J_A: {{kind: uniform, relative: 0.2}}\n", stop=0.2)
    refused(cli(path, "--out", tmp_path / "out"),
            f"sweep.samples: {n} samples x 2 variants make {2 * n} runs; a sweep is limited "
            f"to MAX_SWEEP_RUNS = {limits.MAX_SWEEP_RUNS}")


def test_an_fmu_folder_is_copied_whole_and_a_merge_key_followed(with_files, tmp_path):
    """An extracted FMU folder given by path, named through a YAML merge key with the
    parameter file: both read once and copied; emptying the folder after the check
    changes no row."""
    import zipfile

    folder = tmp_path / "f"
    shutil.copytree(with_files[0], folder, ignore=shutil.ignore_patterns("out"))
    with zipfile.ZipFile(folder / "plant.fmu") as z:
        z.extractall(folder / "plant_fmu")
    text = (folder / "s.yaml").read_text().replace(
        "    fmu: plant.fmu\n    params: plant.json\n",
        "    <<: {fmu: plant_fmu, params: plant.json}\n")
    assert "<<:" in text
    (folder / "s.yaml").write_text(text)
    sweep = load_sweep(folder / "s.yaml")
    assert {f.label: f.kind for f in sweep.inputs.files} == {
        "instances.plant.fmu": "fmu", "instances.plant.params": "params",
        "sources['controller.tau_ref'].file": "table"}
    shutil.rmtree(folder / "plant_fmu")
    _spoil(folder)
    res = run_sweep(sweep, tmp_path / "out", LocalExecutor(2), progress=False, plots=False)
    want, got = metric(with_files[3].table.rows), metric(res.table.rows)
    assert res.counts == {"ok": 6} and got.keys() == want.keys()
    assert all(got[k] == pytest.approx(want[k], rel=1e-12) for k in want)
    doc = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert doc["definition"]["inputs"]["files"]["instances.plant.params"] == {
        "path": str(folder / "plant.json"), "sha256": sweep.inputs_record["files"][
            "instances.plant.params"]["sha256"]}


def test_two_sweeps_cannot_write_one_journal(done, tmp_path):
    """A second ``--resume`` while the first runs would make each missing run twice."""
    from sea_fmu.sweep.results import Journal

    path, out, _ = journal_copy(done, tmp_path)
    sweep = load_sweep(path)
    with Journal(out / JOURNAL, sweep.fingerprint, True, sweep):
        with pytest.raises(JournalError, match="cannot continue it: another sweep is writing "
                                               "it now"):
            Journal(out / JOURNAL, sweep.fingerprint, True, sweep)
    with Journal(out / JOURNAL, sweep.fingerprint, True, sweep) as j:  # released: fine
        assert len(j.rows) == 6


def _held_in_worker(fd: int) -> tuple[list[int], bool]:
    from sea_fmu.sweep import results

    try:
        os.fstat(fd)
        open_here = True
    except OSError:
        open_here = False
    return sorted(results._HELD), open_here


@pytest.mark.skipif(default_start_method() != "fork", reason="forked workers only")
def test_a_forked_worker_does_not_keep_the_journal_locked(done, tmp_path):
    """A worker outliving a killed sweep (up to PARENT_POLL) must not hold its journal: the
    forked worker closes the descriptor it inherited."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from sea_fmu.sweep.results import Journal
    from sea_fmu.sweep.run import _init_local, _seed_prepared, context

    path, out, _ = journal_copy(done, tmp_path)
    sweep = load_sweep(path)
    _seed_prepared(sweep)
    with Journal(out / JOURNAL, sweep.fingerprint, True, sweep) as j:
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"),
                                 initializer=_init_local, initargs=(context(sweep), True)) as pool:
            held, open_there = pool.submit(_held_in_worker, j._fd).result()
    assert held == [] and not open_there


def test_a_named_file_past_its_limit_is_refused_unread(with_files, tmp_path):
    folder = tmp_path / "f"
    shutil.copytree(with_files[0], folder, ignore=shutil.ignore_patterns("out"))
    with open(folder / "ref.csv", "wb") as fh:  # sparse: no disk used, never read
        fh.truncate(limits.MAX_TABLE_BYTES + 1)
    with pytest.raises(SweepError, match=rf"sources\['controller.tau_ref'\].file: cannot read "
                                         rf".*ref.csv: larger than MAX_TABLE_BYTES = "
                                         rf"{limits.MAX_TABLE_BYTES} bytes"):
        load_sweep(folder / "s.yaml")
