"""Adversarial cases of the "hangs and unbounded work" class and exact CSV time.

* **Bounds** on the Model Exchange solver (``substeps``, ``rtol``, ``method``) and the
  HIL bridge (``timeout``, ``max_missed``): refused, naming the limit, where the value
  enters, by one rule: the scenario (``sea-fmu validate``, exit 2) and the FMU or
  solver that receives it (:class:`sea_fmu.cosim.me.MeSettings`, the bridge FMU's
  initialisation through :func:`sea_fmu.hil.bridge.check_settings`).
* **Signals during waits**: ``sea-fmu run`` of a bridged scenario whose rig never
  answers (the HELLO) or answers the HELLO and drops every step (the wait inside
  ``doStep``), with the bridge's ``timeout`` at its largest (30 s) and one try:
  SIGTERM / SIGINT make it exit 143 / 130 well before that timeout could have
  expired. The assertion is "exited within 20 s of the signal", far above the
  0.1 s slice and below the 30 s timeout, so a busy machine cannot trip it and a
  wait that ignores the signal cannot pass it. The pacer's and the helpers' waits
  are checked by counting their slices on a fake clock, not by timing them.
* **Delay line**: the ring buffer gives the queue-copying plant's results bit for
  bit (both run here, in this process), is restored by get/set FMU state, and a
  step's allocations do not grow with ``T_d / h`` (tracemalloc peak per step: the
  old plant's grows by the queue it copies, the new one's does not).
* **Exact time**: a grid of 1e-13 s steps that ``validate`` accepts is written to
  the CSV with times that parse to exactly the Parquet column and the run's
  ``t0 + n h`` grid, all distinct (the 12-decimal CSV merged them ten by ten).

Timeouts used here and why they cannot fire on a working machine: waiting for a
child process to reach the rig (300 s: interpreter start, FMU imports and a
possible first FMU build on a loaded 2-core machine), and ``proc.wait(60)`` as a
guard that turns a hang into a failure instead of a stuck suite.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import tracemalloc
from collections import deque
from pathlib import Path

import numpy as np
import pytest
import yaml

from sea_fmu.core import waiting
from sea_fmu.core.params import SeaParams
from sea_fmu.core.plant import DelayLine, LoadMode, NonFiniteError, SeaPlantModel
from sea_fmu.cosim import me
from sea_fmu.cosim.interrupt import Interrupted, deferred
from sea_fmu.cosim.realtime import Pacer
from sea_fmu.fmu.build import fmu_path
from sea_fmu.hil import bridge
from sea_fmu.hil.bridge import BridgeClient, BridgeSettingError, WaitInterrupted, check_settings
from sea_fmu.hil.rig import VirtualRig

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
LOOPBACK = "127.0.0.1"
#: How long a child process may take to reach the rig (see the module notes) [s].
REACH = 300.0
#: The bound on the exit after the signal [s] (see the module notes).
EXIT_WITHIN = 20.0


def _bench():
    """benchmarks/bench_plant_delay.py, which holds the queue-copying plant (the old one)."""
    spec = importlib.util.spec_from_file_location(
        "bench_plant_delay", ROOT / "benchmarks" / "bench_plant_delay.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


OLD = _bench()


def cli(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=600, **kwargs)


# ============================================================================ bounds
@pytest.mark.parametrize("kwargs, words", [
    ({"solver": "rk4", "substeps": me.MAX_SUBSTEPS + 1}, "MAX_SUBSTEPS = 10000"),
    ({"solver": "euler", "substeps": 10 ** 9}, "MAX_SUBSTEPS"),
    ({"solver": "rk4", "substeps": math.inf}, "whole number"),
    ({"solver": "rk4", "substeps": math.nan}, "whole number"),
    ({"solver": "rk4", "substeps": 2.5}, "whole number"),
    ({"solver": "rk4", "substeps": True}, "whole number"),
    ({"solver": "rk4", "substeps": "10"}, "whole number"),
    ({"rtol": 1e-300}, "RTOL_MIN = 1e-14"),
    ({"rtol": 5e-324}, "RTOL_MIN"),
    ({"rtol": "1e-6"}, "rtol: must be in (0, 1)"),
    ({"rtol": True}, "rtol: must be in (0, 1)"),
    ({"rtol": math.nan}, "rtol: must be in (0, 1)"),
    ({"solver": ["cvode"]}, "solver: must be one of"),
    ({"solver": "CVODE"}, "solver: must be one of"),
])
def test_me_settings_refuse_unbounded_or_mistyped_values(kwargs, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        me.MeSettings(**kwargs)


def test_me_settings_accept_the_limits_themselves_and_normalise_types():
    s = me.MeSettings("rk4", me.RTOL_MIN, float(me.MAX_SUBSTEPS))
    assert (s.rtol, s.substeps) == (1e-14, 10_000) and type(s.substeps) is int
    assert me.MeSettings("euler", np.float64(1e-6), np.int64(3)).substeps == 3


def _me_scenario(tmp_path: Path, solver: dict) -> Path:
    doc = yaml.safe_load((ROOT / "scenarios" / "load_fixed_sine_me.yaml").read_text())
    doc["instances"]["plant"]["solver"] = solver
    doc["time"]["stop"] = 0.01
    doc.pop("metrics", None)  # their windows start later than this short run
    path = tmp_path / "me.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("solver, words", [
    ({"method": "rk4", "substeps": 10001}, "MAX_SUBSTEPS"),
    ({"method": "cvode", "rtol": 1e-20}, "RTOL_MIN"),
])
def test_validate_refuses_unbounded_me_solver_settings(tmp_path, solver, words):
    r = cli("validate", _me_scenario(tmp_path, solver))
    assert r.returncode == 2, r.stderr
    assert "instances.plant.solver" in r.stderr and words in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("timeout, max_missed, field", [
    (bridge.MAX_TIMEOUT * (1 + 1e-15) + 1e-12, 3, "timeout"), (1e9, 3, "timeout"),
    (math.inf, 3, "timeout"), (math.nan, 3, "timeout"), (0.0, 3, "timeout"),
    (-1.0, 3, "timeout"), (True, 3, "timeout"), ("0.1", 3, "timeout"),
    (10 ** 400, 3, "timeout"), (0.1, bridge.MAX_MISSED + 1, "max_missed"),
    (0.1, 2 ** 63, "max_missed"), (0.1, 0, "max_missed"), (0.1, True, "max_missed"),
    (0.1, 3.0, "max_missed"),
])
def test_bridge_settings_are_bounded_and_typed(timeout, max_missed, field):
    with pytest.raises(BridgeSettingError) as exc:
        check_settings(timeout, max_missed)
    assert exc.value.field == field and str(exc.value).startswith(f"{field}: ")
    with pytest.raises(BridgeSettingError):  # the client applies the same rule
        BridgeClient(LOOPBACK, 50007, timeout=timeout, max_missed=max_missed)


def test_bridge_limits_themselves_are_accepted_and_the_hello_fits_its_budget():
    assert check_settings(bridge.MAX_TIMEOUT, bridge.MAX_MISSED) == (30.0, 1000)
    cases = {(30.0, 1000): 1, (10.0, 1000): 3, (0.1, 3): 3, (0.02, 1000): 1000,
             (0.05, 1000): 600}
    for (timeout, missed), tries in cases.items():
        with BridgeClient(LOOPBACK, 50007, timeout=timeout, max_missed=missed) as c:
            assert c.hello_tries == tries
            assert c.hello_tries * c.timeout <= bridge.MAX_HELLO_WAIT + 1e-9


def _bridge_scenario(tmp_path: Path, name: str, stop: float = 0.05, **params) -> Path:
    """load_fixed_sine (variant two_dof) with the plant swapped to SeaPlantBridge."""
    doc = yaml.safe_load((ROOT / "scenarios" / "load_fixed_sine.yaml").read_text())
    doc["instances"]["plant"]["fmu"] = "SeaPlantBridge"
    doc["instances"]["plant"]["parameters"].update(params)
    doc["time"]["stop"] = stop
    doc["variants"] = {"two_dof": doc["variants"]["two_dof"]}
    doc.pop("metrics", None)  # their windows start later than this short run
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("params, words", [
    ({"timeout": 31.0}, "timeout: must be finite, > 0 and at most MAX_TIMEOUT = 30 s"),
    ({"timeout": 1.0e6}, "MAX_TIMEOUT"),
    ({"max_missed": 5000}, "max_missed: must be an integer in 1..1000"),
])
def test_validate_refuses_unbounded_bridge_settings(tmp_path, params, words):
    r = cli("validate", _bridge_scenario(tmp_path, "bad", host=LOOPBACK, port=50007, **params))
    assert r.returncode == 2, r.stdout + r.stderr
    assert words in r.stderr and "plant (SeaPlantBridge)" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.fixture(scope="module")
def bridge_fmu(tmp_path_factory):
    from fmpy import extract, read_model_description
    from fmu_harness import BuiltFmu

    root = tmp_path_factory.mktemp("bridge")
    path = fmu_path("SeaPlantBridge", root / "out")
    return BuiltFmu("SeaPlantBridge", path, read_model_description(str(path)),
                    extract(str(path), unzipdir=str(root / "unzip")))


@pytest.mark.parametrize("params, words", [
    ({"timeout": 30.5}, "timeout: must be finite, > 0 and at most MAX_TIMEOUT"),
    ({"max_missed": 1001}, "max_missed: must be an integer in 1..1000"),
])
def test_the_bridge_fmu_refuses_what_a_host_sets_past_the_bounds(bridge_fmu, params, words):
    """The same rule when a host (fmpy here) sets the parameters: initialisation fails
    naming the field, before any datagram is sent."""
    from fmpy.fmi1 import FMICallException
    from fmu_harness import Slave

    s = Slave(bridge_fmu, {"host": LOOPBACK, "port": 50007, **params}, initialize=False)
    with pytest.raises(FMICallException):
        s.f.exitInitializationMode()
    assert "bad parameter" in s.log_text() and words in s.log_text()
    s.f.freeInstance()


# ============================================================================ signals
class Dropper:
    """A 'rig' that reads every datagram and answers none."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, 0))
        self.port = self.sock.getsockname()[1]

    def first(self, within: float) -> bytes:
        self.sock.settimeout(within)
        return self.sock.recv(2048)

    def close(self):
        self.sock.close()


