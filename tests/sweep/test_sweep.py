"""``sea-fmu sweep``: definitions, samples, executors, the journal, failed and rerun samples.

A short Fig. 9 loop (native FMUs, 1.2 s) keeps every sweep here to a few seconds;
the pools are the real ones (forked and spawned worker processes, a Dask
``LocalCluster`` with two worker processes), and the batches of runs per task are
forced above one where it matters (a small sweep would send one run per task).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from sea_fmu.sweep.results import JOURNAL, JournalError
from sea_fmu.sweep.run import (
    DaskExecutor,
    LocalExecutor,
    batch_size,
    default_start_method,
    run_only,
    run_sweep,
)
from sea_fmu.sweep.spec import SweepError, load_sweep, noise_seed_values

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]

SCENARIO = """\
name: sweep_test
description: a short Fig. 9 loop (load fixed, 2 Hz sine, sensor noise)
time: {start: 0.0, stop: 1.2, step: 0.001}
instances:
  controller:
    fmu: SeaController
    native: true
    parameters: {mode: 0, Ts: 0.001}
  plant:
    fmu: SeaPlant
    native: true
    parameters: {load_mode: 0, noise_variance: 0.01, seed: 1}
connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}
sources:
  controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}
record: [controller.tau_ref, plant.tau_L]
variants:
  two_dof: {controller.structure: 0}
  pi: {controller.structure: 1, controller.Kp: 204.0, controller.Ki: 111.0}
metrics:
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: controller.omega_d, after: 0.2}
"""
SWEEP = """\
sweep:
  method: lhs
  samples: 6
  seed: 11
  noise_seeds: [plant.seed]
  parameters:
    plant.J_A: {kind: uniform, relative: 0.2}
    plant.K_s: {kind: normal, relative_std: 0.05}
  spec:
    - {metric: tracking.rms_error, variant: two_dof, max: 0.01}
"""
#: The first line of the sweep: section in a file written by :func:`write`.
FIRST = SCENARIO.count("\n") + 1


def write(folder: Path, sweep: str = SWEEP, name: str = "s.yaml") -> Path:
    path = folder / name
    path.write_text(SCENARIO + textwrap.dedent(sweep))
    return path


def cli_app():
    from sea_fmu.cli.sweep import sweep_cmd

    app = typer.Typer()
    app.command()(sweep_cmd)
    return app


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The test sweep run once on two local processes: its folder and table."""
    folder = tmp_path_factory.mktemp("ref")
    sweep = load_sweep(write(folder))
    res = run_sweep(sweep, folder / "out", LocalExecutor(2), progress=False, plots=True)
    return sweep, res, folder / "out"


# ----------------------------------------------------------------------------- definitions

