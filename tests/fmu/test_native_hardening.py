"""Hostile input and calls: the native FMUs and the core models.

Each hostile input or call found against the native FMUs or the core models is reproduced here and
must now give its documented outcome:

* parameters RK4 cannot resolve (``K_s = 1e6``, ``J_A = 1e-15``) are refused at
  initialisation naming the substep limit (the same text as the core's
  :meth:`~sea_fmu.core.plant.SubstepLimit.describe`); unbounded substeps are refused;
* a step with ``phi_L_in = 1e308`` fails naming the variable, the plant keeps its state;
* ``tau_meas = 1e308`` or ``1e100`` is refused by the controller, whose state is kept,
  so it neither latches NaN nor saturation;
* the FMI 2.0 state machine: calls out of order, NULL, foreign, freed and garbage states,
  bad serialised data, a wrong GUID, a fixed parameter set while stepping and an unknown
  value reference all give ``fmi2Error`` with a logged reason;
* the multi-rate SeaController: a 10 ms step equals ten 1 ms samples with the inputs
  held, bit for bit; a 1.5 ms step is refused naming h and Ts.

The C host (``tests/c_host/sea_host.c``) runs the broad call matrix (``mode=hostile``) and
a state round trip (``mode=state``); built, with the native FMUs, with
``-fsanitize=address,undefined`` it must exit cleanly with no sanitizer report. The
sanitizer runtime comes with gcc on Debian (package ``libasan8``, ``libubsan1``); if it
is missing the sanitizer tests fail saying so.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from native_harness import CASE_BY_NAME, Slave, _extracted, errors  # noqa: E402

from sea_fmu.core import interface  # noqa: E402
from sea_fmu.core.controller import (  # noqa: E402
    COMMAND_LIMIT_RATIO,
    ControllerConfig,
    SeaControllerModel,
)
from sea_fmu.core.errors import ParameterError  # noqa: E402
from sea_fmu.core.params import MechanismParams, SeaParams  # noqa: E402
from sea_fmu.core.plant import MAX_SUBSTEPS, OUTPUT_NAMES, substep_limit  # noqa: E402
from sea_fmu.fmu.native import build_native_fmus, header_dir  # noqa: E402

pytestmark = pytest.mark.slow

TESTS = Path(__file__).resolve().parents[1]
TS = interface.variable("SeaController", "Ts")[1].start
SANITIZE = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer",
            "-fno-sanitize-recover=all", "-g")
SANITIZER_REPORT = re.compile(r"AddressSanitizer|LeakSanitizer|UndefinedBehaviorSanitizer|"
                              r"runtime error:")
CC = os.environ.get("CC", "cc").split()


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def native(tmp_path_factory) -> dict:
    return build_native_fmus(tmp_path_factory.mktemp("native"), names=None)


def _unzip(paths: dict, folder: Path) -> dict:
    out = {}
    for name, path in paths.items():
        target = folder / name
        with zipfile.ZipFile(path) as z:
            z.extractall(target)
        os.chmod(target / "binaries" / "linux64" / f"{name}.so", 0o755)
        out[name] = target
    return out


def _host(exe: Path, flags: tuple[str, ...] = ()) -> Path:
    cmd = [*CC, "-std=c99", "-O2", "-Wall", *flags, "-I", str(header_dir("2.0")),
           str(TESTS / "c_host" / "sea_host.c"), "-o", str(exe), "-ldl", "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return exe


@pytest.fixture(scope="module")
def unzipped(native, tmp_path_factory) -> dict:
    return _unzip(native, tmp_path_factory.mktemp("unzipped"))


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return _host(tmp_path_factory.mktemp("host") / "sea_host")


def _sanitizer_env() -> dict:
    return dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
                UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory) -> tuple[Path, dict]:
    """The C host and the native FMUs built with -fsanitize=address,undefined."""
    work = tmp_path_factory.mktemp("sanitized")
    canary = work / "canary.c"
    canary.write_text("#include <stdlib.h>\nint main(void) { volatile char *p = malloc(4);"
                      " int r = p[4]; free((void *)p); return r; }\n")
    build = subprocess.run([*CC, *SANITIZE, str(canary), "-o", str(work / "canary")],
                           capture_output=True, text=True)
    assert build.returncode == 0, ("the C compiler cannot build with -fsanitize=address,"
                                   "undefined: install the sanitizer runtime (apt-get install "
                                   f"libasan8 libubsan1):\n{build.stderr}")
    # the canary: the toolchain reports a heap overflow, so a clean run below means something
    run = subprocess.run([str(work / "canary")], capture_output=True, text=True,
                         env=_sanitizer_env())
    assert run.returncode != 0 and "heap-buffer-overflow" in run.stderr, run.stderr
    paths = build_native_fmus(work / "fmus", names=None, extra_cflags=SANITIZE)
    return _host(work / "sea_host", SANITIZE), _unzip(paths, work / "unzipped")


def _run_host(exe: Path, dirs: dict, *args: str, arm: bool = False, env=None):
    argv = [str(exe), f"plant={dirs['SeaPlant']}", f"controller={dirs['SeaController']}"]
    if arm:
        argv.append(f"arm={dirs['HumanArm']}")
    return subprocess.run([*argv, *args], capture_output=True, text=True, timeout=600, env=env)


def _logged_slave(path: Path, name: str = "x"):
    """An fmpy FMU2Slave (not instantiated) and the list its logger appends to."""
    md, unzipped = _extracted(path)
    messages: list[tuple[int, str]] = []

    def on_log(env, instance, status, category, message):
        messages.append((status, message.decode("utf-8")))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(on_log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    return fmu, cb, messages


# ----------------------------------------------------------------------------- multi-rate
def test_controller_says_it_takes_whole_numbers_of_samples(native):
    md = read_model_description(str(native["SeaController"]))
    assert md.coSimulation.canHandleVariableCommunicationStepSize is True
    from sea_fmu.core.controller import STEP_RULE

    assert md.description.endswith(STEP_RULE)  # the same rule text as the pythonfmu FMU
    assert "any whole number m >= 1 of samples Ts" in STEP_RULE


def _controller_inputs(k: int) -> list[float]:
    """tau_ref, phi_L_ref, tau_meas, phi_L_meas at coarse step k (a varied excitation)."""
    t = k * 0.01
    return [0.02 * math.sin(2 * math.pi * 2 * t), 0.3 * math.sin(2 * math.pi * 1.3 * t),
            0.015 * math.cos(2 * math.pi * 3 * t), 0.5 * math.sin(2 * math.pi * 0.7 * t)]


@pytest.mark.parametrize("params", [{"structure": 0}, {"structure": 1},
                                    {"mode": 1, "I_d": 0.0677}],
                         ids=["2dof", "pi", "impedance"])
def test_a_10ms_step_equals_ten_1ms_samples_with_held_inputs(native, params):
    """doStep(t, 10 Ts) is exactly ten doStep(t + k Ts, Ts) with the inputs held."""
    coarse = Slave(native["SeaController"], "coarse", params)
    fine = Slave(native["SeaController"], "fine", params)
    names = ("tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas")
    m = 10
    for k in range(30):
        u = _controller_inputs(k)
        for s in (coarse, fine):
            s.fmu.setReal([s.vr[n] for n in names], u)
        coarse.fmu.doStep(k * m * TS, m * TS)
        for j in range(m):
            fine.fmu.doStep((k * m + j) * TS, TS)
        assert coarse.get("omega_d", "tau_d") == fine.get("omega_d", "tau_d"), k
    assert coarse.fmu.getRealStatus(fmpy.fmi2.fmi2LastSuccessfulTime) == \
        pytest.approx(30 * m * TS)
    coarse.free()
    fine.free()


def test_multi_rate_steps_match_the_core_controller(native):
    """The native samples are the core's (what the pythonfmu controller runs) with held inputs."""
    ctrl = Slave(native["SeaController"], "c", {"mode": 1, "I_d": 0.0677})
    core = SeaControllerModel(ControllerConfig(mode=1, I_d=0.0677))
    names = ("tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas")
    got, want, n = [], [], 0     # n: samples so far; the time is n Ts
    for k, m in enumerate([1, 10, 3, 7, 1, 20] * 5):
        u = _controller_inputs(k)
        ctrl.fmu.setReal([ctrl.vr[name] for name in names], u)
        ctrl.fmu.doStep(n * TS, m * TS)
        n += m
        for _ in range(m):
            core.step(*u)
        got.append(ctrl.get("omega_d", "tau_d"))
        want.append([core.omega_d, core.tau_d])
    got, want = np.array(got), np.array(want)
    assert np.max(np.abs(got - want)) <= 1e-9 * np.max(np.abs(want))
    ctrl.free()


