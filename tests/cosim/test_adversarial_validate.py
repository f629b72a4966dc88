"""Adversarial: ``validate`` = ``run`` for the FMUs' own limits.

One rule per limit, the same in ``validate``, the Python core, the pythonfmu FMUs and the
native C code; each is attacked with a table of cases on both sides of its boundary:

* **the native plant's delay line** (``interface.NATIVE_DELAY_LINE`` commands,
  ``SEA_PLANT_MAX_PENDING`` in C): ``T_d / h <= NATIVE_DELAY_LINE - 2``. ``validate``
  (``checks.delay_line_problem``) and the native SeaPlant run by the master accept the
  same steps and refuse the others with the same message, to the last ulp of ``h``;
* **the Model Exchange plant's event budget** (``me.MAX_EVENTS`` events a step, a time
  event per sensor sample): ``validate`` refuses exactly the sample periods the run
  refuses (1000 samples a step run, 1001 do not);
* **the design's refusals**: the Python core (the pythonfmu SeaController's) and the
  native C synthesis (``tests/c_synth/synth_driver.c`` over ``sea_synthesis.c``) accept
  and refuse the same designs with the same message over tiny delays 1e-9 .. 1e-4 s,
  Pade orders 1-4, Tustin and ZOH, 2-DOF and PI, and the boundaries of
  ``synthesis.PADE_T_D_MIN``; the two tables are the same numbers;
* **a design whose sampled loop is unstable is refused** by the core, the native C
  controller, ``validate``, ``run`` and ``sea-fmu design`` (exit 2, the reason); no
  accepted design of the tables has a sampled loop with a pole on or outside the unit
  circle (numpy's eigenvalues, independent of the squaring test both sides use).

The command line is exercised in subprocesses (a fresh interpreter) for a few cases of
each rule: exit code 2 and the same reason from ``validate`` and ``run``.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from sea_fmu.core import interface
from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.core.discrete import Method, is_schur_stable, sampled_loop
from sea_fmu.core.errors import DesignError
from sea_fmu.core.synthesis import PADE_ORDER_MAX, PADE_T_D_MIN
from sea_fmu.cosim import me
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.plan import InstanceConfig, SimulationError
from sea_fmu.cosim.scenario.checks import (
    delay_line_problem,
    event_budget_problem,
    validate_against_fmus,
)
from sea_fmu.cosim.scenario.load import load_scenario
from sea_fmu.cosim.scenario.schema import ScenarioError
from sea_fmu.fmu import native

pytest.importorskip("fmpy")
from native_harness import Slave, errors  # noqa: E402
from synth_driver import DEFAULTS, Driver, c_design, compile_driver  # noqa: E402

pytestmark = pytest.mark.slow

CAP = interface.NATIVE_DELAY_LINE
HELD = CAP - 2


# ----------------------------------------------------------------------------- helpers
def write_scenario(folder: Path, name: str, instances: dict, step: float, steps: int,
                   connections: list | None = None) -> Path:
    doc = {"name": name, "time": {"start": 0.0, "stop": steps * step, "step": step},
           "instances": instances}
    if connections:
        doc["connections"] = connections
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def validate_messages(path: Path) -> list[str]:
    """The problems ``validate`` reports for the scenario (empty: accepted)."""
    try:
        validate_against_fmus(load_scenario(path))
    except ScenarioError as exc:
        return list(exc.problems)
    return []


def run_refusal(instances: list[InstanceConfig], step: float, steps: int) -> str | None:
    """What the FMUs themselves say when run by the master (no validation), or None."""
    try:
        Master(instances, start=0.0, stop=steps * step, step=step).run()
    except SimulationError as exc:
        return str(exc)
    return None


def cli(*args: str) -> subprocess.CompletedProcess:
    """``sea-fmu ARGS`` in a fresh interpreter (generous timeout: a build may run first)."""
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *args], capture_output=True,
                          text=True, timeout=1800)


def core_verdict(values: dict) -> str:
    """``ok`` or the refusal of the core (what the pythonfmu controller builds)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            SeaControllerModel(ControllerConfig.from_values(values))
    except ValueError as exc:
        return str(exc)
    return "ok"


def spectral_radius(values: dict) -> float:
    """Largest |eigenvalue| of the design's loop sampled at its Ts (numpy's eigvals)."""
    cfg = ControllerConfig.from_values(values)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SeaControllerModel(cfg)
        A = sampled_loop(model.design, cfg.Ts, cfg.method)[0]
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@pytest.fixture(scope="module")
def native_fmus():
    return native.build_native_fmus()


