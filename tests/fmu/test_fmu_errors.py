"""Rejections: bad parameters, NaN inputs, wrong steps, calls out of order. Logged, never NaN.

The pythonfmu FMUs carry the guard library (``sea_fmu/fmu/guard_src``) when a C
compiler is present at build time, as in CI: a rejected ``doStep`` returns
fmi2Discard (the instance is then in the FMI state stepFailed, where only
``fmi2SetFMUstate``, ``fmi2Terminate``, ``fmi2Reset``, getters and
``fmi2FreeInstance`` are allowed); every other rejection returns fmi2Error (the
instance is in the error state until ``fmi2SetFMUstate`` or ``fmi2Reset``). The
reason is logged with status fmi2Error and names the variable and the time.
fmpy raises both as FMICallException.
"""

from __future__ import annotations

import gc
import math
import subprocess
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmu_harness import BuiltFmu, Slave, session_fmus

from sea_fmu.core.sources import SOURCE_KINDS
from sea_fmu.fmu.build import GUARD_CFLAGS, GuardUnavailableWarning, build_fmus, guard_status

pytestmark = pytest.mark.slow

FMI_DISCARD, FMI_ERROR = 2, 3


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    return session_fmus(tmp_path_factory)


@pytest.fixture(scope="session")
def source_fmu(tmp_path_factory) -> BuiltFmu:
    folder = tmp_path_factory.mktemp("source")
    path = build_fmus(folder / "out", names=["SignalSource"])["SignalSource"]
    return BuiltFmu("SignalSource", path, read_model_description(str(path)),
                    extract(str(path), unzipdir=str(folder / "unzip")))


NAN = float("nan")
H = 1e-3


def expect(slave: Slave, call, status: int, *words: str) -> str:
    """``call()`` must fail with ``status`` and log errors naming every one of ``words``."""
    n = len(slave.messages)
    with pytest.raises(FMICallException) as info:
        call()
    assert info.value.status == status, (info.value, slave.messages[n:])
    new = [(s, c, m) for s, c, m in slave.messages[n:] if s >= 3]
    text = "\n".join(m for _, _, m in new)
    assert new and all(c == "logStatusError" for _, c, _ in new), slave.messages[n:]
    for word in words:
        assert word in text, (word, text)
    return text


def _outputs(s: Slave) -> list[str]:
    return [v.name for v in s.fmu.md.modelVariables
            if v.causality == "output" and v.type == "Real"]


def test_the_fmus_built_here_carry_the_guard_library(built_fmus):
    """With a C compiler (as in CI) <model>.so is the guard, pythonfmu's library is beside it."""
    assert guard_status()[0] is not None, guard_status()[1]
    for model in ("SeaPlant", "SeaController", "HumanArm"):
        with zipfile.ZipFile(built_fmus[model].path) as z:
            names = set(z.namelist())
            guard = z.read(f"binaries/linux64/{model}.so")
            inner = z.read(f"binaries/linux64/{model}_pythonfmu.so")
        assert f"binaries/win64/{model}.dll" in names       # Windows: pythonfmu's own, no guard
        assert b"fmi2_guard" not in inner and b"_pythonfmu.so" in guard
        assert built_fmus[model].md.guid.encode() in guard    # the GUID checked at instantiate


def test_the_guard_compiles_without_a_warning(tmp_path):
    from sea_fmu.fmu import build

    cc = guard_status()[0].partition("|")[0].split()
    src = build._package_dir() / "fmu" / "guard_src"
    headers = build._package_dir() / "fmu" / "c" / "headers" / "fmi2"  # shared FMI headers
    run = subprocess.run([*cc, *GUARD_CFLAGS, "-Werror", '-DSEAFMU_MODEL="M"',
                          '-DSEAFMU_GUID="{g}"', "-I", str(headers), "-o", str(tmp_path / "g.so"),
                          str(src / "fmi2_guard.c"), "-ldl", "-pthread"],
                         capture_output=True, text=True)
    assert run.returncode == 0 and run.stderr == "", run.stderr


def test_without_a_compiler_the_build_says_so_once_and_still_works(monkeypatch, tmp_path):
    from sea_fmu.fmu import build

    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setattr(build, "_WARNED", [])
    with pytest.warns(GuardUnavailableWarning, match="no C compiler") as record:
        paths = build_fmus(tmp_path / "out", names=["HumanArm"])
        build_fmus(tmp_path / "out", names=["HumanArm"])       # once per process
    assert len(record) == 1
    assert len(paths.notes) == 1 and "without the guard library" in paths.notes[0]
    with zipfile.ZipFile(paths["HumanArm"]) as z:
        assert "binaries/linux64/HumanArm_pythonfmu.so" not in z.namelist()
    md = read_model_description(str(paths["HumanArm"]))
    fmu = BuiltFmu("HumanArm", paths["HumanArm"], md,
                   extract(str(paths["HumanArm"]), unzipdir=str(tmp_path / "unzip")))
    s = Slave(fmu, {"amplitude": 0.1, "frequency": 2.0})
    s.step(0.0, 0.1)
    assert s.get("tau_h") != 0.0
    s.free()