@pytest.mark.parametrize("h", [1.5e-3, 5e-4, 2e-3 * (1 + 1e-6)])
def test_a_step_that_is_not_a_whole_number_of_samples_is_refused(native, h):
    ctrl = Slave(native["SeaController"])
    with pytest.raises(FMICallException):
        ctrl.fmu.doStep(0.0, h)
    message = errors(ctrl)[-1]
    assert f"communication step size {h!r} s is not a whole number of samples " \
           f"Ts = {TS!r} s (h/Ts = " in message
    ctrl.fmu.freeInstance()


def test_a_whole_number_of_samples_within_1e9_is_accepted(native):
    ctrl = Slave(native["SeaController"])
    ctrl.fmu.doStep(0.0, 3 * TS * (1 + 5e-10))
    ctrl.free()


@pytest.mark.parametrize("output_interval", [None, 0.01])
@pytest.mark.parametrize("model", ["SeaPlant", "SeaController", "HumanArm"])
def test_fmpy_simulate_fmu_runs_every_native_fmu(native, model, output_interval):
    """``simulate_fmu(path)`` with its defaults and with ``output_interval=0.01``."""
    result = simulate_fmu(str(native[model]), output_interval=output_interval)
    interval = output_interval or read_model_description(
        str(native[model])).defaultExperiment.stepSize
    assert result["time"][-1] == pytest.approx(1.0)
    assert len(result) == round(1.0 / float(interval)) + 1
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name])), name