@pytest.fixture(scope="module")
def me_fmu():
    from sea_fmu.fmu import native3

    return native3.build_me_fmus()["2.0"]


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    d = Driver(compile_driver(tmp_path_factory.mktemp("synth") / "synth_driver"))
    yield d
    code, err = d.close()
    assert code == 0, err


# ----------------------------------------------------------------------------- the delay line
def test_the_delay_line_capacity_is_the_c_plants():
    header = native.source_file("sea_plant_model.h").read_text()
    m = re.search(r"#define\s+SEA_PLANT_MAX_PENDING\s+(\d+)", header)
    assert m is not None and int(m.group(1)) == CAP == 1024


#: (T_d [s], h [s]) on both sides of T_d / h = 1022: the boundary to the ulp, the largest
#: delay at the shortest step it allows, the issue's 4e-5 s step, steps that divide exactly.
DELAY_LINE_CASES = [
    (0.05, 0.05 / HELD),
    (0.05, math.nextafter(0.05 / HELD, 0.0)),
    (0.05, 0.05 / (HELD + 1)),
    (0.05, 5e-5),
    (0.05, 4e-5),
    (1e-3, 1e-6),
    (1e-3, 1e-3 / HELD),
    (1e-3, 9e-7),
    (0.02, 0.02 / 1500),
    (0.0, 1e-7),
]


@pytest.mark.parametrize("T_d, h", DELAY_LINE_CASES, ids=lambda x: f"{x:.6g}")
def test_validate_and_the_native_plant_accept_the_same_delay_lines(native_fmus, tmp_path,
                                                                   T_d, h):
    """Both accept (and the plant then runs past a full line) or both refuse with the
    plant's own message."""
    steps = min(int(T_d / h) + 4, HELD + 4) if T_d else 3
    path = write_scenario(tmp_path, "line", {"plant": {
        "fmu": "SeaPlant", "native": True,
        "parameters": {"T_d": T_d, "noise_variance": 0.0}}}, h, steps)
    problems = validate_messages(path)
    ran = run_refusal([InstanceConfig("plant", native_fmus["SeaPlant"],
                                      {"T_d": T_d, "noise_variance": 0.0})], h, steps)
    expected = delay_line_problem(T_d, h)
    assert (T_d / h > HELD) == (expected is not None)
    if expected is None:
        assert problems == [] and ran is None, (problems, ran)
    else:
        assert len(problems) == 1 and problems[0].endswith(f"plant (SeaPlant): {expected}")
        assert ran is not None and expected in ran, ran


def test_the_pythonfmu_plant_has_no_delay_line_limit(tmp_path):
    """The rule is the native plant's: the pythonfmu SeaPlant's queue is unbounded."""
    path = write_scenario(tmp_path, "line_py", {"plant": {
        "fmu": "SeaPlant", "parameters": {"T_d": 0.05}}}, 4e-5, 3)
    assert validate_messages(path) == []


def test_cli_validate_and_run_refuse_a_full_delay_line_alike(tmp_path):
    path = write_scenario(tmp_path, "line_cli", {"plant": {
        "fmu": "SeaPlant", "native": True, "parameters": {"T_d": 0.05}}}, 4e-5, 3)
    reason = delay_line_problem(0.05, 4e-5)
    for command in ("validate", "run"):
        extra = ["--out", str(tmp_path / "out")] if command == "run" else []
        done = cli(command, str(path), *extra)
        assert done.returncode == 2, (command, done.stdout, done.stderr)
        assert reason in done.stdout + done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.csv"))


# ----------------------------------------------------------------------------- ME events
#: Sensor samples per step of h = 1 ms: below, at and past me.MAX_EVENTS.
EVENT_CASES = [1.0, 10.0, 999.0, 1000.0, 1000.5, 1001.0, 2000.0]


@pytest.mark.parametrize("samples", EVENT_CASES, ids=lambda x: f"{x:g}")
def test_validate_and_the_me_plant_agree_on_the_event_budget(me_fmu, tmp_path, samples):
    h = 1e-3
    period = h / samples
    params = {"sensor_period": period, "noise_variance": 0.0}
    path = write_scenario(tmp_path, "events", {"plant": {
        "fmu": "SeaPlantME", "parameters": params,
        "solver": {"method": "rk4", "substeps": 2}}}, h, 4)
    problems = validate_messages(path)
    ran = run_refusal([InstanceConfig("plant", me_fmu, params)], h, 4)
    expected = event_budget_problem(period, h)
    assert (expected is None) == (samples <= me.MAX_EVENTS)
    if expected is None:
        assert problems == [] and ran is None, (problems, ran)
    else:
        assert len(problems) == 1 and problems[0].endswith(f"plant (SeaPlantME): {expected}")
        # the run's message is the ME stepper's own; both name the budget
        assert f"MAX_EVENTS = {me.MAX_EVENTS}" in expected
        assert ran is not None and f"more than {me.MAX_EVENTS} events" in ran, ran