BAD_PARAMETERS = [
    ("SeaPlant", {"K_s": -0.0484}, "K_s"),
    ("SeaPlant", {"J_A": 0.0}, "J_A"),
    ("SeaPlant", {"load_mode": 3}, "load_mode"),
    ("SeaPlant", {"seed": -1}, "seed"),
    ("SeaPlant", {"J_L": NAN}, "J_L"),
    ("SeaPlant", {"spring_pretension": 0.5}, "spring_pretension"),
    ("SeaPlant", {"max_substep": 0.0}, "max_substep"),
    ("SeaPlant", {"phi_A0": 1e308, "phi_L0": -1e308}, "phi_A0"),  # initial torque not finite
    ("SeaController", {"rho": 0.0}, "rho"),
    ("SeaController", {"rho": -5e-4}, "rho"),
    ("SeaController", {"K_s": -0.0484}, "K_s"),
    ("SeaController", {"mode": 2}, "mode"),
    ("SeaController", {"structure": 7}, "structure"),
    ("SeaController", {"method": 2}, "method"),
    ("SeaController", {"compensator_kind": 5}, "compensator_kind"),
    ("SeaController", {"Ts": 0.0}, "Ts"),
    ("SeaController", {"I_d": -1.0}, "I_d"),
    ("SeaController", {"Kp": math.inf}, "Kp"),
    ("HumanArm", {"K_h": -1.0}, "K_h"),
    ("HumanArm", {"frequency": NAN}, "frequency"),
]


@pytest.mark.parametrize("model, params, name", BAD_PARAMETERS,
                         ids=[f"{m}-{n}={list(p.values())[0]}" for m, p, n in BAD_PARAMETERS])
def test_bad_parameter_fails_initialisation_and_every_later_step(built_fmus, model, params,
                                                                  name):
    s = Slave(built_fmus[model], params, initialize=False)
    expect(s, s.f.exitInitializationMode, FMI_ERROR, name, "bad parameter")
    for _ in range(2):
        expect(s, lambda: s.f.doStep(0.0, H), FMI_ERROR, "fmi2DoStep", "state error")
    assert all(math.isfinite(x) for x in s.reals(_outputs(s)))  # getters work for debugging
    s.f.freeInstance()


NAN_INPUTS = [
    ("SeaPlant", "omega_d"), ("SeaPlant", "phi_L_in"), ("SeaPlant", "tau_h"),
    ("SeaController", "tau_ref"), ("SeaController", "tau_meas"),
    ("SeaController", "phi_L_meas"), ("SeaController", "phi_L_ref"),
    ("HumanArm", "phi_L"), ("HumanArm", "omega_L"),
]


@pytest.mark.parametrize("model, name", NAN_INPUTS)
@pytest.mark.parametrize("bad", [NAN, math.inf])
def test_non_finite_input_discards_the_step_and_leaves_the_state(built_fmus, model, name, bad):
    s = Slave(built_fmus[model])
    outputs = _outputs(s)
    for k in range(3):
        s.step(k * H, H)
    before = s.reals(outputs)
    saved = s.f.getFMUstate()
    expect(s, lambda: s.step(3 * H, H, **{name: bad}), FMI_DISCARD, name, repr(3 * H))
    assert s.reals(outputs) == before                       # never a NaN, nothing advanced
    expect(s, lambda: s.step(3 * H, H), FMI_ERROR, "stepFailed")  # FMI: no doStep after it
    s.f.setFMUstate(saved)                                   # the host rolls back and goes on
    s.step(3 * H, H, **{name: 0.0})
    assert all(math.isfinite(x) for x in s.reals(outputs))
    s.f.freeFMUstate(saved)
    s.free()


# Inputs that a core accepts but that make an output or a state non-finite in the step.
NON_FINITE_AFTER_STEP = [
    ("SeaPlant", {"load_mode": 1}, {"phi_L_in": 1e308}),       # omega_L = 1e308 / h
    ("SeaController", {}, {"tau_meas": 1e308}),                 # the torque loop's state
    ("HumanArm", {"K_h": 10.0}, {"phi_L": 1e308}),              # tau_h = -K_h phi_L
]


@pytest.mark.parametrize("model, params, inputs", NON_FINITE_AFTER_STEP,
                         ids=[m for m, _, _ in NON_FINITE_AFTER_STEP])