# ----------------------------------------------------------------------------- core controller
@pytest.mark.parametrize("method", ["tustin", "zoh"])
@pytest.mark.parametrize("spike", [1e308, 1e100])
def test_core_controller_refuses_an_out_of_range_tau_meas_and_keeps_its_state(method, spike):
    """One tau_meas of 1e308 must not latch NaN for ever, nor one of 1e100 saturation."""
    ctrl = SeaControllerModel(ControllerConfig(method=method))
    twin = SeaControllerModel(ControllerConfig(method=method))
    for k in range(20):
        for c in (ctrl, twin):
            c.step(0.02, 0.0, 0.01 * math.sin(k / 5), 0.0)
    before = ctrl.get_state()
    with pytest.raises(ParameterError) as info:
        ctrl.step(0.02, 0.0, spike, 0.0)
    assert info.value.field == "tau_meas"
    assert f"beyond {COMMAND_LIMIT_RATIO:g} x omega_max" in str(info.value)
    assert "the controller state is unchanged" in str(info.value)
    after = ctrl.get_state()
    assert all(np.array_equal(before[k], after[k]) for k in before)
    for k in range(50):       # and it goes on exactly as one that never saw the spike
        assert ctrl.step(0.02, 0.0, 0.01, 0.0) == twin.step(0.02, 0.0, 0.01, 0.0)


def test_core_controller_recovers_from_a_large_accepted_input():
    """Below the limit an input is a (huge) disturbance: saturation, then recovery."""
    ctrl = SeaControllerModel()
    ctrl.step(0.0, 0.0, 1e4, 0.0)
    commands = [ctrl.step(0.0, 0.0, 0.0, 0.0) for _ in range(1000)]
    assert all(math.isfinite(w) for w in commands)
    assert abs(commands[-1]) < 1e-3 * ctrl.config.sea.omega_max


@pytest.mark.parametrize("change", [
    lambda s: s.pop("torque"),
    lambda s: s.update(torque=[0.0]),
    lambda s: s.update(omega_d=math.nan),
    lambda s: s.update(velocity=[math.inf] * len(s["velocity"])),
], ids=["missing", "wrong size", "nan output", "inf state"])
def test_core_controller_refuses_a_malformed_state(change):
    ctrl = SeaControllerModel()
    ctrl.step(0.02, 0.0, 0.0, 0.0)
    state = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in ctrl.get_state().items()}
    change(state)
    before = ctrl.get_state()
    with pytest.raises(ParameterError, match="state"):
        ctrl.set_state(state)
    after = ctrl.get_state()
    assert all(np.array_equal(before[k], after[k]) for k in before)


# ----------------------------------------------------------------------------- native plant
def _refused_at_init(path: Path, params: dict) -> str:
    s = Slave(path, params=params, initialise=False)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    message = errors(s)[-1]
    s.fmu.freeInstance()
    return message


@pytest.mark.parametrize("load_mode", [0, 1, 2])
@pytest.mark.parametrize("change", [{"K_s": 1.0e6}, {"J_A": 1.0e-15}], ids=["K_s", "J_A"])
def test_native_plant_refuses_unresolvable_parameters_with_the_core_limit(native, load_mode,
                                                                          change):
    """These go NaN at 9 ms unless refused; they must not be published as tau_L_meas = 0."""
    message = _refused_at_init(native["SeaPlant"], {"load_mode": load_mode, **change})
    limit = substep_limit(SeaParams(**change), MechanismParams(), load_mode)
    assert f"max_substep: 0.0001 s is too large for these parameters: {limit.describe()}" \
        in message