@pytest.fixture(scope="module")
def built_for_cli():
    """The FMUs the child runs, built before it starts (not while the rig waits)."""
    return {name: fmu_path(name) for name in ("SeaController", "SeaPlantBridge")}


def _start_run(scenario: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sea_fmu.cli", "run", str(scenario),
                             "--out", str(out), "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _signal_and_wait(proc: subprocess.Popen, signum: int) -> tuple[int, float, str]:
    t0 = time.monotonic()
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"sea-fmu run ignored {signal.Signals(signum).name} for 60 s")
    return proc.returncode, time.monotonic() - t0, err


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_a_signal_ends_the_wait_for_a_rig_that_never_answers(tmp_path, built_for_cli, signum):
    rig = Dropper()
    try:
        scenario = _bridge_scenario(tmp_path, "silent", host=LOOPBACK, port=rig.port,
                                    timeout=bridge.MAX_TIMEOUT, max_missed=1)
        proc = _start_run(scenario, tmp_path / "out")
        try:
            hello = rig.first(REACH)  # the child is now waiting for the HELLO's reply
        except TimeoutError:
            proc.kill()
            pytest.fail("the run never sent its HELLO: " + proc.communicate()[1][-2000:])
        assert len(hello) == 56  # a protocol v2 request without a key
        rc, elapsed, err = _signal_and_wait(proc, signum)
    finally:
        rig.close()
    assert rc == 128 + signum, err
    assert elapsed < EXIT_WITHIN < bridge.MAX_TIMEOUT
    assert "sea-fmu: interrupted" in err and "Traceback" not in err
    assert not list((tmp_path / "out").glob("*.csv")) if (tmp_path / "out").exists() else True


