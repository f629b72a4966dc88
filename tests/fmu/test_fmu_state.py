"""FMU state: rollback and serialisation restore everything; instances are independent."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import waits
from fmu_harness import Slave, session_fmus

pytestmark = pytest.mark.slow


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    return session_fmus(tmp_path_factory)


H = 1e-3
N_BEFORE, M_AFTER = 60, 120

# Per FMU: parameters exercising every internal state, inputs of step k, outputs.
SCENARIOS = {
    "SeaPlant": (  # free handle, quantised sensor with seeded noise: integrators + RNG
        {"load_mode": 2, "noise_variance": 0.01, "seed": 11},
        lambda k: {"omega_d": 3 * math.sin(k / 17), "tau_h": 0.01 * math.cos(k / 9)},
        ["tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L", "omega_L", "omega_cmd"]),
    "SeaController": (  # impedance mode: torque loop, compensator and velocity filter states
        {"mode": 1, "I_d": 0.04, "B_d": 5e-4},
        lambda k: {"phi_L_ref": 0.05, "tau_meas": 0.01 * math.sin(k / 7),
                   "phi_L_meas": 0.3 * math.sin(k / 11)},
        ["omega_d", "tau_d"]),
    "HumanArm": (  # stateless, but time-dependent: the clock must come back
        {"pulse_time": 0.1, "pulse_amplitude": 0.2, "pulse_duration": 0.05},
        lambda k: {"phi_L": 0.2 * math.sin(k / 13), "omega_L": 0.1 * math.cos(k / 13)},
        ["tau_h"]),
}


@pytest.mark.parametrize("model", SCENARIOS)
def test_rollback_replays_bit_for_bit(built_fmus, model):
    params, inputs, outputs = SCENARIOS[model]
    s = Slave(built_fmus[model], params)
    s.run(0, N_BEFORE, H, inputs, outputs)
    state = s.f.getFMUstate()
    first = s.run(N_BEFORE, M_AFTER, H, inputs, outputs)
    s.f.setFMUstate(state)
    again = s.run(N_BEFORE, M_AFTER, H, inputs, outputs)   # doStep at t_N is accepted again
    s.f.setFMUstate(state)                                  # a state can be restored twice
    third = s.run(N_BEFORE, M_AFTER, H, inputs, outputs)
    s.f.freeFMUstate(state)
    s.free()
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, third)
    assert np.ptp(first, axis=0).max() > 0


@pytest.mark.parametrize("model", SCENARIOS)
@pytest.mark.parametrize("target", ["same parameters", "default parameters"])
def test_serialised_state_continues_in_another_instance(built_fmus, model, target):
    """Deserialised into another instance (even one built with other parameters)."""
    params, inputs, outputs = SCENARIOS[model]
    src = Slave(built_fmus[model], params)
    src.run(0, N_BEFORE, H, inputs, outputs)
    state = src.f.getFMUstate()
    blob = src.f.serializeFMUstate(state)
    src.f.freeFMUstate(state)
    expected = src.run(N_BEFORE, M_AFTER, H, inputs, outputs)
    src.free()

    dst = Slave(built_fmus[model], params if target == "same parameters" else {})
    dst.run(0, 5, H, lambda k: {}, outputs)             # somewhere else entirely
    restored = dst.f.deSerializeFMUstate(blob)
    dst.f.setFMUstate(restored)
    dst.f.freeFMUstate(restored)
    for name, value in params.items():
        assert dst.get(name) == value
    got = dst.run(N_BEFORE, M_AFTER, H, inputs, outputs)
    dst.free()
    np.testing.assert_array_equal(got, expected)
    assert not [m for m in dst.messages if m[0] >= 3]


@pytest.mark.parametrize("model", SCENARIOS)
def test_reset_gives_a_fresh_instance(built_fmus, model):
    params, inputs, outputs = SCENARIOS[model]
    s = Slave(built_fmus[model], params)
    first = s.run(0, 50, H, inputs, outputs)
    s.f.reset()
    s.f.setupExperiment(startTime=0.0)
    s.f.enterInitializationMode()
    s.set(**params)
    s.f.exitInitializationMode()
    again = s.run(0, 50, H, inputs, outputs)
    s.free()
    np.testing.assert_array_equal(first, again)


def test_two_instances_of_one_fmu_are_independent(built_fmus):
    _, _, outputs = SCENARIOS["SeaPlant"]
    configs = [({"K_s": 0.0484, "noise_variance": 0.01, "seed": 1},
                lambda k: {"omega_d": 2.0}),
               ({"K_s": 0.03, "load_mode": 1, "noise_variance": 0.01, "seed": 2},
                lambda k: {"omega_d": -1.0, "phi_L_in": 0.1 * math.sin(k / 5)})]
    alone = []
    for params, inputs in configs:
        s = Slave(built_fmus["SeaPlant"], params)
        alone.append(s.run(0, 200, H, inputs, outputs))
        s.free()
    a, b = (Slave(built_fmus["SeaPlant"], params) for params, _ in configs)
    together = [np.empty_like(alone[0]), np.empty_like(alone[1])]
    for k in range(200):
        for i, (s, (_, inputs)) in enumerate(zip((a, b), configs, strict=True)):
            s.step(k * H, H, **inputs(k))
            together[i][k] = s.reals(outputs)
    a.free()
    b.free()
    np.testing.assert_array_equal(together[0], alone[0])
    np.testing.assert_array_equal(together[1], alone[1])


def test_three_different_fmus_in_one_process_are_independent(built_fmus):
    alone = {}
    for model, (params, inputs, outputs) in SCENARIOS.items():
        s = Slave(built_fmus[model], params)
        alone[model] = s.run(0, 100, H, inputs, outputs)
        s.free()
    slaves = {model: Slave(built_fmus[model], params)
              for model, (params, _, _) in SCENARIOS.items()}
    together = {model: [] for model in SCENARIOS}
    for k in range(100):
        for model, (_, inputs, outputs) in SCENARIOS.items():
            slaves[model].step(k * H, H, **inputs(k))
            together[model].append(slaves[model].reals(outputs))
    for model, s in slaves.items():
        s.free()
        np.testing.assert_array_equal(np.array(together[model]), alone[model])


# --------------------------------------------------------------------------- bad states
FMI_ERROR = 3


def _status(call) -> int:
    from fmpy.fmi1 import FMICallException

    try:
        call()
    except FMICallException as exc:
        return exc.status
    return 0


def _errors(s: Slave, n: int) -> str:
    return "\n".join(m for st, _, m in s.messages[n:] if st >= 3)


def _blob(s: Slave) -> bytes:
    state = s.f.getFMUstate()
    blob = bytes(s.f.serializeFMUstate(state))
    s.f.freeFMUstate(state)
    return blob


def _corrupt_payload(b: bytes) -> bytes:
    return b[:-3] + bytes([b[-3] ^ 1]) + b[-2:]


BAD_BLOBS = {  # how to spoil a serialised SeaPlant state -> words of the logged reason
    "garbage": (lambda b, other: b"not a state", "not a serialised state"),
    "empty": (lambda b, other: b"", "shorter than the header"),
    "truncated": (lambda b, other: b[:-10], "truncated or padded"),
    "padded": (lambda b, other: b + b"\0", "truncated or padded"),
    "payload changed": (lambda b, other: _corrupt_payload(b), "checksum"),
    "another model": (lambda b, other: other, "a serialised state of HumanArm"),
    "another build": (lambda b, other: b[:100] + b"0" + b[101:], "another build"),
    "bad format": (lambda b, other: b[:8] + b"\x07" + b[9:], "format 7"),
}


@pytest.mark.parametrize("case", BAD_BLOBS)
def test_a_bad_serialised_state_is_refused_and_changes_nothing(built_fmus, case):
    spoil, words = BAD_BLOBS[case]
    params, inputs, outputs = SCENARIOS["SeaPlant"]
    arm = Slave(built_fmus["HumanArm"])
    other = _blob(arm)
    arm.free()
    s = Slave(built_fmus["SeaPlant"], params)
    s.run(0, 20, H, inputs, outputs)
    good = s.f.getFMUstate()
    blob = bytes(s.f.serializeFMUstate(good))
    expected = s.run(20, 10, H, inputs, outputs)
    s.f.setFMUstate(good)
    n = len(s.messages)
    assert _status(lambda: s.f.deSerializeFMUstate(spoil(blob, other))) == FMI_ERROR
    assert words in _errors(s, n)
    s.f.setFMUstate(good)                                   # the error state is left this way
    np.testing.assert_array_equal(s.run(20, 10, H, inputs, outputs), expected)
    s.f.freeFMUstate(good)
    s.free()


def test_states_of_another_instance_or_freed_ones_are_refused(built_fmus):
    params, inputs, outputs = SCENARIOS["SeaPlant"]
    a, b = Slave(built_fmus["SeaPlant"], params), Slave(built_fmus["SeaPlant"], params)
    a.run(0, 10, H, inputs, outputs)
    foreign = b.f.getFMUstate()
    mine = a.f.getFMUstate()
    for state, words in ((foreign, "not a live state of this instance"),):
        n = len(a.messages)
        assert _status(lambda st=state: a.f.setFMUstate(st)) == FMI_ERROR
        assert words in _errors(a, n)
        a.f.setFMUstate(mine)
    freed = b.f.getFMUstate()
    address = freed.value
    b.f.freeFMUstate(freed)
    from fmpy.fmi2 import fmi2FMUstate

    for call in (lambda st: b.f.setFMUstate(st), lambda st: b.f.serializeFMUstate(st)):
        n = len(b.messages)
        assert _status(lambda c=call: c(fmi2FMUstate(address))) == FMI_ERROR
        assert "not a live state of this instance" in _errors(b, n)
        b.f.setFMUstate(foreign)                            # b's own state brings it back
    b.f.freeFMUstate(foreign)
    a.f.freeFMUstate(mine)
    a.run(10, 10, H, inputs, outputs)
    b.run(0, 10, H, inputs, outputs)
    a.free()
    b.free()


def test_a_state_restores_the_mode_it_was_taken_in(built_fmus):
    """A state taken in initialisation mode puts a stepping instance back there."""
    from fmpy.fmi1 import FMICallException

    s = Slave(built_fmus["HumanArm"], initialize=False)
    early = s.f.getFMUstate()
    s.f.exitInitializationMode()
    s.step(0.0, H)
    s.f.setFMUstate(early)
    with pytest.raises(FMICallException):                   # not initialised any more
        s.step(H, H)
    s.f.setFMUstate(early)
    s.f.exitInitializationMode()
    s.step(0.0, H)
    s.f.freeFMUstate(early)
    s.free()


NULL_STATE_SCRIPT = """
import gc, sys, ctypes
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave, fmi2FMUstate
path, unzip = sys.argv[1], sys.argv[2]
md = read_model_description(path)
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, unzipdir=unzip),
              modelIdentifier="SeaPlant", instanceName="p")