@pytest.mark.parametrize("load_mode", [0, 1, 2])
def test_native_plant_just_inside_the_limit_runs_and_just_outside_is_refused(native,
                                                                            load_mode):
    sea = SeaParams(K_s=50.0)
    lim = substep_limit(sea, MechanismParams(), load_mode).max_substep
    params = {"K_s": 50.0, "load_mode": load_mode}
    assert "too large" in _refused_at_init(native["SeaPlant"],
                                           {**params, "max_substep": 1.01 * lim})
    plant = Slave(native["SeaPlant"], params={**params, "max_substep": 0.99 * lim})
    rows = []
    for k in range(300):
        plant.fmu.setReal([plant.vr["omega_d"], plant.vr["phi_L_in"]],
                          [50.0 if (k // 50) % 2 else -50.0,
                           12.0 * math.sin(2 * math.pi * 2.0 * k * 1e-3)])
        plant.fmu.doStep(k * 1e-3, 1e-3)
        rows.append(plant.get(*OUTPUT_NAMES))
    assert np.all(np.isfinite(rows))
    plant.free()


@pytest.mark.parametrize("params, h", [({"max_substep": 1e-12}, 1e-3), ({}, 1e4)])
def test_native_plant_bounds_the_substeps_of_a_step(native, params, h):
    """``max_substep: 1e-12`` or a 1e4 s plant step is refused, not a minute's hang."""
    plant = Slave(native["SeaPlant"], params=params)
    with pytest.raises(FMICallException):
        plant.fmu.doStep(0.0, h)
    assert f"at most {MAX_SUBSTEPS} are allowed per step" in errors(plant)[-1]
    plant.fmu.freeInstance()


@pytest.mark.parametrize("load_mode, name", [(1, "phi_L_in"), (2, "tau_h")])
def test_native_plant_fails_a_non_finite_step_and_keeps_its_state(native, load_mode, name):
    """A phi_L_in step of 1e308 is not published (garbage, then NaN) with --native."""
    plant = Slave(native["SeaPlant"], params={"load_mode": load_mode})
    for k in range(5):
        plant.fmu.setReal([plant.vr["omega_d"]], [1.0])
        plant.fmu.doStep(k * 1e-3, 1e-3)
    before = plant.get(*OUTPUT_NAMES)
    plant.fmu.setReal([plant.vr[name]], [1e308])
    with pytest.raises(FMICallException):
        plant.fmu.doStep(5e-3, 1e-3)
    message = errors(plant)[-1]
    assert re.search(r"doStep failed: \w+: would be (nan|-?inf) after the step from "
                     r"t = 0\.005 s to 0\.006 s", message), message
    assert f"{name} = 1e+308" in message and "the plant keeps its state" in message
    assert plant.get(*OUTPUT_NAMES) == before        # getters stay allowed; nothing published
    plant.fmu.freeInstance()


# ----------------------------------------------------------------------------- native controller
@pytest.mark.parametrize("spike", [1e308, 1e100])
def test_native_controller_refuses_an_out_of_range_tau_meas(native, spike):
    """Native side: the step fails, and a saved state resumes exactly."""
    ctrl = Slave(native["SeaController"], "c")
    twin = Slave(native["SeaController"], "twin")
    vr = [ctrl.vr["tau_ref"], ctrl.vr["tau_meas"]]
    for k in range(10):
        for s in (ctrl, twin):
            s.fmu.setReal(vr, [0.02, 0.01 * math.sin(k / 3)])
            s.fmu.doStep(k * TS, TS)
    saved = ctrl.fmu.getFMUstate()
    ctrl.fmu.setReal(vr, [0.02, spike])
    with pytest.raises(FMICallException):
        ctrl.fmu.doStep(10 * TS, TS)
    message = errors(ctrl)[-1]
    assert f"tau_meas: input {spike:g} asks for a command of" in message
    assert "the sample is refused and the controller state is unchanged" in message
    ctrl.fmu.setFMUstate(saved)
    for k in range(10, 60):
        for s in (ctrl, twin):
            s.fmu.setReal(vr, [0.02, 0.01])
            s.fmu.doStep(k * TS, TS)
        assert ctrl.get("omega_d", "tau_d") == twin.get("omega_d", "tau_d")
    ctrl.fmu.freeFMUstate(saved)
    ctrl.free()
    twin.free()


# ----------------------------------------------------------------------------- state machine
def _new(native, model="SeaPlant", initialise=True) -> Slave:
    return Slave(native[model], model.lower(), initialise=initialise)


OUT_OF_ORDER = [
    ("doStep before initialisation", False, lambda s: s.fmu.doStep(0.0, 1e-3),
     "fmi2DoStep must not be called in the instantiated state"),
    ("getReal before initialisation", False, lambda s: s.get("tau_L"),
     "fmi2GetReal must not be called in the instantiated state"),
    ("exitInitializationMode before enter", False, lambda s: s.fmu.exitInitializationMode(),
     "fmi2ExitInitializationMode must not be called in the instantiated state"),
    ("terminate before initialisation", False, lambda s: s.fmu.terminate(),
     "fmi2Terminate must not be called in the instantiated state"),
    ("setupExperiment while stepping", True, lambda s: s.fmu.setupExperiment(startTime=0.0),
     "fmi2SetupExperiment must not be called in step mode"),
    ("enterInitializationMode while stepping", True,
     lambda s: s.fmu.enterInitializationMode(),
     "fmi2EnterInitializationMode must not be called in step mode"),
    ("doStep after terminate", True, lambda s: (s.fmu.terminate(), s.fmu.doStep(0.0, 1e-3)),
     "fmi2DoStep must not be called in the terminated state"),
    ("terminate twice", True, lambda s: (s.fmu.terminate(), s.fmu.terminate()),
     "fmi2Terminate must not be called in the terminated state"),
    ("a fixed parameter while stepping", True, lambda s: s.fmu.setReal([s.vr["K_s"]], [0.05]),
     "fmi2SetReal: K_s is a fixed parameter: it cannot change after initialisation"),
    ("an unknown value reference", True, lambda s: s.fmu.getReal([9999]),
     "fmi2GetReal: value reference 9999 is not a Real variable of SeaPlant"),
    ("an Integer read as Real", True, lambda s: s.fmu.getReal([s.vr["load_mode"]]),
     "is not a Real variable of SeaPlant"),
    ("cancelStep", True, lambda s: s.fmu.cancelStep(),
     "there is no step in progress to cancel"),
]


@pytest.mark.parametrize("label, initialise, call, message", OUT_OF_ORDER,
                         ids=[c[0] for c in OUT_OF_ORDER])
def test_a_call_not_allowed_now_is_an_error_with_a_reason(native, label, initialise, call,
                                                          message):
    s = _new(native, initialise=initialise)
    with pytest.raises(FMICallException) as info:
        call(s)
    assert info.value.status == 3          # fmi2Error
    assert message in errors(s)[-1]
    s.fmu.freeInstance()


def test_after_an_error_only_reset_getters_setstate_and_free_are_allowed(native):
    s = _new(native)
    with pytest.raises(FMICallException):
        s.fmu.getReal([9999])
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, 1e-3)
    assert "which the instance entered after: fmi2GetReal: value reference 9999" \
        in errors(s)[-1]
    assert s.get("tau_L") == [0.0]         # getters stay allowed in the error state
    s.fmu.reset()
    s.initialise()
    s.fmu.doStep(0.0, 1e-3)
    s.free()