def test_a_step_that_would_publish_a_non_finite_value_fails(built_fmus, model, params, inputs):
    """Discarded with the time named; the outputs stay at their last valid values."""
    s = Slave(built_fmus[model], params)
    outputs = _outputs(s)
    for k in range(3):
        s.step(k * H, H)
    before = s.reals(outputs)
    expect(s, lambda: s.step(3 * H, H, **inputs), FMI_DISCARD, f"t = {3 * H!r} s", model)
    assert s.reals(outputs) == before
    s.f.terminate()
    s.f.freeInstance()


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_signal_source_never_publishes_an_infinite_value(source_fmu):
    """y(0) = 1e308 is published; y(0.25) = 1e308 + 1.5e308 overflows: the step fails."""
    s = Slave(source_fmu, {"kind": SOURCE_KINDS.index("sine"), "amplitude": 1.5e308,
                           "frequency": 1.0, "offset": 1e308})
    assert s.get("y") == 1e308
    expect(s, lambda: s.step(0.0, 0.25), FMI_DISCARD, "y = inf", "is not finite", "t = 0.0 s")
    assert s.get("y") == 1e308
    s.f.terminate()
    s.f.freeInstance()


@pytest.mark.parametrize("m", [1, 2, 3, 10, 16, 1000])
def test_controller_takes_any_whole_number_of_samples_per_step(built_fmus, m):
    s = Slave(built_fmus["SeaController"])
    s.step(0.0, m * 1e-3 * (1 + 1e-12), tau_ref=0.01)       # within the 1e-9 tolerance
    assert s.get("omega_d") != 0.0
    s.free()


@pytest.mark.parametrize("h", [1.5e-3, 5e-4, 1e-3 * (1 + 1e-7), 2e-3 * (1 - 1e-8)])
def test_controller_refuses_a_step_that_is_not_a_multiple_of_Ts(built_fmus, h):
    s = Slave(built_fmus["SeaController"])
    text = expect(s, lambda: s.step(0.0, h), FMI_DISCARD, repr(h), "Ts = 0.001",
                  "whole number of samples")
    assert "step size" in text
    s.f.terminate()
    s.f.freeInstance()


def test_controller_refuses_more_samples_than_one_step_may_run(built_fmus):
    s = Slave(built_fmus["SeaController"])
    expect(s, lambda: s.step(0.0, 1e3), FMI_DISCARD, "1000.0", "more than")
    s.f.terminate()
    s.f.freeInstance()


@pytest.mark.parametrize("model", ["SeaController", "SeaPlant", "HumanArm"])
def test_step_at_the_wrong_communication_point_names_both_times(built_fmus, model):
    s = Slave(built_fmus[model], start_time=0.5)
    for k in range(3):
        s.step(0.5 + k * H, H)
    saved = s.f.getFMUstate()
    expect(s, lambda: s.step(0.5 + 5 * H, H), FMI_DISCARD, repr(0.5 + 5 * H), repr(0.5 + 3 * H))
    s.f.setFMUstate(saved)
    expect(s, lambda: s.step(0.5 + 2 * H, H), FMI_DISCARD, repr(0.5 + 2 * H))
    s.f.setFMUstate(saved)
    s.step(0.5 + 3 * H, H)                                   # t0 + n h is still accepted
    s.f.freeFMUstate(saved)
    s.free()


def test_time_is_t0_plus_n_h_not_accumulated(built_fmus):
    """10 000 steps, at the exact points t0 + n Ts or at a master's drifting ``t += Ts``.

    Both pass the check and give the outputs of exact stepping; a point one step
    away from the FMU's clock does not pass after them.
    """
    inputs = lambda k: {"tau_ref": 0.01 * math.sin(k / 50)}  # noqa: E731
    exact, mixed = (Slave(built_fmus["SeaController"], start_time=0.1) for _ in range(2))
    t, drift = 0.1, 0.0
    for n in range(10_000):
        exact.step(0.1 + n * 1e-3, 1e-3, **inputs(n))
        mixed.step(0.1 + n * 1e-3 if n % 2 else t, 1e-3, **inputs(n))
        drift = max(drift, abs(t - (0.1 + n * 1e-3)))
        t += 1e-3
    assert drift > 0.0                                       # the accumulated time did drift
    assert mixed.reals(["omega_d", "tau_d"]) == exact.reals(["omega_d", "tau_d"])
    expect(mixed, lambda: mixed.step(t + 1e-3, 1e-3), FMI_DISCARD, repr(t + 1e-3))
    exact.free()
    mixed.f.terminate()
    mixed.f.freeInstance()


