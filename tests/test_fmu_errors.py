"""Rejections: bad parameters, NaN inputs, wrong steps. Logged, never a crash or a NaN.

pythonfmu 0.7 cannot return fmi2Error safely (a Python exception becomes fmi2Fatal
and can crash the host later); a rejected doStep returns fmi2Discard, which fmpy
raises as FMICallException, and the reason is logged with status fmi2Error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fmus import Slave, expect_rejection, session_fmus


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    return session_fmus(tmp_path_factory)


NAN = float("nan")
H = 1e-3

BAD_PARAMETERS = [
    ("SeaPlant", {"K_s": -0.0484}, "K_s"),
    ("SeaPlant", {"J_A": 0.0}, "J_A"),
    ("SeaPlant", {"load_mode": 3}, "load_mode"),
    ("SeaPlant", {"seed": -1}, "seed"),
    ("SeaPlant", {"J_L": NAN}, "J_L"),
    ("SeaPlant", {"spring_pretension": 0.5}, "spring_pretension"),
    ("SeaPlant", {"max_substep": 0.0}, "max_substep"),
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


def _outputs(s: Slave) -> list[str]:
    return [v.name for v in s.fmu.md.modelVariables if v.causality == "output"]


@pytest.mark.parametrize("model, params, name", BAD_PARAMETERS,
                         ids=[f"{m}-{n}={list(p.values())[0]}" for m, p, n in BAD_PARAMETERS])
def test_bad_parameter_is_logged_and_every_step_is_rejected(built_fmus, model, params, name):
    s = Slave(built_fmus[model], params)
    at_init = [m for st, _, m in s.messages if st >= 3]
    assert at_init and name in at_init[0] and "bad parameter" in at_init[0]
    for _ in range(2):
        expect_rejection(s, lambda: s.step(0.0, H), name)
    assert all(math.isfinite(x) for x in s.reals(_outputs(s)))
    s.free()


NAN_INPUTS = [
    ("SeaPlant", "omega_d"), ("SeaPlant", "phi_L_in"), ("SeaPlant", "tau_h"),
    ("SeaController", "tau_ref"), ("SeaController", "tau_meas"),
    ("SeaController", "phi_L_meas"), ("SeaController", "phi_L_ref"),
    ("HumanArm", "phi_L"), ("HumanArm", "omega_L"),
]


@pytest.mark.parametrize("model, name", NAN_INPUTS)
@pytest.mark.parametrize("bad", [NAN, math.inf])
def test_non_finite_input_rejects_the_step_and_leaves_the_state(built_fmus, model, name, bad):
    s = Slave(built_fmus[model])
    outputs = _outputs(s)
    for k in range(3):
        s.step(k * H, H)
    before = s.reals(outputs)
    expect_rejection(s, lambda: s.step(3 * H, H, **{name: bad}), name)
    assert s.reals(outputs) == before                       # never a NaN, nothing advanced
    s.step(3 * H, H, **{name: 0.0})                          # the host fixes it and goes on
    assert all(math.isfinite(x) for x in s.reals(outputs))
    s.free()


@pytest.mark.parametrize("h", [2e-3, 5e-4, 1e-3 * (1 + 1e-7)])
def test_controller_rejects_a_step_that_is_not_Ts(built_fmus, h):
    s = Slave(built_fmus["SeaController"])
    text = expect_rejection(s, lambda: s.step(0.0, h), repr(h), "Ts = 0.001")
    assert "step size" in text
    s.step(0.0, 1e-3 * (1 + 1e-12))                          # within the 1e-9 tolerance
    s.free()


@pytest.mark.parametrize("model", ["SeaController", "SeaPlant", "HumanArm"])
def test_step_at_the_wrong_communication_point_names_both_times(built_fmus, model):
    s = Slave(built_fmus[model], start_time=0.5)
    for k in range(3):
        s.step(0.5 + k * H, H)
    expect_rejection(s, lambda: s.step(0.5 + 5 * H, H), repr(0.5 + 5 * H), repr(0.5 + 3 * H))
    expect_rejection(s, lambda: s.step(0.5 + 2 * H, H), repr(0.5 + 2 * H))
    s.step(0.5 + 3 * H, H)                                   # t0 + n h is still accepted
    s.free()


def test_time_is_t0_plus_n_h_not_accumulated(built_fmus):
    """10 000 steps at the exact points t0 + n*Ts pass; a master's t += Ts drifts but passes too."""
    s = Slave(built_fmus["SeaController"], start_time=0.1)
    t = 0.1
    for n in range(10_000):
        s.step(0.1 + n * 1e-3 if n % 2 else t, 1e-3)
        t += 1e-3
    s.free()


def test_illegal_sets_are_logged_and_ignored(built_fmus):
    s = Slave(built_fmus["SeaController"])
    n = len(s.messages)
    s.set(K_s=1.0)                  # fixed parameter after initialisation
    s.set(omega_d=3.0)              # an output
    s.f.setString([0], ["9.9"])     # the constant sea_fmu_version
    errors = [m for st, _, m in s.messages[n:] if st >= 3]
    assert len(errors) == 3
    assert "K_s is a fixed parameter" in errors[0] and "omega_d" in errors[1]
    assert "sea_fmu_version" in errors[2]
    assert s.get("K_s") == 0.0484 and s.get("omega_d") == 0.0
    s.step(0.0, H)
    s.free()


def test_host_survives_many_rejections_and_garbage_collection(built_fmus):
    import gc

    bad = Slave(built_fmus["SeaPlant"], {"K_s": -1.0})
    for _ in range(20):
        expect_rejection(bad, lambda: bad.step(0.0, H), "K_s")
    bad.free()
    gc.collect()
    good = Slave(built_fmus["SeaPlant"])
    out = good.run(0, 10, H, lambda k: {"omega_d": 1.0}, ["tau_L"])
    good.free()
    assert np.all(np.isfinite(out)) and out[-1, 0] > 0


@pytest.mark.parametrize("model", ["SeaPlant", "SeaController", "HumanArm"])
def test_a_garbage_serialised_state_is_logged_and_ignored(built_fmus, model):
    s = Slave(built_fmus[model])
    s.step(0.0, H)
    before = s.reals(_outputs(s))
    state = s.f.deSerializeFMUstate(b"not a state")
    s.f.setFMUstate(state)
    s.f.freeFMUstate(state)
    errors = [m for st, _, m in s.messages if st >= 3]
    assert errors and "fmi2SetFMUstate ignored" in errors[-1] and "deserialise" in errors[-1]
    assert s.reals(_outputs(s)) == before
    s.step(H, H)                                             # the instance goes on
    s.free()
