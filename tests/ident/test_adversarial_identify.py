"""Adversarial cases for ``sea-fmu identify``, through the CLI.

Each refusal runs ``python -m sea_fmu.cli identify`` in a fresh interpreter and checks
the exit code 2, that the culprit (file, column, field, value) is named, that there is
no traceback, and that nothing was written. The classes:

* the record's sampling, read from its time column, the ``metrics.json`` beside it,
  the plant's ``omega_cmd`` and the outputs themselves: a record that is not one row
  per step is refused, saying what the model assumes;
* every fixed or estimated value in the range that ``sea-fmu design``, ``rig`` and
  ``build`` accept, so that each ``params.json`` written is accepted by them (run);
* no traceback for a malformed scenario, record, ``metrics.json`` or option;
* memory: the tracemalloc peak of identify on a long record, against its size.

References: the records are made by the exact sampled model
(benchmarks/bench_identify_memory.py ``make_record``) of a plant that is not Table 1,
or by ``sea-fmu run`` of scenarios/identify_chirp.yaml.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "bench_identify_memory", ROOT / "benchmarks/bench_identify_memory.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)

#: Seconds of the small records (11 s, as scenarios/identify_chirp.yaml records).
SECONDS = 11.0


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``sea-fmu <args>`` in a fresh interpreter (no timeout: the work is bounded)."""
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


def refused(r: subprocess.CompletedProcess, *named: str) -> str:
    """Assert exit 2, no traceback, and each of ``named`` in the message."""
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    for word in named:
        assert word in r.stderr, (word, r.stderr)
    return r.stderr


def special(path: Path, kind: str) -> Path:
    """``path`` made a FIFO, a link to /dev/zero, a folder, or a 2 MiB text ("huge")."""
    {"fifo": os.mkfifo, "dev-zero": lambda p: p.symlink_to("/dev/zero"),
     "folder": Path.mkdir, "huge": lambda p: p.write_text("# " + "x" * (2 << 20) + "\n"),
     "missing": lambda p: None}[kind](path)
    return path


def rows_of(path: Path) -> list[list[str]]:
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def write_rows(path: Path, rows) -> Path:
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return path


def without(rows: list[list[str]], column: str) -> list[list[str]]:
    k = rows[0].index(column)
    return [r[:k] + r[k + 1:] for r in rows]


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """A good 11 s record (no metrics.json beside it)."""
    path = tmp_path_factory.mktemp("good") / "record.csv"
    bench.make_record(path, SECONDS)
    return path


@pytest.fixture(scope="module")
def every_other_step(tmp_path_factory) -> Path:
    """``sea-fmu run`` of identify_chirp.yaml (noisy) recording every second step."""
    tmp = tmp_path_factory.mktemp("decimated")
    doc = yaml.safe_load((ROOT / "scenarios/identify_chirp.yaml").read_text())
    doc["time"]["output_interval"] = 2 * doc["time"]["step"]
    doc["variants"] = {"noisy": doc["variants"]["noisy"]}
    path = tmp / "chirp_every_other_step.yaml"
    path.write_text(yaml.safe_dump(doc))
    r = cli("run", path, "--no-plots", "--out", tmp / "res")
    assert r.returncode == 0, r.stderr
    return tmp / "res/noisy.csv"


def out_of(tmp_path: Path) -> Path:
    return tmp_path / "ident_out"


def test_a_good_record_is_identified(good, tmp_path):
    """The control: the refusals below are not of every record."""
    r = cli("identify", good, "--out", out_of(tmp_path), "--no-plots")
    assert r.returncode == 0, r.stderr
    params = json.loads((out_of(tmp_path) / "params.json").read_text())["parameters"]
    for name in ("J_A", "b_f", "K_pv", "K_iv"):
        assert params[name] == pytest.approx(bench.TRUE[name], rel=0.03), name
    assert params["T_d"] == pytest.approx(bench.TRUE["T_d"], abs=0.25e-3)