def test_a_signal_ends_the_wait_inside_a_bridge_step_and_stops_the_rig(tmp_path, built_for_cli):
    """The rig answers the HELLO and drops every step reply: the child waits inside
    doStep; SIGTERM ends it, the bridge sends STOP (the rig says so), exit 143."""
    rig = VirtualRig(timeout=REACH, wait=REACH, drop_every=1).start()
    try:
        scenario = _bridge_scenario(tmp_path, "dropping", host=LOOPBACK, port=rig.port,
                                    timeout=bridge.MAX_TIMEOUT, max_missed=2)
        proc = _start_run(scenario, tmp_path / "out")
        end = time.monotonic() + REACH
        while rig.report.steps < 1 and proc.poll() is None and time.monotonic() < end:
            waiting.sleep(0.05)
        assert rig.report.steps == 1, proc.communicate()[1][-2000:] if proc.poll() else ""
        rc, elapsed, err = _signal_and_wait(proc, signal.SIGTERM)
        report = rig.join(EXIT_WITHIN)
    finally:
        rig.close()
    assert rc == 143, err
    assert elapsed < EXIT_WITHIN < bridge.MAX_TIMEOUT
    assert "interrupted (SIGTERM)" in err and "Traceback" not in err
    assert report.steps == 1 and report.dropped == 1
    assert "STOP" in (report.reason or ""), report.reason