def test_cli_validate_refuses_an_event_budget_the_run_cannot_keep(tmp_path):
    path = write_scenario(tmp_path, "events_cli", {"plant": {
        "fmu": "SeaPlantME", "parameters": {"sensor_period": 5e-7}}}, 1e-3, 3)
    for command in ("validate", "run"):
        extra = ["--out", str(tmp_path / "out")] if command == "run" else []
        done = cli(command, str(path), *extra)
        assert done.returncode == 2, (command, done.stdout, done.stderr)
        assert "instances.plant.parameters.sensor_period" in done.stdout + done.stderr
        assert f"MAX_EVENTS = {me.MAX_EVENTS}" in done.stdout + done.stderr


# ----------------------------------------------------------------------------- the design
def test_the_c_synthesis_has_the_cores_minimum_delays():
    text = native.source_file("sea_synthesis.c").read_text()
    m = re.search(r"pade_t_d_min\[SS_PADE_ORDER_MAX \+ 1\] = \{([^}]*)\}", text)
    assert m is not None
    assert tuple(float(x) for x in m.group(1).split(",")) == PADE_T_D_MIN
    assert len(PADE_T_D_MIN) == PADE_ORDER_MAX + 1 and PADE_T_D_MIN[1] == 0.0


TINY = [1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4]
DESIGN_CASES = [{"T_d": td, "pade_order": n, "method": m, "structure": s}
                for td in TINY for n in range(1, PADE_ORDER_MAX + 1)
                for m in (0, 1) for s in (0, 1)]
#: Each minimum delay, the next double below it, at the shortest and longest Ts measured.
BOUNDARY_CASES = [{"T_d": t, "pade_order": n, "Ts": Ts, "method": m, "structure": 0}
                  for n in range(2, PADE_ORDER_MAX + 1)
                  for t in (PADE_T_D_MIN[n], math.nextafter(PADE_T_D_MIN[n], 0.0))
                  for Ts in (1e-4, 1e-2) for m in (0, 1)]


def _id(values: dict) -> str:
    return ",".join(f"{k}={v:g}" for k, v in values.items())


@pytest.mark.parametrize("values", DESIGN_CASES + BOUNDARY_CASES, ids=_id)
def test_core_and_native_synthesis_accept_and_refuse_alike(driver, values):
    full = DEFAULTS | values
    core = core_verdict(full)
    c = c_design(driver, full)
    assert (c if isinstance(c, str) else "ok") == core, values
    if core == "ok":
        radius = spectral_radius(full)
        assert radius < 1.0, (values, radius)
    n, T_d = values["pade_order"], values["T_d"]
    too_short = 0 < T_d < PADE_T_D_MIN[n]
    assert too_short == core.startswith("T_d: the "), (values, core)



#: Closed-loop agreement of the two controllers [fraction of the torque's range]: measured
#: at most 5e-6 at the minima (ZOH, 2-DOF; Tustin 1e-11), 6e-4 at a tenth of them.
CLOSED_LOOP_RTOL = 1e-5
#: The shortest accepted delay of each order (and order 1 at 1 ns), at 1 ms.
ACCEPTED_TINY = [(1e-9, 1), *((PADE_T_D_MIN[n], n) for n in range(2, PADE_ORDER_MAX + 1))]


def _closed_loop(controller_fmu, plant_fmu, controller: dict, T_d: float, Ts: float):
    from sea_fmu.core.sources import Sine
    from sea_fmu.cosim.plan import Connection

    conns = [Connection(("controller", "omega_d"), ("plant", "omega_d")),
             Connection(("plant", "tau_L_meas"), ("controller", "tau_meas")),
             Connection(("plant", "phi_L"), ("controller", "phi_L_meas"))]
    master = Master([InstanceConfig("controller", controller_fmu, {"mode": 0, "Ts": Ts,
                                                                   **controller}),
                     InstanceConfig("plant", plant_fmu, {"load_mode": 0, "noise_variance": 0.0,
                                                         "T_d": T_d})],
                    conns, sources={("controller", "tau_ref"): Sine(0.01, 2.0)},
                    record=[("plant", "tau_L"), ("controller", "omega_d")],
                    start=0.0, stop=0.3, step=Ts)
    return master.run()