def _state_of(native, model):
    other = Slave(native[model], f"other_{model}")
    return other, other.fmu.getFMUstate()


@pytest.mark.parametrize("source, words", [
    ("HumanArm", "is not an FMU state of this SeaPlant instance"),
    ("SeaController", "is not an FMU state of this SeaPlant instance"),
    ("SeaPlant", "is not an FMU state of this SeaPlant instance"),   # another instance's
    ("freed", "is not an FMU state of this SeaPlant instance"),
    ("NULL", "fmi2SetFMUstate: the state is NULL"),
])
def test_a_foreign_freed_or_null_state_is_refused_without_being_read(native, source, words):
    """HumanArm's state into SeaPlant is refused, not 1320 bytes copied from a 200-byte block."""
    plant = _new(native)
    owner = None
    if source == "freed":
        state = plant.fmu.getFMUstate()
        dangling = type(state)(state.value)
        plant.fmu.freeFMUstate(state)
        state = dangling
    elif source == "NULL":
        state = None
    else:
        owner, state = _state_of(native, source)
    with pytest.raises(FMICallException):
        plant.fmu.setFMUstate(state)
    assert words in errors(plant)[-1]
    plant.fmu.freeInstance()
    if owner is not None:
        owner.free()


def _blob(native, model="SeaPlant") -> bytes:
    s = _new(native, model)
    s.fmu.doStep(0.0, 1e-3)
    state = s.fmu.getFMUstate()
    blob = bytes(s.fmu.serializeFMUstate(state))
    s.fmu.freeFMUstate(state)
    s.free()
    return blob


