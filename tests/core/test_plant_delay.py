"""The plant's input delay T_d: exact for a piecewise-constant command, bounded, saved.

Reference: the same plant without the delay, stepped on a grid fine enough that every
delayed switching instant is a grid point, with the command shifted by T_d by hand
(independent of the delay line). Both integrate with the same RK4 substeps, so they
agree to rounding.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fmu_harness import Slave, session_fmus

from sea_fmu.core.errors import ParameterError
from sea_fmu.core.params import T_D_MAX, SeaParams
from sea_fmu.core.plant import NonFiniteError, SeaPlantModel

IDEAL = {"noise_variance": 0.0}


def commands(n: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-3.0, 3.0, n)


def run_delayed(T_d: float, h: float, u: np.ndarray, load_mode: int = 0,
                tau_h: float = 0.0) -> np.ndarray:
    plant = SeaPlantModel(SeaParams(T_d=T_d), load_mode=load_mode)
    out = []
    for k, uk in enumerate(u):
        plant.step(k * h, h, uk, tau_h=tau_h)
        out.append([plant.tau_L, plant.omega_A, plant.phi_L])
    return np.array(out)


def run_shifted(T_d: float, h: float, fine: float, u: np.ndarray, load_mode: int = 0,
                tau_h: float = 0.0) -> np.ndarray:
    """No delay in the plant: the command u(t - T_d) on a grid of ``fine`` by hand."""
    plant = SeaPlantModel(SeaParams(), load_mode=load_mode)
    per = round(h / fine)
    out = []
    for j in range(u.size * per):
        t = j * fine
        k = math.floor((t - T_d) / h + 1e-9)
        plant.step(t, fine, u[k] if k >= 0 else 0.0, tau_h=tau_h)
        if j % per == per - 1:
            out.append([plant.tau_L, plant.omega_A, plant.phi_L])
    return np.array(out)


@pytest.mark.parametrize("T_d, h, fine, load_mode", [
    (1.5e-3, 1e-3, 0.5e-3, 0),     # the report's rig: the instant halfway through a step
    (0.3e-3, 1e-3, 0.1e-3, 0),     # segments of 0.3 and 0.7 ms
    (2.0e-3, 1e-3, 1e-3, 0),       # a whole number of steps: no split
    (0.7e-3, 2e-3, 0.1e-3, 2),     # free handle, a human torque held
])
def test_delay_is_exact_for_a_piecewise_constant_command(T_d, h, fine, load_mode):
    u = commands(300)
    tau_h = 0.002 if load_mode == 2 else 0.0
    got = run_delayed(T_d, h, u, load_mode, tau_h)
    ref = run_shifted(T_d, h, fine, u, load_mode, tau_h)
    scale = np.max(np.abs(ref), axis=0) + 1e-300
    assert np.max(np.abs(got - ref) / scale) <= 1e-12


def test_a_command_acts_exactly_T_d_later():
    """A step of omega_d at t = 0 with T_d = 2.5 ms: nothing moves before 2.5 ms."""
    plant = SeaPlantModel(SeaParams(T_d=2.5e-3))
    seen = []
    for k in range(4):
        plant.step(k * 1e-3, 1e-3, 1.0)
        seen.append((plant.tau_L, plant.omega_A, plant.omega_cmd))
    assert [s[:2] for s in seen[:2]] == [(0.0, 0.0), (0.0, 0.0)]
    assert seen[2][1] > 0.0 and seen[3][1] > seen[2][1]
    assert all(s[2] == 1.0 for s in seen)  # omega_cmd: the command received, not delayed


@pytest.mark.parametrize("value, words", [
    (-1e-3, "T_d: must be >= 0"), (T_D_MAX * 1.01, f"T_d: must be <= {T_D_MAX:g}"),
    (math.nan, "T_d: must be finite"), ("1ms", "T_d: expected a number"),
])
def test_bad_delays_are_refused_naming_T_d(value, words):
    with pytest.raises(ParameterError, match=words):
        SeaParams(T_d=value)


def test_state_round_trip_keeps_the_pending_commands():
    u = commands(80, seed=3)
    h = 1e-3
    a = SeaPlantModel(SeaParams(T_d=3.3e-3), noise_variance=1e-6, seed=4)
    for k in range(40):
        a.step(k * h, h, u[k])
    blob = a.to_bytes()
    assert len(json.loads(blob)["state"]["delay"]["pending"]) == 3  # the last 3 act after t
    b = SeaPlantModel.from_bytes(blob)
    c = SeaPlantModel(SeaParams(T_d=3.3e-3), noise_variance=1e-6, seed=4)
    c.set_state(a.get_state())
    for k in range(40, 80):
        for p in (a, b, c):
            p.step(k * h, h, u[k])
        assert b.outputs() == a.outputs() == c.outputs()


def test_a_state_without_the_delay_line_is_refused_by_a_delayed_plant():
    state = SeaPlantModel().get_state()
    del state["delay"]
    with pytest.raises(ParameterError, match="without the delay line"):
        SeaPlantModel(SeaParams(T_d=1e-3)).set_state(state)
    SeaPlantModel().set_state(state)  # an older state of an undelayed plant still loads


def test_a_refused_step_leaves_the_delay_line_as_it_was():
    u = commands(30, seed=5)
    h = 1e-3
    a = SeaPlantModel(SeaParams(T_d=1.5e-3), load_mode=2)
    b = SeaPlantModel(SeaParams(T_d=1.5e-3), load_mode=2)
    for k in range(10):
        a.step(k * h, h, u[k])
        b.step(k * h, h, u[k])
    with pytest.raises(NonFiniteError):
        a.step(10 * h, h, 40.0, tau_h=1e308)
    for k in range(10, 30):
        a.step(k * h, h, u[k])
        b.step(k * h, h, u[k])
    assert a.outputs() == b.outputs()


@pytest.fixture(scope="module")
def built_fmus(tmp_path_factory):
    return session_fmus(tmp_path_factory)


@pytest.mark.slow  # builds a pythonfmu FMU
def test_pythonfmu_seaplant_takes_T_d(built_fmus):
    """The FMU's T_d parameter reaches the plant: its trajectory is the core plant's."""
    h, n = 1e-3, 60
    u = commands(n, seed=7)
    plant = Slave(built_fmus["SeaPlant"], {"T_d": 1.5e-3, **IDEAL})
    y = plant.run(0, n, h, lambda k: {"omega_d": float(u[k])}, ["tau_L"])
    plant.free()
    ref = run_delayed(1.5e-3, h, u)[:, 0]
    np.testing.assert_allclose(y[:, 0], ref, rtol=0, atol=1e-15)
    assert np.max(np.abs(ref - run_delayed(0.0, h, u)[:, 0])) > 0.05 * np.max(np.abs(ref))


@pytest.mark.parametrize("model", ["SeaPlant", "SeaController"])
def test_validate_takes_T_d_on_the_native_models(model):
    """Both native models have the input delay (the plant's delay line, the controller's
    design), so validate finds nothing in T_d; a T_d out of range is still refused."""
    from sea_fmu.cosim.scenario.checks import _instance_problems

    assert _instance_problems(model, {"T_d": 1.5e-3}, {}, 1e-3) == []
    bad = _instance_problems(model, {"T_d": 1.0}, {}, 1e-3)
    assert [name for name, _ in bad] == ["T_d"]