# ------------------------------------------------------------------ 1. sampling
def test_the_issue_record_every_second_step_is_refused_by_its_metrics_json(
        every_other_step, tmp_path):
    """The issue's case: a run with an output interval of two steps, no --scenario.
    Today it fit 98.6 % with every true value outside its interval, exit 0."""
    meta = json.loads((every_other_step.parent / "metrics.json").read_text())
    assert meta["time"]["output_interval"] == 2 * meta["time"]["step"]
    err = refused(cli("identify", every_other_step, "--out", out_of(tmp_path)),
                  "metrics.json", "every 0.002 s", "steps of 0.001 s",
                  "assumes one row per co-simulation step")
    assert "nothing was identified" in err
    assert not out_of(tmp_path).exists()


def test_every_second_step_without_metrics_json_is_refused_by_omega_cmd(
        every_other_step, tmp_path):
    alone = write_rows(tmp_path / "noisy.csv", rows_of(every_other_step))
    refused(cli("identify", alone, "--out", out_of(tmp_path)), "plant.omega_cmd",
            "not the plant's steps", "assumes one row per co-simulation step")
    assert not out_of(tmp_path).exists()


def test_every_second_step_alone_without_omega_cmd_is_refused_by_its_residual(
        every_other_step, tmp_path):
    """No metrics.json, no omega_cmd: the record itself still says it (the winch angle's
    residual is explained by the command, 1 % of its RMS where every step leaves 1e-9)."""
    alone = write_rows(tmp_path / "noisy.csv",
                       without(rows_of(every_other_step), "plant.omega_cmd"))
    refused(cli("identify", alone, "--out", out_of(tmp_path)), "plant.phi_A",
            "residual that the command explains", "assumes one row per co-simulation step")
    assert not out_of(tmp_path).exists()


def test_a_value_fixed_off_the_record_is_refused_not_fitted_biased(good, tmp_path):
    """T_d held at 2 ms where the plant has 1.5 ms: the winch angle cannot follow, the
    residual says so (0.2 % of its RMS, explained by the command)."""
    refused(cli("identify", good, "--fix", "T_d=0.002", "--out", out_of(tmp_path)),
            "plant.phi_A", "a value held fixed is off", "T_d = 0.002")
    assert not out_of(tmp_path).exists()


def test_every_second_step_with_its_scenario_is_refused(every_other_step, tmp_path):
    scenario = next(every_other_step.parent.parent.glob("*.yaml"))
    alone = write_rows(tmp_path / "noisy.csv",
                       without(rows_of(every_other_step), "plant.omega_cmd"))
    refused(cli("identify", alone, "--scenario", scenario, "--out", out_of(tmp_path)),
            str(scenario), "every 0.002 s", "assumes one row per co-simulation step")
    assert not out_of(tmp_path).exists()


def _decimated(rows):
    return [rows[0]] + rows[1::2]


def _held(rows):
    """Each row twice, at half the spacing (a record upsampled by a sample-and-hold)."""
    h = float(rows[2][0]) - float(rows[1][0])
    out = [rows[0]]
    for i, r in enumerate(rows[1:]):
        out += [[repr(2 * i * h / 2)] + r[1:], [repr((2 * i + 1) * h / 2)] + r[1:]]
    return out


def _jittered(rows):
    rows = [list(r) for r in rows]
    rows[500][0] = repr(float(rows[500][0]) + 3e-4)
    return rows


@pytest.mark.parametrize("make, named", [
    (_decimated, ["plant.omega_cmd", "not the plant's steps"]),
    (lambda rows: without(_held(rows), "plant.omega_cmd"),
     ["plant.tau_L_meas", "held or upsampled", "assumes one row per co-simulation step"]),
    (_held, ["plant.omega_cmd"]),
    (_jittered, ["time", "not uniform", "row 500"]),
], ids=["decimated", "held-no-omega_cmd", "held", "non-uniform"])
def test_a_record_not_one_row_per_step_is_refused(good, tmp_path, make, named):
    bad = write_rows(tmp_path / "bad.csv", make(rows_of(good)))
    refused(cli("identify", bad, "--out", out_of(tmp_path)), *named)
    assert not out_of(tmp_path).exists()