@pytest.mark.parametrize("method", [0, 1], ids=["tustin", "zoh"])
@pytest.mark.parametrize("T_d, order", ACCEPTED_TINY, ids=lambda x: f"{x:g}")
def test_an_accepted_tiny_delay_runs_alike_on_both_controllers(native_fmus, python_fmus, T_d,
                                                              order, method):
    """The issue's symptom (one controller saturating, the other tracking) on every
    accepted design at the edge of the rule: the pythonfmu and the native controller,
    each on the native plant with the delay, give the same torque, and neither saturates."""
    ctl = {"T_d": T_d, "pade_order": order, "method": method, "structure": 0}
    runs = [_closed_loop(fmus["SeaController"], native_fmus["SeaPlant"], ctl, T_d, 1e-3)
            for fmus in (python_fmus, native_fmus)]
    tau = [r["plant.tau_L"] for r in runs]
    span = float(np.ptp(tau[0]))
    assert span > 0.01  # the 0.01 N.m sine is tracked (0.3 s: 0.6 of its period)
    assert float(np.max(np.abs(tau[0] - tau[1]))) <= CLOSED_LOOP_RTOL * span
    omega_max = interface.variable("SeaController", "omega_max")[1].start
    for r in runs:
        assert float(np.max(np.abs(r["controller.omega_d"]))) < 0.5 * omega_max


@pytest.mark.parametrize("values", [
    {"structure": 1, "Kp": 3000.0, "Ki": 1000.0, "Ts": 0.02, "method": 0},
    {"structure": 1, "Kp": 3000.0, "Ki": 1000.0, "Ts": 0.02, "method": 1},
    {"structure": 1, "Kp": 3000.0, "Ki": 1000.0, "Ts": 0.2, "method": 1},
    {"structure": 1, "Kp": 3000.0, "Ki": 1000.0, "Ts": 0.005, "method": 1},
    {"structure": 0, "Ts": 0.1, "method": 0},
    {"structure": 0, "Ts": 0.1, "method": 1},
], ids=_id)
def test_an_unstable_sampled_loop_is_refused_by_core_and_c_alike(driver, values):
    full = DEFAULTS | values
    core = core_verdict(full)
    c = c_design(driver, full)
    assert (c if isinstance(c, str) else "ok") == core
    cfg = ControllerConfig.from_values(full)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from sea_fmu.core.synthesis import design

        d = design(cfg.structure, cfg.sea, cfg.weights, cfg.gains, cfg.pade_order)
        radius = float(np.max(np.abs(np.linalg.eigvals(sampled_loop(d, cfg.Ts, cfg.method)[0]))))
    assert (core == "ok") == (radius < 1.0), (core, radius)
    if core != "ok":
        what = "2-DOF" if values["structure"] == 0 else "PI"
        assert core.startswith(f"Ts: the {what} loop sampled at Ts = {values['Ts']:g} s")