def test_the_client_ends_its_wait_when_a_deferred_signal_is_pending():
    """In process: a deferral (as a run has) and a signal sent while the client waits
    for a reply that will never come; the client sends STOP and raises at once."""
    rig = VirtualRig(timeout=REACH, wait=REACH, drop_every=1).start()
    try:
        with BridgeClient(LOOPBACK, rig.port, timeout=bridge.MAX_TIMEOUT, max_missed=1) as c:
            c.hello()
            timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM))
            with pytest.raises(Interrupted) as stopped, deferred():
                timer.start()
                t0 = time.monotonic()
                try:
                    c.exchange(0.0, 1e-3, 1.0)
                finally:
                    elapsed = time.monotonic() - t0
            timer.join()
        report = rig.join(EXIT_WITHIN)
    finally:
        rig.close()
    cause = stopped.value.__cause__
    assert stopped.value.signum == signal.SIGTERM
    assert isinstance(cause, WaitInterrupted) and cause.signum == signal.SIGTERM
    assert "sent omega_d = 0" in str(cause) and c.stats.missed == 0
    assert elapsed < EXIT_WITHIN
    assert "STOP" in (report.reason or "")


def test_a_failure_while_a_signal_is_pending_is_reported_as_the_interruption():
    with pytest.raises(Interrupted) as exc, deferred() as d:
        d(signal.SIGINT, None)  # the handler a run installs, as the kernel would call it
        raise RuntimeError("a step failed because the wait was cut short")
    assert exc.value.signum == signal.SIGINT
    assert isinstance(exc.value.__cause__, RuntimeError)
    with pytest.raises(RuntimeError), deferred():  # no signal: the failure itself
        raise RuntimeError("plain failure")


class FakeClock:
    """Time that advances only by the sleeps; ``on_sleep(n)`` runs after the n-th one."""

    def __init__(self, on_sleep=None):
        self.t, self.sleeps, self.on_sleep = 0.0, [], on_sleep

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.sleeps.append(dt)
        self.t += dt
        if self.on_sleep is not None:
            self.on_sleep(len(self.sleeps))


def test_the_pacer_waits_in_slices_and_stops_waiting_when_a_signal_is_pending():
    clock = FakeClock()
    Pacer(5.0, 1, spin=0.0, clock=clock, sleep=clock.sleep)()  # a 5 s step, no signal
    # 50 slices (one more, of rounding size, when 50 x 0.1 falls short of 5.0)
    assert len(clock.sleeps) in (50, 51) and max(clock.sleeps) <= waiting.WAIT_SLICE
    assert clock.t == pytest.approx(5.0, abs=1e-9)

    with pytest.raises(Interrupted), deferred() as d:
        clock = FakeClock(lambda n: n == 3 and d(signal.SIGTERM, None))
        pacer = Pacer(60.0, 2, spin=0.0, clock=clock, sleep=clock.sleep)
        pacer(2)  # two steps due at 60 s and 120 s
        assert len(clock.sleeps) == 3 and pacer.n == 2  # both counted, no more sleeping
    assert clock.t == pytest.approx(3 * waiting.WAIT_SLICE)


def test_the_wait_helpers_return_at_once_with_a_signal_pending(monkeypatch):
    slept = []
    monkeypatch.setattr(waiting.time, "sleep", slept.append)
    event = threading.Event()
    with pytest.raises(Interrupted), deferred() as d:
        d(signal.SIGTERM, None)
        assert waiting.pending_signal() == signal.SIGTERM
        assert waiting.sleep(3600.0) == signal.SIGTERM
        assert waiting.wait_event(event, 3600.0) is False
    assert slept == [] and waiting.pending_signal() == 0


