"""Real-time pacing of the compiled loop in C, checked without the wall
clock: what the pacer does to the run (nothing: the record is the same bit for bit), what
it counts (one lateness per step), the overrun budget on fed lateness (C and Python keep
the same rule), metrics.json of a completed and of a failed paced run, SIGTERM while paced.

No figure here depends on how fast the machine is: a run that must fail has a 1 us step
(no FMU step is that fast: every step overruns), one that must not fail has a budget as
large as its steps; the only time bound is the signal test's, which is the run's own
length (60 s of paced time: an exit before it is an exit on the signal, not at the end).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sea_fmu.cosim import runner
from sea_fmu.cosim.compiled import CPacer
from sea_fmu.cosim.realtime import OverrunWindow, Pacer, Pacing

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SINE = ROOT / "scenarios" / "load_fixed_sine.yaml"
CLI = [sys.executable, "-m", "sea_fmu.cli"]
#: What a paced run says about its scheduling (whatever this machine permits).
SCHEDULING = re.compile(r"SCHED_FIFO \d+, memory (locked|not locked \(\w+\))"
                        r"|SCHED_OTHER: not permitted \(\w+\)")


def _fast_scenario(tmp_path: Path, stop: float = 0.01) -> Path:
    """Fig. 9 with a 1 us step (and the controller designed for it): no native step is
    that fast, so every paced step overruns; no metrics (too short for them)."""
    text = SINE.read_text()
    text = text.replace("time: {start: 0.0, stop: 5.0, step: 0.001}",
                        f"time: {{start: 0.0, stop: {stop!r}, step: 1.0e-6}}")
    text = text.replace("Ts: 0.001", "Ts: 1.0e-6")
    text = text[:text.index("\nmetrics:")] + "\n"
    path = tmp_path / "fast.yaml"
    path.write_text(text)
    return path


def _run(path, **kw):
    return runner.run(path, write=False, plots=False, progress=False, variants=["two_dof"],
                      native=True, **kw)["two_dof"]


# ----------------------------------------------------------------------------- the run


def test_a_paced_run_gives_the_unpaced_record_bit_for_bit_and_counts_every_step():
    free = _run(SINE, stop_time=0.3)
    paced = _run(SINE, stop_time=0.3, realtime=True, overrun_budget=300, overrun_window=300)
    assert free.engine == paced.engine == "compiled"
    assert free.data.dtype == paced.data.dtype
    for name in free.data.dtype.names:
        assert np.array_equal(free.data[name], paced.data[name]), name
    f = paced.metrics["realtime"]
    assert f["pacer"] == "C" and f["steps"] == 300 and f["failed"] is None
    assert 0 <= f["overruns"] <= f["steps"]
    assert 0.0 <= f["lateness_p50"] <= f["lateness_p99"] <= f["lateness_p999"] \
        <= f["lateness_max"]


# ----------------------------------------------------------------------------- histogram


@pytest.mark.parametrize("scale", [1e-6, 1e-4, 3e-2])  # fine bins, both, coarse bins
def test_the_c_histogram_gives_the_percentiles_to_its_resolution(scale):
    """Lateness fed to the C pacer: its counts add up to the steps, the percentiles are
    numpy's (inverted CDF) to the bin (1 us up to 10 ms, 100 us above), the max exact."""
    rng = np.random.default_rng(3)
    late = rng.exponential(scale, 5000)
    p = CPacer(1e-3, Pacing(budget=0, window=1))
    for x in late:
        p.record(float(x), False)
    f = p.stats()
    assert f["steps"] == late.size and f["overruns"] == 0 and f["failed"] is None
    for q, key in ((50, "lateness_p50"), (99, "lateness_p99"), (99.9, "lateness_p999")):
        exact = float(np.percentile(late, q, method="inverted_cdf"))
        step = 1e-6 if exact <= 1e-2 else 1e-4
        assert exact - 1e-9 <= f[key] <= exact + step + 1e-9, (q, exact, f[key])
    assert f["lateness_max"] == pytest.approx(late.max(), abs=1e-9)  # to the ns
    p.close()


def test_a_c_pacer_without_steps_reports_none():
    p = CPacer(1e-3, Pacing())
    f = p.stats()
    assert f["steps"] == 0 and "lateness_p50" not in f


# ----------------------------------------------------------------------------- budget