f.instantiate(loggingOn=False)
f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
f.doStep(0.0, 1e-3)
lib, c, null = f.dll, f.component, fmi2FMUstate()   # the raw C functions: no exceptions
statuses = [lib.fmi2SetFMUstate(c, null),
            lib.fmi2SerializeFMUstate(c, null, (ctypes.c_char * 16)(), 16),
            lib.fmi2SerializedFMUstateSize(c, null, ctypes.byref(ctypes.c_size_t())),
            lib.fmi2GetFMUstate(c, None),
            lib.fmi2FreeFMUstate(c, None),
            lib.fmi2DoStep(c, 1e-3, 1e-3, 1)]
junk = [bytearray(1000) for _ in range(20000)]   # reuse freed memory, as the crash needed
gc.collect()
lib.fmi2FreeInstance(c)
gc.collect()
lib.fmi2FreeInstance(c)                          # twice: an unknown instance is ignored
print(" ".join(map(str, statuses)))
"""


def test_null_states_never_crash_the_host(built_fmus, tmp_path):
    """Without the guard, pythonfmu returns fmi2Fatal and the host then dies (SIGSEGV)."""
    run = subprocess.run([sys.executable, "-c", NULL_STATE_SCRIPT,
                          str(built_fmus["SeaPlant"].path), str(tmp_path / "u")],
                         capture_output=True, text=True, timeout=waits.SUBPROCESS)
    assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
    assert run.stdout.splitlines()[-1].split() == ["3"] * 6, run.stdout  # Error, never Fatal
    assert "fmi2SetFMUstate: FMUstate is NULL" in run.stdout  # logged though logging is off