@pytest.mark.parametrize("metrics, named", [
    ({"time": {"step": 0.0005, "output_interval": None}, "variants": {"rec": {}}},
     ["time", "record's step 0.001 s is not the step 0.0005 s", "metrics.json"]),
    ({"time": {"step": 0.001, "output_interval": 0.003}, "variants": {"rec": {}}},
     ["every 0.003 s"]),
    ({"time": {"step": "0.001"}, "variants": {"rec": {}}}, ["metrics.json", "time"]),
    ("{not json", ["metrics.json", "not JSON"]),
    ("[" * 100000, ["metrics.json", "MAX_DEPTH"]),
    ('{"time": {"step": 1' + "0" * 5000 + "}}", ["metrics.json", "digits"]),
], ids=["other-step", "interval", "step-text", "not-json", "deep", "huge-int"])
def test_a_metrics_json_beside_the_record_is_read_and_checked(good, tmp_path, metrics,
                                                              named):
    rec = write_rows(tmp_path / "rec.csv", rows_of(good))
    (tmp_path / "metrics.json").write_text(
        metrics if isinstance(metrics, str) else json.dumps(metrics))
    refused(cli("identify", rec, "--out", out_of(tmp_path)), *named)
    assert not out_of(tmp_path).exists()


def test_a_metrics_json_of_other_records_is_not_this_record(good, tmp_path):
    """A metrics.json whose variants do not include the record's stem describes others."""
    rec = write_rows(tmp_path / "rec.csv", rows_of(good))
    (tmp_path / "metrics.json").write_text(json.dumps(
        {"time": {"step": 0.002, "output_interval": None}, "variants": {"other": {}}}))
    assert cli("identify", rec, "--out", out_of(tmp_path), "--no-plots").returncode == 0


# ------------------------------------------------------------------ 2. ranges
@pytest.mark.parametrize("item, named", [
    ("T_d=0.1", ["--fix T_d=0.1", "0.05"]),              # the issue's case
    ("T_d=0.03", ["--fix T_d=0.03", "Pade", "design"]),   # in T_D_MAX, not at Pade order 2
    ("T_d=-0.001", ["--fix T_d=-0.001", ">= 0"]),
    ("J_A=0", ["--fix J_A=0", "> 0"]),
    ("b_f=-1e-3", ["--fix b_f=-0.001", ">= 0"]),
    ("K_s=1e-300", ["K_s"]),                              # > 0, but no design
    ("K_pv=nan", ["--fix K_pv=nan", "finite"]),
    ("K_iv=1e999", ["--fix K_iv=1e999", "finite"]),
    ("omega_max=10", ["omega_max", "not a plant parameter"]),
], ids=lambda v: v if isinstance(v, str) else None)
def test_a_fixed_value_out_of_range_is_refused_up_front(tmp_path, item, named):
    """Refused before the record is read: the record does not even exist here."""
    missing = tmp_path / "never_read.csv"
    refused(cli("identify", missing, "--fix", item, "--out", out_of(tmp_path)), *named)
    assert not out_of(tmp_path).exists()


def test_an_estimate_out_of_range_is_refused_and_nothing_written(tmp_path):
    """A plant with a 30 ms delay: within T_D_MAX, but beyond what the design's Pade
    approximant of order 2 represents; its estimate is refused, nothing written."""
    rec = tmp_path / "slow.csv"
    bench.make_record(rec, SECONDS, params={"T_d": 0.03})
    refused(cli("identify", rec, "--out", out_of(tmp_path)), "T_d", "estimated",
            "Pade", "sea-fmu design")
    assert not out_of(tmp_path).exists()


def test_estimates_the_rig_would_refuse_are_refused(good, tmp_path):
    """The torque alone, too noisy (0.1 N.m against 0.03 N.m of response): the estimates
    are not determined and J_A comes out 8e-7 kg.m2, for which the plant's RK4 substep
    of 1e-4 s is unstable: SeaPlant and sea-fmu rig would refuse it, so identify does."""
    refused(cli("identify", good, "--output", "tau_L_meas", "--out", out_of(tmp_path)),
            "SeaPlant (and sea-fmu rig) would refuse", "max_substep")
    assert not out_of(tmp_path).exists()