#: (budget, window, the steps that overrun, the overrun that breaks the budget or None)
BUDGET_CASES = [
    (0, 1000, [7], 7),                          # none allowed
    (2, 10, [0, 5, 9], 9),                      # 3 in steps 0..9
    (2, 10, [0, 5, 10], None),                  # 3, but in 11 steps
    (2, 10, [0, 5, 10, 14], 14),                # 5, 10, 14: 3 in 10 steps
    (3, 100, [1, 2, 3, 500, 501, 502], None),   # two bursts of 3, far apart
    (3, 100, [1, 2, 3, 500, 501, 502, 503], 503),
    (10, 1000, list(range(0, 10_000, 100)), None),  # one in a hundred, for ever
    (10, 10**9, list(range(0, 10_000, 100)), 1000),  # the same as a count from the start
    (5, 5, [0, 1, 2, 3, 4, 5, 6], None),        # a budget of the window: never exceeded
]


@pytest.mark.parametrize(("budget", "window", "overruns", "breaks"), BUDGET_CASES)
def test_the_budget_is_a_rate_over_a_window_in_c_and_in_python(budget, window, overruns,
                                                               breaks):
    c = CPacer(1e-3, Pacing(budget=budget, window=min(window, 10**9)))
    py = OverrunWindow(budget, window)
    over = set(overruns)
    c_broke = py_broke = None
    for n in range(max(overruns) + 1):
        if c.record(2e-3 if n in over else 1e-5, n in over) and c_broke is None:
            c_broke = n
        if n in over and py_broke is None and py.exceeded(n) is not None:
            py_broke = n
    assert c_broke == breaks and py_broke == breaks
    f = c.stats()
    assert f["overruns"] == len(overruns) and f["steps"] == max(overruns) + 1
    if breaks is not None:
        assert f["failed"]["step"] == breaks + 1
        assert f["failed"]["lateness"] == pytest.approx(2e-3)
        assert f["failed"]["span"] <= window


class _Clock:
    """Advances by each step's work, each sleep, and 1 us per reading (the spin)."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 1e-6
        return self.t

    def sleep(self, dt):
        self.t += dt


def test_the_python_pacer_applies_the_same_rule_on_an_injected_clock():
    """Isolated slow steps pass a budget of 2 in 50 steps; three within 50 steps fail it,
    at the third, with the C pacer's words."""
    clock = _Clock()
    pacer = Pacer(1e-3, 400, budget=2, window=50, clock=clock, sleep=clock.sleep)
    pacer.start()
    slow = {10, 80, 150, 300, 320, 330}  # 300, 320, 330: three in 31 steps
    with pytest.raises(Exception, match=r"step 331 .* 3 overruns in 31 steps exceed the "
                                        r"budget of 2 in any 50 steps") as info:
        for n in range(400):
            clock.t += 1.5e-3 if n in slow else 2e-4
            pacer(1)
    f = info.value.figures
    assert f["steps"] == 331 and f["overruns"] == 6 and f["failed"]["step"] == 331


# ----------------------------------------------------------------------------- metrics.json


def _cli(*args, cwd=None):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=900)  # generous: a first native build under load