@pytest.mark.parametrize("radius", [0.0, 0.3, 0.9, 0.9999, 0.99999, 1.00001, 1.0001, 1.2, 3.0])
@pytest.mark.parametrize("seed", range(4))
def test_the_squaring_test_is_the_spectral_radius(radius, seed):
    """Random non-normal 12 x 12 matrices scaled to a spectral radius (numpy's)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(12, 12)) + np.triu(rng.normal(scale=5.0, size=(12, 12)), 1)
    rho = np.max(np.abs(np.linalg.eigvals(A)))
    A = A * (radius / rho) if radius else np.triu(A, 1)  # radius 0: nilpotent
    assert is_schur_stable(A) == (radius < 1.0)


def _controller_scenario(folder: Path, name: str, controller: dict, native_ctrl: bool,
                         step: float = 1e-3) -> Path:
    return write_scenario(folder, name, {
        "controller": {"fmu": "SeaController", "native": native_ctrl,
                       "parameters": {"mode": 0, **controller}},
        "plant": {"fmu": "SeaPlant", "native": True,
                  "parameters": {"load_mode": 0, "noise_variance": 0.0,
                                 "T_d": controller.get("T_d", 0.0)}},
    }, step, 5, connections=[
        {"from": "controller.omega_d", "to": "plant.omega_d"},
        {"from": "plant.tau_L_meas", "to": "controller.tau_meas"},
        {"from": "plant.phi_L", "to": "controller.phi_L_meas"}])


#: The issue's case (a 1 us delay at Pade order 4) and an unstable sampled PI loop.
REFUSED_DESIGNS = [
    ({"T_d": 1e-6, "pade_order": 4}, 1e-3),
    ({"structure": 1, "Kp": 3000.0, "Ki": 1000.0, "Ts": 0.02}, 0.02),
]


@pytest.mark.parametrize("controller, step", REFUSED_DESIGNS, ids=["tiny_delay", "sampled_pi"])
@pytest.mark.parametrize("native_ctrl", [False, True], ids=["pythonfmu", "native"])
def test_validate_and_both_controllers_refuse_the_same_designs(native_fmus, python_fmus,
                                                               tmp_path, controller, step,
                                                               native_ctrl):
    reason = core_verdict(DEFAULTS | controller)
    assert reason != "ok"
    path = _controller_scenario(tmp_path, "design", controller, native_ctrl, step)
    problems = validate_messages(path)
    assert len(problems) == 1 and problems[0].endswith(f"controller (SeaController): {reason}")
    fmus = native_fmus if native_ctrl else python_fmus
    ran = run_refusal([InstanceConfig("controller", fmus["SeaController"],
                                      {"mode": 0, **controller})], step, 3)
    assert ran is not None and reason in ran, ran


def test_the_native_controller_logs_the_cores_reason(native_fmus):
    values = {"T_d": 1e-6, "pade_order": 4}
    slave = Slave(native_fmus["SeaController"], params=values, initialise=False)
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    with pytest.raises(Exception):
        slave.fmu.exitInitializationMode()
    assert any(core_verdict(DEFAULTS | values) in m for m in errors(slave)), errors(slave)
    slave.fmu.freeInstance()


@pytest.mark.parametrize("args, reason", [
    (["--set", "T_d=1e-6", "--set", "pade_order=4"],
     core_verdict(DEFAULTS | {"T_d": 1e-6, "pade_order": 4})),
    (["--set", "Kp=3000", "--set", "Ki=1000", "--set", "Ts=0.02"],
     core_verdict(DEFAULTS | {"structure": 1, "Kp": 3000.0, "Ki": 1000.0, "Ts": 0.02})),
], ids=["tiny_delay", "sampled_pi"])
def test_cli_design_refuses_what_the_controllers_refuse(args, reason):
    done = cli("design", *args)
    assert done.returncode == 2, done.stdout
    assert reason in done.stdout + done.stderr and "Traceback" not in done.stderr


def test_cli_design_accepts_the_tiny_delay_at_an_order_that_takes_it():
    # the order the refusal of order 4 names (pade_order <= 1 for 1 us)
    assert "use pade_order <= 1," in core_verdict(DEFAULTS | {"T_d": 1e-6, "pade_order": 4})
    done = cli("design", "--set", "T_d=1e-6", "--set", "pade_order=1", "--json")
    assert done.returncode == 0, done.stderr
    fig = yaml.safe_load(done.stdout)
    assert fig["sampled_loop_stable"] and fig["pi"]["sampled_loop_stable"]


@pytest.mark.parametrize("native_ctrl", [False, True], ids=["pythonfmu", "native"])
def test_cli_validate_and_run_refuse_the_issues_design_alike(tmp_path, native_ctrl):
    path = _controller_scenario(tmp_path, "issue", {"T_d": 1e-6, "pade_order": 4}, native_ctrl)
    reason = core_verdict(DEFAULTS | {"T_d": 1e-6, "pade_order": 4})
    for command in ("validate", "run"):
        extra = ["--out", str(tmp_path / "out")] if command == "run" else []
        done = cli(command, str(path), *extra)
        assert done.returncode == 2, (command, done.stdout, done.stderr)
        assert reason in done.stdout + done.stderr and "Traceback" not in done.stderr


def test_a_design_refusal_is_a_design_error():
    with pytest.raises(DesignError, match=r"^T_d: the 1e-06 s delay is too short"):
        SeaControllerModel(ControllerConfig.from_values({"T_d": 1e-6, "pade_order": 4}))
    with pytest.raises(DesignError, match=r"^Ts: the PI loop sampled at Ts = 0.02 s \(zoh\)"):
        SeaControllerModel(ControllerConfig.from_values(
            {"structure": 1, "Kp": 3000.0, "Ki": 1000.0, "Ts": 0.02, "method": 1}))
    assert Method.ZOH.value == "zoh"