# ============================================================================ delay line
def _drive(plant, n: int, h: float, k0: int = 0, bad_at: int | None = None):
    """Outputs after each step ``k0 .. k0+n-1``; step ``bad_at`` is refused first (a
    load angle and a human torque of 1e308: the outputs would not be finite, in the
    prescribed and free load modes), then made as usual."""
    out = []
    for k in range(k0, k0 + n):
        u = 8.0 * math.sin(2 * math.pi * 3.0 * k * h) + (60.0 if k % 97 == 0 else 0.0)
        if k == bad_at:
            with pytest.raises(NonFiniteError):
                plant.step(k * h, h, u, 1e308, 1e308)
        plant.step(k * h, h, u, 0.05 * math.sin(2 * math.pi * k * h), 0.02 * math.cos(k * h))
        out.append((*plant.outputs().values(), plant.slack, plant.at_stop))
    return out


@pytest.mark.parametrize("T_d", [1e-3, 0.0123456, 50e-3])
@pytest.mark.parametrize("mode, bad_at", [(LoadMode.FIXED, None), (LoadMode.PRESCRIBED, 1234),
                                          (LoadMode.FREE, 1234)])
def test_the_ring_buffer_gives_the_queue_copying_plant_bit_for_bit(T_d, mode, bad_at):
    """Same machine, same run: bit identity of every output of 3000 steps of 0.1 ms,
    with a refused step (rolled back) in the middle; and the same pending commands."""
    h, n = 1e-4, 3000
    new = SeaPlantModel(sea=SeaParams(T_d=T_d), load_mode=mode)
    old = OLD.QueueCopyingPlant(sea=SeaParams(T_d=T_d), load_mode=mode)
    assert _drive(new, n, h, bad_at=bad_at) == _drive(old, n, h, bad_at=bad_at)
    assert new.get_state()["delay"]["pending"] == [list(p) for p in old._pending]
    assert len(new._pending) == pytest.approx(T_d / h, abs=2)


@pytest.mark.parametrize("T_d", [0.0, 2.5e-3])
def test_save_restore_replays_the_delay_line(T_d):
    h = 1e-4
    plant = SeaPlantModel(sea=SeaParams(T_d=T_d))
    _drive(plant, 700, h)
    saved = json.loads(json.dumps(plant.get_state()))
    first = _drive(plant, 400, h, k0=700)
    plant.set_state(saved)
    assert _drive(plant, 400, h, k0=700) == first
    copy = SeaPlantModel.from_bytes(SeaPlantModel(sea=SeaParams(T_d=T_d)).to_bytes())
    copy.set_state(saved)
    assert _drive(copy, 400, h, k0=700) == first


def test_the_pythonfmu_plant_restores_its_delay_line_from_an_fmu_state(tmp_path_factory):
    from fmu_harness import Slave, session_fmus

    fmu = session_fmus(tmp_path_factory)["SeaPlant"]
    s = Slave(fmu, {"T_d": 3.3e-3})
    h = 1e-3

    def run(k0, n):
        return s.run(k0, n, h, lambda k: {"omega_d": 5.0 * math.sin(0.01 * k)},
                     ["tau_L", "phi_A", "omega_cmd"])

    run(0, 20)
    state = s.f.getFMUstate()
    blob = s.f.serializeFMUstate(state)
    first = run(20, 30)
    s.f.setFMUstate(state)
    assert np.array_equal(run(20, 30), first)
    s.f.setFMUstate(s.f.deSerializeFMUstate(blob))
    assert np.array_equal(run(20, 30), first)
    s.f.freeFMUstate(state)
    s.free()


def _peak_bytes_per_step(cls, T_d: float, h: float = 1e-5) -> int:
    """Largest allocation peak of one step, over 40 steps once the line is full."""
    plant = cls(sea=SeaParams(T_d=T_d))
    n_fill = int(T_d / h) + 50
    for k in range(n_fill):
        plant.step(k * h, h, math.sin(k * h))
    peaks = []
    tracemalloc.start()
    try:
        for k in range(n_fill, n_fill + 40):
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
            plant.step(k * h, h, math.sin(k * h))
            peaks.append(tracemalloc.get_traced_memory()[1] - base)
    finally:
        tracemalloc.stop()
    return max(peaks)


def test_a_step_costs_the_same_whatever_the_delay():
    """Bytes allocated by one step with 100 and with 5 000 commands pending: equal
    (within 1 KiB) for the ring buffer; the old plant copies its queue (8 bytes a
    command) every step, which this measure sees (so it can fail)."""
    new_short, new_long = (_peak_bytes_per_step(SeaPlantModel, T) for T in (1e-3, 50e-3))
    old_short, old_long = (_peak_bytes_per_step(OLD.QueueCopyingPlant, T)
                           for T in (1e-3, 50e-3))
    assert new_long <= new_short + 1024, (new_short, new_long)
    assert old_long >= old_short + 8 * 4000, (old_short, old_long)