def _flip(blob: bytes, index: int) -> bytes:
    return blob[:index] + bytes([blob[index] ^ 0x5A]) + blob[index + 1:]


BAD_BLOBS = [
    ("garbage", lambda own, arm: bytes(range(256)) * 4,
     "no sea-fmu state magic"),
    ("empty", lambda own, arm: b"", "shorter than the header"),
    ("truncated", lambda own, arm: own[:-1], "truncated or padded"),
    ("padded", lambda own, arm: own + b"\0", "truncated or padded"),
    ("another model's", lambda own, arm: arm, "made by another model or build"),
    ("one payload byte changed", lambda own, arm: _flip(own, len(own) - 5),
     "corrupted (checksum mismatch)"),
    ("the format changed", lambda own, arm: _flip(own, 8), "another format version"),
]


@pytest.mark.parametrize("label, make, reason", BAD_BLOBS, ids=[b[0] for b in BAD_BLOBS])
def test_bad_serialised_data_is_refused_with_a_reason(native, label, make, reason):
    data = make(_blob(native), _blob(native, "HumanArm"))
    plant = _new(native)
    with pytest.raises(FMICallException):
        plant.fmu.deSerializeFMUstate(data)
    message = errors(plant)[-1]
    assert "are not a serialised state of this SeaPlant binary" in message
    assert reason in message
    plant.fmu.freeInstance()


def test_own_serialised_state_still_round_trips(native):
    blob = _blob(native)
    plant = _new(native)
    state = plant.fmu.deSerializeFMUstate(blob)
    plant.fmu.setFMUstate(state)
    assert plant.fmu.getRealStatus(fmpy.fmi2.fmi2LastSuccessfulTime) == pytest.approx(1e-3)
    plant.fmu.doStep(1e-3, 1e-3)
    plant.fmu.freeFMUstate(state)
    plant.free()


@pytest.mark.parametrize("model", ["SeaPlant", "SeaController", "HumanArm"])
def test_wrong_guid_is_refused_with_a_logged_reason(native, model):
    fmu, cb, messages = _logged_slave(native[model])
    fmu.guid = "{00000000-0000-0000-0000-000000000000}"
    with pytest.raises(Exception, match="instantiate"):
        fmu.instantiate(callbacks=cb, loggingOn=True)
    assert any(f"wrong GUID {{00000000-0000-0000-0000-000000000000}}; this {model} binary "
               "has {" in m for _, m in messages), messages


# ----------------------------------------------------------------------------- C host
def test_c_host_hostile_calls_all_give_their_expected_status(unzipped, host):
    run = _run_host(host, unzipped, "mode=hostile", arm=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "FAIL" not in run.stdout and run.stdout.rstrip().endswith("0 failures")
    assert run.stdout.count("\nok ") > 100


def test_c_host_state_round_trip_is_bit_identical(unzipped, host):
    run = _run_host(host, unzipped, "mode=state", "tau_ref=sine", "stop=0.6")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "rolled back identical, deserialised identical" in run.stdout


SANITIZED_RUNS = {
    "fig9_2dof": ("tau_ref=sine", "stop=1", "c.structure=0"),
    "fig9_pi": ("tau_ref=sine", "stop=1", "c.structure=1"),
    "impedance_fig8": ("phi_in=sine", "stop=1", "p.load_mode=1", "c.mode=1",
                       f"c.I_d={1.4 * SeaParams().K_s!r}"),
    "free_handle_arm": ("stop=1", "p.load_mode=2", "c.mode=1", "a.pulse_time=0.5",
                        "a.pulse_amplitude=0.02", "a.pulse_duration=0.05"),
    "state_round_trip": ("mode=state", "tau_ref=sine", "stop=1"),
    "hostile_calls": ("mode=hostile",),
}


@pytest.mark.parametrize("name", list(SANITIZED_RUNS))
def test_sanitized_build_runs_clean(sanitized, name, tmp_path):
    """ASan + UBSan (+ LeakSanitizer): no report and a clean exit for every run."""
    exe, dirs = sanitized
    args = list(SANITIZED_RUNS[name])
    if not any(a.startswith("mode=") for a in args):
        args.append(f"out={tmp_path / 'out.csv'}")
    arm = name in ("free_handle_arm", "state_round_trip", "hostile_calls")
    run = _run_host(exe, dirs, *args, arm=arm, env=_sanitizer_env())
    report = SANITIZER_REPORT.search(run.stderr)
    assert report is None, run.stderr[report.start() - 200:report.start() + 3000]
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    if "mode=hostile" in args:
        assert run.stdout.rstrip().endswith("0 failures")
    elif "mode=state" in args:
        assert "rolled back identical, deserialised identical" in run.stdout
    else:
        data = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)
        assert data.shape == (1001, 10) and np.all(np.isfinite(data))
        assert np.max(np.abs(data[:, 1])) > 1e-3      # the loop did something