def test_controller_clock_stays_exact_when_the_number_of_samples_changes(built_fmus):
    """Steps of 1, 3, 10, 1, 7 ... samples: each accepted at t0 + k Ts, k the sample count."""
    s = Slave(built_fmus["SeaController"], start_time=0.25)
    k = 0
    for m in [1, 3, 10, 1, 7, 2, 16, 1, 5] * 20:
        s.step(0.25 + k * 1e-3, m * 1e-3, tau_ref=0.01)
        k += m
    saved = s.f.getFMUstate()
    expect(s, lambda: s.step(0.25 + (k - 1) * 1e-3, 1e-3), FMI_DISCARD,
           repr(0.25 + (k - 1) * 1e-3), repr(0.25 + k * 1e-3))
    s.f.setFMUstate(saved)
    s.step(0.25 + k * 1e-3, 4e-3)
    s.f.freeFMUstate(saved)
    s.free()


ILLEGAL = [  # (what, call on the slave, words the logged reason must hold)
    ("fixed parameter after initialisation", lambda s: s.set(K_s=1.0),
     ("K_s is a fixed parameter",)),
    ("an output", lambda s: s.set(omega_d=3.0), ("omega_d", "cannot be set")),
    ("the constant version", lambda s: s.f.setString([0], ["9.9"]), ("sea_fmu_version",)),
    ("a Real of an Integer", lambda s: s.f.setReal([1], [1.0]), ("not a Real",)),
    ("getReal of an unknown value reference", lambda s: s.f.getReal([999]),
     ("value reference 999",)),
    ("getInteger of a Real", lambda s: s.f.getInteger([26]), ("value reference 26",)),
    ("setupExperiment after initialisation", lambda s: s.f.setupExperiment(startTime=0.0),
     ("fmi2SetupExperiment", "stepComplete")),
    ("exitInitializationMode twice", lambda s: s.f.exitInitializationMode(),
     ("fmi2ExitInitializationMode", "stepComplete")),
]


@pytest.mark.parametrize("what, call, words", ILLEGAL, ids=[w for w, _, _ in ILLEGAL])
def test_illegal_calls_return_error_and_change_nothing(built_fmus, what, call, words):
    s = Slave(built_fmus["SeaController"])
    s.step(0.0, H, tau_ref=0.01)
    before = s.reals(["omega_d", "tau_d"])
    saved = s.f.getFMUstate()
    expect(s, lambda: call(s), FMI_ERROR, *words)
    assert s.get("K_s") == 0.0484 and s.reals(["omega_d", "tau_d"]) == before
    expect(s, lambda: s.step(H, H), FMI_ERROR, "state error")  # until restored or reset
    s.f.setFMUstate(saved)
    s.step(H, H)
    s.f.freeFMUstate(saved)
    s.free()


AFTER_TERMINATE = [
    ("doStep", lambda s: s.f.doStep(1e-3, 1e-3)),
    ("setReal", lambda s: s.set(omega_d=1.0)),
    ("exitInitializationMode", lambda s: s.f.exitInitializationMode()),
    ("terminate", lambda s: s.f.terminate()),
]


@pytest.mark.parametrize("what, call", AFTER_TERMINATE, ids=[w for w, _ in AFTER_TERMINATE])
def test_calls_after_terminate_are_refused(built_fmus, what, call):
    s = Slave(built_fmus["SeaPlant"])
    s.step(0.0, H)
    s.f.terminate()
    expect(s, lambda: call(s), FMI_ERROR, what[0].upper() + what[1:], "terminated")
    assert all(math.isfinite(x) for x in s.reals(_outputs(s)))
    s.f.reset()                                              # reset is always allowed
    s.f.setupExperiment(startTime=0.0)
    s.f.enterInitializationMode()
    s.f.exitInitializationMode()
    s.step(0.0, H)
    s.free()


def test_a_wrong_guid_is_refused_at_instantiation(built_fmus):
    from fmpy.fmi2 import FMU2Slave

    fmu = built_fmus["HumanArm"]
    recorder = Slave(fmu)                                    # its callbacks record messages
    recorder.free()
    n = len(recorder.messages)
    f = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=fmu.unzipdir,
                  modelIdentifier="HumanArm", instanceName="wrong")
    with pytest.raises(Exception, match="instantiate"):
        f.instantiate(callbacks=recorder._callbacks, loggingOn=False)  # errors are logged anyway
    text = "\n".join(m for _, _, m in recorder.messages[n:])
    assert "wrong GUID" in text and fmu.md.guid in text, text
    f.freeLibrary()


def test_host_survives_many_rejections_and_garbage_collection(built_fmus):
    bad = Slave(built_fmus["SeaPlant"], {"K_s": -1.0}, initialize=False)
    expect(bad, bad.f.exitInitializationMode, FMI_ERROR, "K_s")
    for _ in range(20):
        expect(bad, lambda: bad.f.doStep(0.0, H), FMI_ERROR, "state error")
    bad.f.freeInstance()
    gc.collect()
    good = Slave(built_fmus["SeaPlant"])
    out = good.run(0, 10, H, lambda k: {"omega_d": 1.0}, ["tau_L"])
    good.free()
    assert np.all(np.isfinite(out)) and out[-1, 0] > 0