BAD = [  # (sweep section, line offset from the sweep: key, path, message fragment)
    ("sweep:\n  sampels: 4\n  parameters: {plant.J_A: {kind: uniform, relative: 0.2}}\n",
     1, "sweep.sampels", "unknown key 'sampels' (did you mean 'samples'?)"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.J_A: {kind: uniform, relative: 0.2, "
     "low: 1.0}\n", 3, "sweep.parameters['plant.J_A']", "not both"),
    ("sweep:\n  samples: 4\n  parameters:\n    plnt.J_A: {kind: uniform, relative: 0.2}\n",
     3, "sweep.parameters['plnt.J_A']", "unknown instance 'plnt'"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.J_X: {kind: uniform, relative: 0.2}\n",
     3, "sweep.parameters['plant.J_X']", "has no variable 'J_X'"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.load_mode: {kind: uniform, low: 0, "
     "high: 2}\n", 3, "sweep.parameters['plant.load_mode']", "is Integer; this needs Real"),
    ("sweep:\n  method: grid\n  parameters:\n    plant.J_A: {kind: uniform, relative: 0.2}\n",
     3, "sweep.parameters['plant.J_A']", "method grid takes values and linspace only"),
    ("sweep:\n  method: sobol\n  samples: 100\n  parameters:\n"
     "    plant.J_A: {kind: uniform, relative: 0.2}\n", 2, "sweep.samples",
     "a power of two samples"),
    ("sweep:\n  parameters:\n    plant.J_A: {kind: uniform, relative: 0.2}\n",
     0, "sweep.samples", "method lhs needs a number of samples"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.J_A: {kind: normal}\n",
     3, "sweep.parameters['plant.J_A']", "exactly one of 'std' or 'relative_std'"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.J_A: {kind: triangle, low: 1}\n",
     3, "sweep.parameters['plant.J_A']", "unknown kind 'triangle'"),
    ("sweep:\n  samples: 4\n  parameters:\n    controller.structure: {kind: values, "
     "values: [0, 1]}\n", 3, "sweep.parameters['controller.structure']",
     "also set by variant 'two_dof'"),
    ("sweep:\n  samples: 4\n  noise_seeds: [plant.J_L]\n  parameters:\n"
     "    plant.J_A: {kind: uniform, relative: 0.2}\n", 2, "sweep.noise_seeds[0]",
     "is Real; this needs Integer"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.J_A: {kind: uniform, relative: 0.2}\n"
     "  spec:\n    - {metric: trackin.rms_error, max: 1}\n", 5, "sweep.spec[0].metric",
     "unknown metric 'trackin'"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.J_A: {kind: uniform, relative: 0.2}\n"
     "  spec:\n    - {metric: tracking.rms_error, variant: p1, max: 1}\n", 5,
     "sweep.spec[0].variant", "unknown variant 'p1'"),
    ("sweep:\n  samples: 4\n  parameters:\n    plant.J_A: {kind: loguniform, relative: 1.5}\n",
     3, "sweep.parameters['plant.J_A']", "relative must be below 1"),
]


@pytest.mark.parametrize(("section", "offset", "path", "fragment"), BAD,
                         ids=[b[2] + ":" + b[3][:20] for b in BAD])
def test_bad_definition_exits_2_with_file_line(tmp_path, section, offset, path, fragment):
    f = write(tmp_path, section)
    r = CliRunner().invoke(cli_app(), [str(f), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert f"sea-fmu: {f}:{FIRST + offset}: {path}: " in r.output, r.output
    assert fragment in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "o").exists()


def test_no_sweep_section_and_a_bad_scenario_are_exit_2(tmp_path):
    f = tmp_path / "plain.yaml"
    f.write_text(SCENARIO)
    r = CliRunner().invoke(cli_app(), [str(f)])
    assert r.exit_code == 2 and f"{f}:1: sweep: the scenario has no 'sweep:'" in r.output
    f = write(tmp_path, SWEEP, "bad.yaml")
    f.write_text(f.read_text().replace("coupling", "x").replace("record:", "recrd:"))
    r = CliRunner().invoke(cli_app(), [str(f)])
    assert r.exit_code == 2 and f"{f}:19: recrd: unknown key" in r.output, r.output


# ----------------------------------------------------------------------------- samples


def test_samples_are_reproducible_latin_and_seeded(tmp_path):
    a, b = load_sweep(write(tmp_path)), load_sweep(write(tmp_path))
    assert a.samples == b.samples and a.fingerprint == b.fingerprint
    other = load_sweep(write(tmp_path, SWEEP.replace("seed: 11", "seed: 12"), "o.yaml"))
    assert other.samples != a.samples
    # J_A: uniform on nominal x [0.8, 1.2], one sample in each of the 6 strata (LHS)
    nominal = a.nominal["plant.J_A"]
    x = np.array([s["plant.J_A"] for s in a.samples]) / nominal
    strata = np.floor((x - 0.8) / 0.4 * 6).astype(int)
    assert sorted(strata) == list(range(6))
    # noise seeds: SeedSequence([seed, index]), 31 bits, the same in every variant
    for i in range(a.n_samples):
        word = np.random.SeedSequence([11, i]).generate_state(1, np.uint32)[0]
        assert a.overrides(i)["plant.seed"] == int(word) // 2
    assert noise_seed_values(11, 0, []) == {}


def test_grid_is_the_full_factorial(tmp_path):
    sec = ("sweep:\n  method: grid\n  parameters:\n"
           "    plant.J_A: {kind: values, values: [0.0006, 0.0007]}\n"
           "    plant.K_s: {kind: linspace, start: 0.04, stop: 0.05, num: 3}\n")
    sw = load_sweep(write(tmp_path, sec))
    assert sw.n_samples == 6 and sw.n_runs == 12
    assert {(s["plant.J_A"], s["plant.K_s"]) for s in sw.samples} == \
        {(j, k) for j in (0.0006, 0.0007) for k in np.linspace(0.04, 0.05, 3)}


# ----------------------------------------------------------------------------- executors


def test_table_has_every_row_sorted_and_written(reference):
    sweep, res, out = reference
    rows = read_csv(out / "sweep.csv")
    assert [(int(r["sample"]), r["variant"]) for r in rows] == \
        [(i, v) for i in range(6) for v in ("two_dof", "pi")]
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    assert float(rows[0]["plant.J_A"]) == sweep.samples[0]["plant.J_A"]
    assert rows[0]["plant.seed"] == rows[1]["plant.seed"] == str(sweep.seeds(0)["plant.seed"])
    # the PI loop tracks worse than the 2-DOF one in every sample (paper Fig. 9)
    for two, pi in zip(rows[::2], rows[1::2], strict=True):
        assert float(pi["tracking.rms_error"]) > float(two["tracking.rms_error"])
    import pyarrow.parquet as pq

    t = pq.read_table(out / "sweep.parquet")
    assert t.num_rows == 12 and t.column("tracking.rms_error").to_pylist() == \
        [float(r["tracking.rms_error"]) for r in rows]
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["executor"] == {"kind": "local", "workers": 2,
                               "start_method": default_start_method()}
    assert doc["counts"] == {"ok": 12}
    assert doc["pass_rates"][0]["runs"] == 6 and doc["pass_rates"][0]["variant"] == "two_dof"
    assert doc["definition"]["fingerprint"] == sweep.fingerprint
    assert (out / "hist_tracking.rms_error.png").stat().st_size > 0
    assert (out / "vs_tracking.rms_error.png").exists() and (out / "pass_rate.png").exists()


def test_dask_local_cluster_gives_the_same_table(reference, tmp_path):
    sweep, _, out = reference
    res = run_sweep(sweep, tmp_path / "dask", DaskExecutor("local", 2, batch=5), progress=False,
                    plots=False)
    assert res.ran == 12
    assert (tmp_path / "dask" / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()
    doc = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert doc["executor"]["kind"] == "dask"
    workers = {json.loads(line)["worker"] for line in
               (tmp_path / "dask" / JOURNAL).read_text().splitlines()[1:]}
    assert len(workers) == 2, "both Dask workers ran jobs"


@pytest.mark.skipif(default_start_method() != "fork", reason="spawn is the only start here")
def test_spawned_workers_give_the_same_table(reference, tmp_path):
    """Forked workers inherit the caller's checked scenario and libraries; spawned ones
    start afresh: the same table."""
    sweep, _, out = reference
    ex = LocalExecutor(2, start_method="spawn", batch=4)
    res = run_sweep(sweep, tmp_path / "spawn", ex, progress=False, plots=False)
    assert res.ran == 12 and ex.describe()["start_method"] == "spawn"
    assert (tmp_path / "spawn" / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()


@pytest.mark.parametrize(("n_jobs", "workers", "size"), [
    (12, 2, 1), (1024, 2, 16), (200, 2, 12), (5, 8, 1), (10_000, 1, 16)])
def test_batch_size_keeps_eight_tasks_per_worker_at_most_max_batch(n_jobs, workers, size):
    assert batch_size(n_jobs, workers) == size


@pytest.mark.parametrize("batch", [None, 3], ids=["one-run-tasks", "batches-of-3"])
def test_a_killed_worker_does_not_lose_a_row(reference, tmp_path, batch):
    sweep, _, out = reference
    ex = LocalExecutor(2, batch=batch)
    killed: list[int] = []

    def kill_one(row):
        pid = int(row["worker"].rpartition(":")[2])  # the worker that ran this row
        if not killed and pid in ex.pids:
            killed.append(pid)
            os.kill(pid, signal.SIGKILL)
            time.sleep(0.5)  # no job is handed out before the pool sees the death

    res = run_sweep(sweep, tmp_path / "k", ex, progress=False, plots=False, on_row=kill_one)
    assert killed and res.ran == 12
    assert ex.pools_started == 2, "the pool was started again after the kill"
    assert (tmp_path / "k" / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()


KILLER = """\
import os, signal, sys
from sea_fmu.sweep.spec import load_sweep
from sea_fmu.sweep.run import LocalExecutor, run_sweep

def stop(row, seen=[]):
    seen.append(row)
    if len(seen) == 5:
        os.kill(os.getpid(), signal.SIGKILL)

if __name__ == "__main__":
    run_sweep(load_sweep(sys.argv[1]), sys.argv[2], LocalExecutor(1), progress=False,
              plots=False, on_row=stop)
"""


def test_resume_after_a_kill_runs_only_what_is_missing(reference, tmp_path):
    sweep, _, out = reference
    script = tmp_path / "killer.py"
    script.write_text(KILLER)
    folder = tmp_path / "r"
    p = subprocess.run([sys.executable, str(script), str(sweep.file), str(folder)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == -signal.SIGKILL, p.stderr
    lines = (folder / JOURNAL).read_text().splitlines()
    kept = len(lines) - 1
    assert kept >= 5 and not (folder / "sweep.csv").exists()
    with open(folder / JOURNAL, "a") as fh:  # a line cut short by the kill
        fh.write('{"sample": 5, "variant": "p')
    with pytest.raises(JournalError, match="--resume continues it"):
        run_sweep(sweep, folder, LocalExecutor(1), progress=False, plots=False)
    other = load_sweep(write(tmp_path, SWEEP.replace("seed: 11", "seed: 3"), "other.yaml"))
    with pytest.raises(JournalError, match="made by another sweep"):
        run_sweep(other, folder, LocalExecutor(1), resume=True, progress=False, plots=False)
    r = CliRunner().invoke(cli_app(), [str(sweep.file), "--out", str(folder), "--resume",
                                       "--workers", "2", "--no-plots"])
    assert r.exit_code == 0, r.output
    assert f"{12 - kept} run now" in r.output
    # the limit in the unit of its figure (an error of tau_L, from the FMU interface)
    assert "pass: two_dof: tracking.rms_error <= 0.01 N.m: " in r.output, r.output
    assert (folder / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()


def test_an_interrupted_rerun_keeps_the_old_sweep_and_resume_replaces_it(reference,
                                                                         tmp_path):
    """A finished sweep's folder (and a stale plot in it); the same sweep again without
    --resume, interrupted after 3 rows: the folder is as it was, the 3 rows are in
    out.incomplete/rows.jsonl; a new sweep without --resume is refused (it would drop
    them); --resume makes only the 9 missing runs, then the results with the journal
    replace the folder whole (the reference's sweep.csv byte for byte, no stale plot)
    and out.incomplete is gone (sea_fmu.cosim.results_folder)."""
    sweep, _, ref_out = reference
    out, inc = tmp_path / "out", tmp_path / "out.incomplete"
    run_sweep(sweep, out, LocalExecutor(1), progress=False, plots=False)
    (out / "hist_old.png").write_bytes(b"a plot of an earlier sweep")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    seen = []

    def stop(row):
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, LocalExecutor(1), progress=False, plots=False, on_row=stop)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert len((inc / JOURNAL).read_text().splitlines()) == 1 + 3
    with pytest.raises(JournalError, match="out.incomplete/rows.jsonl holds the rows of a "
                                           "sweep: --resume continues it"):
        run_sweep(sweep, out, LocalExecutor(1), progress=False, plots=False)
    res = run_sweep(sweep, out, LocalExecutor(2), resume=True, progress=False, plots=False)
    assert res.ran == 12 - 3 and res.out_dir == out
    assert sorted(os.listdir(out)) == [JOURNAL, "sweep.csv", "sweep.json", "sweep.parquet"]
    assert (out / "sweep.csv").read_bytes() == (ref_out / "sweep.csv").read_bytes()
    assert len((out / JOURNAL).read_text().splitlines()) == 1 + 12
    assert not inc.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# ----------------------------------------------------------------------------- failures, reruns


def test_a_failed_run_is_a_row_with_its_error(tmp_path):
    """Each swept value alone is checked before any run (a negative J_A is refused:
    tests/sweep/test_adversarial_sweep.py); a combination the plant refuses at initialisation
    (J_A = 1e-5 kg.m2 with K_s = 100 N.m/rad needs an RK4 substep below max_substep,
    each alone does not) is a failed row with the FMU's message."""
    sec = ("sweep:\n  method: grid\n  parameters:\n"
           "    plant.J_A: {kind: values, values: [0.00069, 0.00001]}\n"
           "    plant.K_s: {kind: values, values: [0.0484, 100.0]}\n")
    sw = load_sweep(write(tmp_path, sec))
    res = run_sweep(sw, tmp_path / "f", LocalExecutor(1), progress=False, plots=True)
    rows = read_csv(tmp_path / "f" / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok"] * 6 + ["failed"] * 2
    assert all("max_substep" in r["error"] for r in rows[6:]), rows[6]["error"]
    assert rows[6]["tracking.rms_error"] == ""
    assert res.counts == {"ok": 6, "failed": 2}


def test_a_sample_rerun_alone_gives_the_same_numbers(reference):
    sweep, res, _ = reference
    rows = run_only(sweep, 4)
    table = [r for r in res.table.rows if r["sample"] == 4]
    assert [r["variant"] for r in rows] == ["two_dof", "pi"]
    for alone, row in zip(rows, table, strict=True):
        assert alone["metrics"] and all(row[k] == v for k, v in alone["metrics"].items())
    r = CliRunner().invoke(cli_app(), [str(sweep.file), "--only", "4"])
    assert r.exit_code == 0, r.output
    assert f"  tracking.rms_error = {table[0]['tracking.rms_error']!r}" in r.output
    r = CliRunner().invoke(cli_app(), [str(sweep.file), "--only", "6"])
    assert r.exit_code == 2 and "samples 0 to 5" in r.output
    with pytest.raises(SweepError):
        run_only(sweep, -1)


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("robustness*.yaml")),
                         ids=lambda p: p.stem)
def test_robustness_scenarios_are_valid_sweeps(path):
    sw = load_sweep(path)
    assert sw.n_samples >= 500 and sw.section.method == "lhs"
    assert set(sw.refs) == {f"plant.{p}" for p in ("J_A", "b_f", "K_s", "K_pv", "K_iv")}
    for ref in sw.refs:
        lo, hi = sw.resolved[ref]["low"], sw.resolved[ref]["high"]
        assert lo == pytest.approx(0.8 * sw.nominal[ref]) and hi == pytest.approx(
            1.2 * sw.nominal[ref])
    assert set(sw.variants) == {"two_dof", "pi"} and sw.section.spec
    assert "mismatch" in sw.prepared.scenario.description


def test_samples_override_draws_a_smaller_study_of_the_same_definition(tmp_path):
    path = write(tmp_path)
    full, small = load_sweep(path), load_sweep(path, samples=3)
    assert (small.n_samples, small.n_runs) == (3, 6) and full.n_samples == 6
    assert small.fingerprint != full.fingerprint  # a journal of one is not the other's
    assert small.resolved == full.resolved
    r = CliRunner().invoke(cli_app(), [str(path), "--samples", "3", "--only", "2"])
    assert r.exit_code == 0 and "sample 2 pi: ok" in r.output, r.output
    grid = write(tmp_path, "sweep:\n  method: grid\n  parameters:\n"
                           "    plant.J_A: {kind: values, values: [0.0006, 0.0007]}\n", "g.yaml")
    with pytest.raises(SweepError, match=rf"g.yaml:{FIRST + 1}: sweep.method: .*cannot be "):
        load_sweep(grid, samples=4)


def _synthetic_table(y_of_x, n=400, seed=3):
    from sea_fmu.sweep.results import Table

    rng = np.random.default_rng(seed)
    x, z = rng.random(n), rng.random(n)
    rows = [{"sample": i, "variant": "v", "status": "ok", "p.x": float(x[i]), "p.z": float(z[i]),
             "m.y": float(y_of_x(x[i], rng))} for i in range(n)]
    return Table([], rows, ["p.x", "p.z"], [], ["m.y"])


@pytest.mark.parametrize(("shape", "x_share_above_level", "rho_x_small"), [
    (lambda x, rng: (x - 0.5) ** 2 + 0.002 * rng.standard_normal(), True, True),  # U
    (lambda x, rng: x + 0.1 * rng.standard_normal(), True, False),                # monotonic
    (lambda x, rng: rng.standard_normal(), False, True),                           # none
], ids=["minimum-inside", "monotonic", "no-relation"])
def test_variance_share_sees_what_spearman_misses(shape, x_share_above_level, rho_x_small):
    from sea_fmu.sweep.results import sensitivities, significance_level, variance_shares

    t = _synthetic_table(shape)
    v = variance_shares(t, ["v"], ["m.y"])["v"]
    rho = sensitivities(t, ["v"], ["m.y"])["v"]["m.y"]
    assert v["bins"] == 20
    sx, sz = v["shares"]["m.y"]["p.x"], v["shares"]["m.y"]["p.z"]
    assert (sx >= v["significant"]) == x_share_above_level
    if x_share_above_level:  # z is unrelated: the bins' scatter only
        assert sx > 5 * sz
    assert (abs(rho["p.x"]) < significance_level(400)) == rho_x_small


def test_the_statistics_without_scipy_stats_are_scipys():
    """The sweep's statistics avoid importing scipy.stats (about a second of CPU): the
    Spearman statistic is scipy's to rounding (its ranks are exact, ties included), the
    normal and F quantiles are the special functions scipy.stats calls (equal)."""
    from scipy import stats

    from sea_fmu.sweep.results import share_level, significance_level, spearman

    rng = np.random.default_rng(11)
    cases = [(rng.random(50), rng.random(50)),
             (rng.integers(0, 5, 200).astype(float), rng.integers(0, 3, 200).astype(float)),
             (np.arange(30.0), np.arange(30.0) ** 3), (np.arange(30.0), -np.arange(30.0)),
             (rng.random(7), np.r_[1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 0.5])]
    for x, y in cases:
        assert spearman(x, y) == pytest.approx(stats.spearmanr(x, y).statistic, rel=1e-13,
                                               abs=1e-15)
    for n in (3, 10, 400, 1024):
        assert significance_level(n) == float(stats.norm.ppf(0.975) / np.sqrt(n - 1))
    for n, bins in [(400, 20), (1024, 32), (12, 3)]:
        F = float(stats.f.ppf(0.95, bins - 1, n - bins))
        assert share_level(n, bins) == pytest.approx(F * (bins - 1) / (F * (bins - 1) + n - bins),
                                                     rel=1e-14)


@pytest.mark.parametrize(("n", "d", "seed"), [(512, 5, 0), (1, 1, 3), (97, 3, 12345)])
def test_latin_hypercube_is_scipys_to_the_last_bit(n, d, seed):
    """sea_fmu's Latin hypercube (no scipy.stats import) draws the points that
    scipy.stats.qmc.LatinHypercube draws from the same generator: bit-identical, one
    process, one machine (a scipy release that changes its algorithm fails here)."""
    from scipy.stats import qmc

    from sea_fmu.sweep.spec import latin_hypercube

    def rng():
        return np.random.default_rng(np.random.SeedSequence(seed))

    np.testing.assert_array_equal(latin_hypercube(rng(), n, d),
                                  qmc.LatinHypercube(d=d, rng=rng()).random(n))