def test_metrics_json_of_a_completed_paced_run(tmp_path):
    out = tmp_path / "res"
    p = _cli("run", str(SINE), "--native", "--realtime", "--stop-time", "0.2",
             "--overrun-budget", "200", "--overrun-window", "200", "--variant", "two_dof",
             "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "realtime: C pacer, SCHED_OTHER (no real-time priority asked for)" in p.stderr
    f = json.loads((out / "metrics.json").read_text())["variants"]["two_dof"]["metrics"][
        "realtime"]
    assert f["steps"] == 200 and f["budget"] == 200 and f["window"] == 200
    assert f["failed"] is None and f["pacer"] == "C"
    assert all(math.isfinite(f[k]) for k in ("lateness_p50", "lateness_p99",
                                             "lateness_p999", "lateness_max"))
    line = next(x for x in p.stdout.splitlines() if "realtime: 200 steps paced" in x)
    assert "p99.9" in line and "overruns (budget 200 in any 200 steps)" in line


@pytest.mark.parametrize("native", [True, False], ids=["C pacer", "Python pacer"])
def test_metrics_json_of_a_failed_paced_run_has_its_figures(tmp_path, native):
    out = tmp_path / "res"
    p = _cli("run", str(_fast_scenario(tmp_path)), *(["--native"] if native else []),
             "--realtime", "--overrun-budget", "3", "--overrun-window", "100",
             "--variant", "two_dof", "--no-plots", "--out", str(out))
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert re.search(r"variant 'two_dof': fell behind the wall clock: step 4 at t = 4e-06 s "
                     r"finished [0-9.]+ ms after its deadline; 4 overruns in 4 steps exceed "
                     r"the budget of 3 in any 100 steps; no result was written", p.stderr)
    assert re.search(r"two_dof: realtime: 4 steps paced .*4 overruns .*failed at step 4",
                     p.stderr)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["variants"] == {}
    failed = doc["incomplete"]["failed"]
    assert failed["variant"] == "two_dof" and "fell behind" in failed["error"]
    f = failed["realtime"]
    assert f["pacer"] == ("C" if native else "Python")
    assert f["steps"] == 4 and f["overruns"] == 4 and f["failed"]["step"] == 4
    assert f["failed"]["span"] == 4 and f["lateness_max"] >= f["failed"]["lateness"] > 0
    assert sorted(os.listdir(out)) == ["metrics.json"]  # no CSV of a failed run


def test_realtime_priority_says_what_it_got(tmp_path):
    p = _cli("run", str(SINE), "--native", "--realtime", "--rt-priority", "10",
             "--stop-time", "0.05", "--overrun-budget", "50", "--overrun-window", "50",
             "--variant", "two_dof", "--no-plots", "--out", str(tmp_path / "res"))
    assert p.returncode == 0, p.stderr
    got = re.search(r"realtime: C pacer, (.*)", p.stderr).group(1)
    assert SCHEDULING.fullmatch(got), got
    f = json.loads((tmp_path / "res" / "metrics.json").read_text())["variants"]["two_dof"][
        "metrics"]["realtime"]
    assert f["scheduling"] == got


@pytest.mark.parametrize(("args", "culprit"), [
    (["--overrun-budget", "11", "--overrun-window", "10"], "--overrun-budget"),
    (["--overrun-window", "0"], "--overrun-window"),
    (["--rt-priority", "100"], "--rt-priority"),
])
def test_bad_realtime_options_exit_2_naming_the_option(tmp_path, args, culprit):
    p = _cli("run", str(SINE), "--native", "--realtime", *args, "--out", str(tmp_path / "r"))
    assert p.returncode == 2 and culprit in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "r").exists()


# ----------------------------------------------------------------------------- signals


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_a_paced_run_promptly(tmp_path, sig, code):
    """60 s of paced steps; the signal once pacing has begun: the run exits with 128 +
    the signal long before its 60 s are over (the bound is the run's own length)."""
    out = tmp_path / "res"
    proc = subprocess.Popen([*CLI, "run", str(SINE), "--native", "--realtime",
                             "--stop-time", "60", "--overrun-budget", "1000",
                             "--variant", "two_dof", "--no-plots", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()  # "realtime: C pacer, ..." once the loop is paced
        assert line.startswith("realtime: C pacer"), line
        time.sleep(0.5)
        sent = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert "interrupted" in err and took < 59.0
    f = json.loads((out / "metrics.json").read_text())["incomplete"]["failed"]["realtime"]
    assert 0 < f["steps"] < 60_000 and f["failed"] is None


def test_the_cli_defaults_are_the_library_s():
    import inspect

    from sea_fmu.cli.app import run_command
    from sea_fmu.cosim.realtime import DEFAULT_BUDGET, DEFAULT_WINDOW

    params = inspect.signature(run_command).parameters
    assert params["overrun_budget"].default == DEFAULT_BUDGET
    assert params["overrun_window"].default == DEFAULT_WINDOW
    assert params["rt_priority"].default == 0


def test_the_c_paced_run_hands_out_status_lines():
    """A status line is due every 0.05 s here; the paced run lasts at least its 0.3 s (its
    last deadline), and a line is given between two calls once due: at least one."""
    from sea_fmu.cosim.compiled import run_as_master

    prep = runner.prepare(SINE, stop_time=0.3, write=False, native=True,
                          variants=["two_dof"])
    master = runner.build_master(prep.scenario, prep.infos, prep.runs[0])
    lines: list[str] = []
    pacing = Pacing(budget=300, window=300, status=lines.append, status_every=0.05)
    run_as_master(master, pacing=pacing)
    assert lines[0].startswith("realtime: C pacer, ")
    done = [int(re.match(r"paced (\d+) of 300 steps", x).group(1)) for x in lines[1:]]
    assert done and done == sorted(done) and done[-1] <= 300
    assert pacing.figures["steps"] == 300