def test_delay_line_against_a_deque_through_wraps_growth_and_undo():
    rng = np.random.default_rng(22)
    line, model = DelayLine(), deque()
    t = 0.0
    for _ in range(5000):
        t += 1.0
        line.append(t, float(rng.standard_normal()))
        model.append((t, line._u[(line._head + len(line) - 1) % line._cap]))
        mark, before = line.mark(), list(model)
        for _ in range(int(rng.integers(0, 3))):
            if model:
                assert line.first() == model[0][0] and line.popleft() == model.popleft()[1]
        if rng.random() < 0.2:  # a refused step: back to before its append
            line.undo(mark)
            model = deque(before[:-1])
        assert line.entries() == [list(p) for p in model] and len(line) == len(model)
    assert DelayLine(model).entries() == line.entries()
    assert DelayLine().first() == math.inf


# ============================================================================ exact time
FINE = """
name: fine_grid
description: a plant driven by a sine on a grid of 1e-13 s steps
time: {start: 0.0, stop: 2.0e-9, step: 1.0e-13}
instances:
  plant: {fmu: SeaPlant, parameters: {load_mode: 0}}
sources:
  plant.omega_d: {kind: sine, amplitude: 1.0, frequency: 2.0}
record: [plant.tau_L, plant.omega_cmd]
"""


def test_csv_time_round_trips_exactly_on_a_fine_grid_and_equals_parquet(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    scenario = tmp_path / "fine.yaml"
    scenario.write_text(FINE)
    r = cli("validate", scenario)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    r = cli("run", scenario, "--out", out, "--parquet", "--no-plots")
    assert r.returncode == 0, r.stderr
    lines = (out / "default.csv").read_text().splitlines()
    assert lines[0].split(",")[:2] == ["time", "plant.tau_L"]
    times = np.array([float(line.split(",", 1)[0]) for line in lines[1:]])
    parquet = pq.read_table(out / "default.parquet").column("time").to_numpy()
    grid = 0.0 + np.arange(20001) * 1e-13  # the run's t0 + n h
    assert times.shape == (20001,) and np.unique(times).size == 20001
    assert np.array_equal(times, parquet) and np.array_equal(times, grid)
    # every other column as well: the CSV's text is the Parquet's doubles
    tau = np.array([float(line.split(",")[1]) for line in lines[1:]])
    assert np.array_equal(tau, pq.read_table(out / "default.parquet")
                          .column("plant.tau_L").to_numpy())


# ================================================================= compiled tables
def test_a_table_too_long_to_compile_is_refused_before_any_build(tmp_path):
    """A table source is compiled into a native SignalSource copy at export; its build
    time and memory grow with the points (1,000,000 points took 99 s and 0.95 GB of
    compiler memory), so more than MAX_COMPILED_POINTS is exit 2 naming the source and
    the limit, within seconds, and no archive is written. At the limit it is accepted by
    the rule (the rule alone, without the build, is checked here)."""
    from sea_fmu.core.sources import SourceError, Table
    from sea_fmu.fmu.signal_program import MAX_COMPILED_POINTS, program_header

    n = MAX_COMPILED_POINTS + 1
    t = np.arange(n) * 1e-4
    rows = "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(t, 0.01 * np.sin(t)))
    (tmp_path / "big.csv").write_text("time,tau\n" + rows + "\n")
    text = (ROOT / "scenarios" / "load_fixed_sine.yaml").read_text()
    text = text.replace("controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}",
                        "controller.tau_ref: {kind: table, file: big.csv}")
    assert "big.csv" in text
    (tmp_path / "s.yaml").write_text(text)
    r = cli("export-ssp", tmp_path / "s.yaml", "--variant", "two_dof", "-o",
            tmp_path / "s.ssp", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "controller.tau_ref" in r.stderr and "MAX_COMPILED_POINTS = 100,000" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "s.ssp").exists()
    with pytest.raises(SourceError, match="MAX_COMPILED_POINTS"):
        program_header(Table(t, t))
    assert "SIGNAL_N_POINTS 100000" in program_header(Table(t[:-1], t[:-1]))
