"""FMU state: rollback and serialisation restore everything; instances are independent."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fmus import Slave, session_fmus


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