def test_estimates_for_which_no_design_holds_are_refused(good, tmp_path):
    """The torque alone with b_f held at 0 on a plant with friction: the estimates run to
    the search edge (K_pv 4.6e-5 for 0.053) and the PI loop designed for them is
    unstable, which sea-fmu design would refuse: refused, nothing written."""
    refused(cli("identify", good, "--output", "tau_L_meas", "--fix", "b_f=0",
                "--out", out_of(tmp_path)), "estimated values", "unstable")
    assert not out_of(tmp_path).exists()


@pytest.fixture(scope="module")
def written(good, tmp_path_factory) -> list[Path]:
    """params.json of several identify runs of the good record."""
    tmp = tmp_path_factory.mktemp("written")
    runs = {"default": [], "free-K_s": ["--free", "K_s"],
            "fix-T_d": ["--fix", f"T_d={bench.TRUE['T_d']!r}"],
            "b_f-0": ["--fix", "b_f=0"],           # at its bound, on a plant without it
            "torque-only": ["--output", "tau_L_meas"], "angle-only": ["--output", "phi_A"]}
    frictionless = tmp / "frictionless.csv"
    bench.make_record(frictionless, SECONDS, params={"b_f": 0.0})
    quiet = tmp / "quiet.csv"          # the torque alone needs less noise than 0.1 N.m
    bench.make_record(quiet, SECONDS, noise=0.005)
    paths = []
    for label, extra in runs.items():
        rec = {"b_f-0": frictionless, "torque-only": quiet}.get(label, good)
        r = cli("identify", rec, "--out", tmp / label, "--no-plots", *extra)
        assert r.returncode == 0, (label, r.stderr)
        paths.append(tmp / label / "params.json")
    return paths


def test_every_params_json_written_is_accepted_by_design(written):
    for path in written:
        r = cli("design", "--params", path, "--json")
        assert r.returncode == 0, (path, r.stderr)
        assert json.loads(r.stdout)["bandwidth_hz"] > 0


def test_every_params_json_written_is_accepted_by_rig(written):
    """The rig builds its plant from the file (and prints it), then waits 0.2 s for a
    bridge that does not come and stops: exit 0."""
    for path in written:
        r = cli("rig", "--params", path, "--port", "0", "--wait", "0.2")
        assert r.returncode == 0, (path, r.stderr)
        assert "plant: J_A=" in r.stdout and "rig stopped" in r.stdout, r.stdout


def test_a_params_json_written_is_accepted_by_build_native(written, tmp_path):
    """One native build per file is about a minute of compiling: two files here, those
    that differ most (K_s estimated; b_f fixed at its lower bound 0)."""
    assert written[1].parent.name == "free-K_s" and written[3].parent.name == "b_f-0"
    for path in (written[1], written[3]):
        r = cli("build", "--native", "--params", path, "SeaController",
                "--out", tmp_path / path.parent.name)
        assert r.returncode == 0, (path, r.stderr)
        assert (tmp_path / path.parent.name / "SeaController.fmu").exists()


# ------------------------------------------------------------------ 3. no traceback
def _header_only(rows):
    return [rows[0]]


def _cell(row: int, col: int, value: str):
    """The record with the cell at (row, col) replaced by ``value``."""
    def change(rows):
        rows = [list(r) for r in rows]
        rows[row][col] = value
        return rows
    return change


def _short(rows):
    return [r[:-1] if i == 30 else r for i, r in enumerate(rows)]


def _constant_input(rows):
    return [rows[0]] + [[r[0], "0.0", "0.0"] + r[3:] for r in rows[1:]]


def _constant_output(rows):
    return [rows[0]] + [r[:3] + ["0.125"] + r[4:] for r in rows[1:]]


def _decreasing(rows):
    return [rows[0]] + rows[1:][::-1]


def _equal_times(rows):
    return [rows[0]] + [["0.0"] + r[1:] for r in rows[1:]]