def test_sanitized_case_matches_the_plain_build(sanitized, unzipped, host, tmp_path):
    """The sanitized FMUs compute the same trajectory (a check that the run above is real)."""
    exe, dirs = sanitized
    case = CASE_BY_NAME["sine_2dof"]
    runs = {}
    for label, (binary, folders) in {"plain": (host, unzipped),
                                     "sanitized": (exe, dirs)}.items():
        out = tmp_path / f"{label}.csv"
        run = _run_host(binary, folders, *case.host_args(), f"out={out}",
                        env=_sanitizer_env() if label == "sanitized" else None)
        assert run.returncode == 0, run.stderr
        runs[label] = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.allclose(runs["plain"], runs["sanitized"], rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------- stateful
# Random FMI call sequences against one native FMU, in a subprocess (a crash is a signal
# death there, not of pytest). An independent model of the FMI 2.0 co-simulation state
# machine (FMI 2.0.4 section 4.2.4, the states these FMUs enter) predicts every status.
STATEFUL = r'''
import ctypes, math, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2FMUstate
from hypothesis import HealthCheck, settings, strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

path, model, examples, steps = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
md = read_model_description(path)
folder = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
inputs = [v.name for v in md.modelVariables if v.causality == "input"]
outputs = [v.name for v in md.modelVariables if v.causality == "output"]
fixed = [v for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"][0]
TS = float(md.defaultExperiment.stepSize) if model == "SeaController" else 0.0
UNIT = 5e-4     # every step size used is a multiple: the expected time is exact
OK, DISCARD, ERROR = 0, 2, 3
INST, INIT, STEP, TERM, ERR = "instantiated", "init", "step", "terminated", "error"


class Fmi(RuleBasedStateMachine):
    def __init__(self):
        super().__init__()
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="m")
        self.fmu.instantiate(loggingOn=False)
        self.f, self.c = self.fmu._functions, self.fmu.component
        self.phase, self.k, self.nan_input = INST, 0, False
        self.live = []     # (state, the model's (phase, time, NaN input) when saved)

    def teardown(self):
        self.f["fmi2FreeInstance"](self.c)

    def expect(self, status, allowed, ok=OK):
        want = ok if allowed else ERROR
        assert status == want, f"status {status}, expected {want} in {self.phase}"
        if not allowed:
            self.phase = ERR
        return allowed

    @rule()
    def setup_experiment(self):
        st_ = self.f["fmi2SetupExperiment"](self.c, 0, 0.0, 0.0, 0, 0.0)
        self.expect(st_, self.phase == INST)

    @rule()
    def enter_init(self):
        if self.expect(self.f["fmi2EnterInitializationMode"](self.c), self.phase == INST):
            self.phase = INIT

    @rule()
    def exit_init(self):
        if self.expect(self.f["fmi2ExitInitializationMode"](self.c), self.phase == INIT):
            self.phase, self.k = STEP, 0

    @rule(m=st.sampled_from([1, 2, 3, 10]), kind=st.sampled_from(["good", "time", "h", "rate"]))
    def do_step(self, m, kind):
        h = m * (TS or UNIT)
        t = self.k * UNIT
        if kind == "time":
            t += 7 * UNIT
        elif kind == "h":
            h = -h
        elif kind == "rate":
            h *= 1.5
        good = kind == "good" or (kind == "rate" and not TS)
        allowed = self.phase == STEP and good and not self.nan_input
        if self.expect(self.f["fmi2DoStep"](self.c, t, h, 1), allowed):
            self.k += round(h / UNIT)

    @rule(name=st.sampled_from(inputs), value=st.sampled_from([0.0, 0.01, -0.5, math.nan]))
    def set_input(self, name, value):
        v = (ctypes.c_uint * 1)(vr[name])
        x = (ctypes.c_double * 1)(value)
        if self.expect(self.f["fmi2SetReal"](self.c, v, 1, x), self.phase in (INST, INIT, STEP)):
            self.nan_input = math.isnan(value)

    @rule()
    def set_fixed_parameter(self):
        v = (ctypes.c_uint * 1)(fixed.valueReference)
        x = (ctypes.c_double * 1)(float(fixed.start))
        self.expect(self.f["fmi2SetReal"](self.c, v, 1, x), self.phase in (INST, INIT))

    @rule(unknown=st.booleans())
    def get_output(self, unknown):
        v = (ctypes.c_uint * 1)(9999 if unknown else vr[outputs[0]])
        x = (ctypes.c_double * 1)()
        st_ = self.f["fmi2GetReal"](self.c, v, 1, x)
        if self.expect(st_, self.phase in (INIT, STEP, TERM, ERR) and not unknown):
            assert math.isfinite(x[0]), x[0]

    @rule()
    def terminate(self):
        if self.expect(self.f["fmi2Terminate"](self.c), self.phase == STEP):
            self.phase = TERM

    @rule()
    def reset(self):
        self.expect(self.f["fmi2Reset"](self.c), True)
        self.phase, self.k, self.nan_input = INST, 0, False

    @rule()
    def get_state(self):
        s = fmi2FMUstate()
        self.expect(self.f["fmi2GetFMUstate"](self.c, ctypes.byref(s)), True)
        self.live.append((s, (self.phase, self.k, self.nan_input)))

    @rule(data=st.data())
    def set_state(self, data):
        i = data.draw(st.integers(-1, len(self.live) - 1))   # -1: NULL
        state = self.live[i][0] if i >= 0 else None
        if self.expect(self.f["fmi2SetFMUstate"](self.c, state), i >= 0):
            self.phase, self.k, self.nan_input = self.live[i][1]

    @precondition(lambda self: self.live)
    @rule(data=st.data(), then=st.sampled_from(["nothing", "set it", "free it again"]))
    def free_state(self, data, then):
        # the freed address is used at once, before any allocation could reuse it
        i = data.draw(st.integers(0, len(self.live) - 1))
        s, _ = self.live.pop(i)
        dangling = fmi2FMUstate(s.value)
        self.expect(self.f["fmi2FreeFMUstate"](self.c, ctypes.byref(s)), True)
        assert not s.value
        if then == "set it":
            self.expect(self.f["fmi2SetFMUstate"](self.c, dangling), False)
        elif then == "free it again":
            self.expect(self.f["fmi2FreeFMUstate"](self.c, ctypes.byref(dangling)), False)

    @precondition(lambda self: self.live)
    @rule(data=st.data(), damage=st.sampled_from(["none", "truncate", "flip"]))
    def serialise_round_trip(self, data, damage):
        s, saved = data.draw(st.sampled_from(self.live))
        size = ctypes.c_size_t()
        self.expect(self.f["fmi2SerializedFMUstateSize"](self.c, s, ctypes.byref(size)), True)
        buf = ctypes.create_string_buffer(size.value)
        self.expect(self.f["fmi2SerializeFMUstate"](self.c, s, buf, size), True)
        blob = bytearray(buf.raw)
        if damage == "truncate":
            blob = blob[:-1]
        elif damage == "flip":
            blob[-2] ^= 0x21
        raw = (ctypes.c_char * len(blob)).from_buffer(blob)
        out = fmi2FMUstate()
        st_ = self.f["fmi2DeSerializeFMUstate"](self.c, raw, len(blob), ctypes.byref(out))
        if self.expect(st_, damage == "none"):
            self.live.append((out, saved))

    @invariant()
    def time_is_known(self):
        if self.phase in (STEP, TERM):
            t = ctypes.c_double()
            assert self.f["fmi2GetRealStatus"](self.c, 2, ctypes.byref(t)) == OK
            assert abs(t.value - self.k * UNIT) <= 1e-9 * max(1.0, t.value), (t.value, self.k)


Fmi.TestCase.settings = settings(max_examples=examples, stateful_step_count=steps,
                                 deadline=None, derandomize=True, database=None,
                                 suppress_health_check=list(HealthCheck))
import unittest
result = unittest.TextTestRunner(verbosity=0).run(
    unittest.defaultTestLoader.loadTestsFromTestCase(Fmi.TestCase))
sys.exit(0 if result.wasSuccessful() else 1)
'''


@pytest.mark.parametrize("model", ["SeaPlant", "SeaController", "HumanArm"])
def test_random_fmi_call_sequences_give_the_allowed_statuses(native, model):
    """Hypothesis drives random call sequences; no crash, every status predicted."""
    pytest.importorskip("hypothesis")
    run = subprocess.run([sys.executable, "-c", STATEFUL, str(native[model]), model, "60",
                          "40"], capture_output=True, text=True, timeout=600)
    assert run.returncode >= 0, f"killed by signal {-run.returncode}: {run.stderr[-3000:]}"
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[:6000]