@pytest.mark.parametrize("make, named", [
    (_header_only, ["no data rows"]),
    (lambda rows: rows[:2], ["time", "1 sample(s)"]),
    (lambda rows: rows[:3], ["time", "too short"]),
    (lambda rows: rows[:60], ["time", "too short"]),
    (_equal_times, ["time", "does not increase"]),
    (_decreasing, ["time", "does not increase"]),
    (_cell(700, 3, "nan"), ["plant.tau_L_meas", "not finite", "row 700"]),
    (_cell(700, 5, "1e400"), ["plant.phi_A", "not finite"]),
    (_cell(42, 1, "1,5"), ["plant.omega_d", "line 43", "'1,5' is not a number"]),
    (_cell(9, 2, "abc"), ["plant.omega_cmd", "line 10", "'abc'"]),
    (_short, ["line 31", "7 cell(s), the header 8"]),
    (_constant_input, ["plant.omega_d", "constant"]),
    (_constant_output, ["plant.tau_L_meas", "constant"]),
    (lambda rows: without(rows, "plant.omega_d"), ["plant.omega_d", "missing"]),
    (lambda rows: without(rows, "time"), ["time", "no time column"]),
    (lambda rows: [[c.replace("plant.tau_L_meas", "other.tau_L_meas") for c in rows[0]],
                   *rows[1:]], ["several instances", "other, plant"]),
    (lambda rows: [rows[0][:2] + ["time"] + rows[0][3:], *rows[1:]],
     ["time", "named twice"]),
], ids=["header-only", "one-row", "two-rows", "59-rows", "equal-times", "decreasing",
        "nan", "huge", "quoted-comma", "text-cell", "short-row", "constant-input",
        "constant-output", "no-omega_d", "no-time", "two-plants", "dup-column"])
def test_a_degenerate_record_is_refused(good, tmp_path, make, named):
    bad = write_rows(tmp_path / "bad.csv", make(rows_of(good)))
    refused(cli("identify", bad, "--out", out_of(tmp_path)), *named)
    assert not out_of(tmp_path).exists()


@pytest.mark.parametrize("content, named", [
    (b"", ["empty file"]),
    (b"\n\n# only a comment\n", ["empty file"]),
    (b"time,plant.omega_d\n0.0," + b"1" * 200_000 + b"\n", ["line 2", "field larger"]),
    (b"time,plant.omega_d\n" + b"0" * (2 << 20) + b"\n", ["line 2", "MAX_LINE_BYTES"]),
    (b"time,plant.omega_d\n0.0,\xff\xfe\n", ["line 2", "UTF-8"]),
    (b'time,plant.omega_d\n0.0,"1.0\n', ["line 2", "CSV"]),
    (b"time,plant.omega_d\n0.0,1\x00\n", ["line 2"]),
], ids=["empty", "comments-only", "oversized-field", "oversized-line", "not-utf8",
        "open-quote", "nul"])
def test_a_malformed_csv_is_refused(tmp_path, content, named):
    bad = tmp_path / "bad.csv"
    bad.write_bytes(content)
    refused(cli("identify", bad, "--out", out_of(tmp_path)), str(bad), *named)
    assert not out_of(tmp_path).exists()


def test_a_bom_and_comment_lines_are_read(good, tmp_path):
    """A UTF-8 BOM (a spreadsheet's export) and ``#`` lines are not the culprit."""
    text = good.read_text()
    rec = tmp_path / "bom.csv"
    rec.write_bytes(b"\xef\xbb\xbf# exported\n" + text.encode())
    r = cli("identify", rec, "--out", out_of(tmp_path), "--no-plots")
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder", "missing"])
def test_a_record_that_is_not_a_regular_file_is_refused_unread(tmp_path, kind):
    path = special(tmp_path / "rec.csv", kind)
    refused(cli("identify", path, "--out", out_of(tmp_path)), str(path),
            "No such file" if kind == "missing" else "not a regular file")
    assert not out_of(tmp_path).exists()


def _scenario(tmp_path: Path, change) -> Path:
    doc = yaml.safe_load((ROOT / "scenarios/identify_chirp.yaml").read_text())
    path = tmp_path / "sc.yaml"
    text = change(doc)
    path.write_text(text if isinstance(text, str) else yaml.safe_dump(doc))
    return path


def _set(keys, value):
    def change(doc):
        d = doc
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return change


@pytest.mark.parametrize("change, named", [
    (_set(["time", "step"], "abc"), ["time.step"]),
    (_set(["time"], [0.0, 11.0]), ["time"]),
    (lambda doc: doc.pop("instances") and None, ["instances"]),
    (_set(["instances"], ["plant"]), ["instances"]),
    (_set(["instances", "plant", "parameters"], {"omega_max": "fast"}), ["omega_max"]),
    (_set(["instances", "plant", "parameters"], {"omega_max": -1.0}), ["omega_max"]),
    (_set(["instances", "plant", "fmu"], 42), ["fmu"]),
    (lambda doc: "a: [" * 200, ["sc.yaml"]),
    (lambda doc: "- &a [*a]\n", ["sc.yaml"]),
    (lambda doc: "time: {step: 1e-3, step: 2e-3}\n", ["duplicate key"]),
], ids=["step-text", "time-list", "no-instances", "instances-list", "param-text",
        "param-negative", "fmu-number", "deep", "recursive-alias", "duplicate"])
def test_a_malformed_scenario_is_refused_with_its_field(good, tmp_path, change, named):
    sc = _scenario(tmp_path, change)
    refused(cli("identify", good, "--scenario", sc, "--out", out_of(tmp_path)), str(sc),
            *named)
    assert not out_of(tmp_path).exists()


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder", "huge"])
def test_a_scenario_that_is_not_a_small_regular_file_is_refused_unread(good, tmp_path, kind):
    sc = special(tmp_path / "sc.yaml", kind)
    refused(cli("identify", good, "--scenario", sc, "--out", out_of(tmp_path)), str(sc))
    assert not out_of(tmp_path).exists()


@pytest.mark.parametrize("args, named", [
    (["--fix", "J_A"], ["--fix J_A", "NAME=VALUE"]),
    (["--fix", "=1"], ["NAME=VALUE"]),
    (["--fix", "J_A=0x1p-3"], ["--fix J_A=0x1p-3", "not a number"]),
    (["--fix", "J_A=1e-3", "--fix", "J_A=2e-3"], ["J_A", "twice"]),
    (["--fix", "J_A=1e-3", "--free", "J_A"], ["--free J_A", "--fix"]),
    (["--free", "R_x"], ["--free R_x", "not a plant parameter"]),
    (["--fix", "Kp=1"], ["Kp", "not a plant parameter"]),
    (["--output", "tau_h"], ["tau_h", "not an output"]),
], ids=["no-value", "no-name", "hex", "twice", "fixed-and-freed", "free-unknown",
        "fix-unknown", "output-unknown"])
def test_malformed_options_are_refused(good, tmp_path, args, named):
    refused(cli("identify", good, *args, "--out", out_of(tmp_path)), *named)
    assert not out_of(tmp_path).exists()


# ------------------------------------------------------------------ 4. memory
#: Largest tracemalloc peak of identify over the record's size as float64 columns. The
#: measured figure is 2.5 (60 s at 1 kHz, benchmarks/bench_identify_memory.py; 2.5 at
#: 30 s): the Jacobian of the fit (5 parameters x 2 outputs = 1.25x of the 8 columns),
#: the 5 columns used (0.6x) and the residuals. Before: 70x. The margin to 3.0 is for
#: numpy/scipy versions whose temporaries differ; memory is deterministic, not timing.
MAX_PEAK_RATIO = 3.0


def test_identify_peaks_at_about_three_times_the_record(tmp_path):
    rec = tmp_path / "long.csv"
    rows = bench.make_record(rec, 30.0)
    code = ("import sys, importlib.util\n"
            f"spec = importlib.util.spec_from_file_location('b', {str(_spec.origin)!r})\n"
            "b = importlib.util.module_from_spec(spec); spec.loader.exec_module(b)\n"
            "import sea_fmu.ident\n"
            f"print(b.traced_ratio(__import__('pathlib').Path({str(rec)!r}), {rows})[1])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    ratio = float(r.stdout.split()[-1])
    assert 1.0 <= ratio <= MAX_PEAK_RATIO, ratio
