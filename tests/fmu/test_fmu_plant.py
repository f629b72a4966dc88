"""SeaPlant FMU against the linear model P(s), G(s), closed forms and the core plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_harness import Slave, session_fmus
from scipy import signal

from sea_fmu.core.model import load_polynomials, plant_polynomials
from sea_fmu.core.params import MechanismParams, SeaParams
from sea_fmu.core.plant import OUTPUT_NAMES, SeaPlantModel


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    return session_fmus(tmp_path_factory)


SEA = SeaParams()  # paper Table 1, the FMU's defaults
R = SEA.r_winch
K_SPRING = SEA.K_s / (2 * R * R)  # one spring [N/m]
IDEAL = {"encoder_resolution": 0.0, "noise_variance": 0.0}


def zoh_response(H, u: np.ndarray, h: float) -> np.ndarray:
    """Exact samples ``y(t_{k+1})`` of ``H(s)`` driven by ``u[k]`` held on ``[t_k, t_{k+1}]``.

    Independent of the plant code: the matrix exponential of a scipy realisation.
    """
    A, B, C, D = signal.tf2ss(H.num, H.den)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), h, method="zoh")
    x = np.zeros(Ad.shape[0])
    y = np.empty(u.size)
    for k, uk in enumerate(u):
        x = Ad @ x + Bd[:, 0] * uk
        y[k] = Cd[0] @ x + Dd[0, 0] * uk  # the input is still held at t_{k+1}
    return y


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_velocity_step_with_fixed_load_matches_P(built_fmus, h):
    """omega_d = 1 rad/s from t = 0, load fixed: tau_L is P(s)'s step response (Table 1)."""
    n = round(0.5 / h)
    plant = Slave(built_fmus["SeaPlant"], {"load_mode": 0, **IDEAL})
    y = plant.run(0, n, h, lambda k: {"omega_d": 1.0}, ["tau_L", "tau_L_meas"])
    plant.free()
    ref = zoh_response(plant_polynomials(SEA), np.ones(n), h)
    assert np.max(np.abs(y[:, 0] - ref)) <= 1e-4 * np.max(np.abs(ref))
    np.testing.assert_allclose(y[:, 1], y[:, 0], rtol=1e-9, atol=1e-15)  # ideal sensor


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_prescribed_load_motion_matches_zoh_discretised_G(built_fmus, h):
    """phi_L_in held over each step (ZOH): tau_L at t_{k+1} is ZOH(G) at that sample."""
    n = round(0.6 / h)
    t = np.arange(n) * h
    u = 0.5 * np.sin(2 * math.pi * 2.0 * t) + 0.2 * (t >= 0.3)
    plant = Slave(built_fmus["SeaPlant"], {"load_mode": 1, **IDEAL})
    y = plant.run(0, n, h, lambda k: {"phi_L_in": float(u[k])},
                  ["tau_L", "phi_L", "omega_L", "phi_A"])
    plant.free()
    ref = zoh_response(load_polynomials(SEA), u, h)
    assert np.max(np.abs(y[:, 0] - ref)) <= 1e-6 * np.max(np.abs(ref))
    np.testing.assert_array_equal(y[:, 1], u)                      # phi_L is the held input
    np.testing.assert_allclose(y[1:, 2], np.diff(u) / h, rtol=1e-12, atol=1e-12)
    assert y[0, 2] == 0.0


def _drive(built_fmus, params, omega_d, seconds=0.3, h=1e-3):
    plant = Slave(built_fmus["SeaPlant"], {"load_mode": 0, **IDEAL, **params})
    names = ["phi_A", "tau_L", "omega_cmd"]
    rows = []
    for k in range(round(seconds / h)):
        plant.step(k * h, h, omega_d=omega_d)
        rows.append((*plant.reals(names), plant.get("slack"), plant.get("at_stop")))
    plant.free()
    return np.array(rows)


@pytest.mark.parametrize("omega_d, slack_side", [(20.0, 2), (-20.0, 1)])
def test_a_cable_goes_slack_past_its_pretension(built_fmus, omega_d, slack_side):
    e0 = 0.01  # 10 mm pretension: slack at |phi_A - phi_L| = e0/r = 1.38 rad, stop far away
    rows = _drive(built_fmus, {"spring_pretension": e0}, omega_d)
    d, tau, slack, stop = rows[:, 0], rows[:, 1], rows[:, 3], rows[:, 4]
    taut = np.abs(d) < e0 / R * (1 - 1e-9)
    assert taut.any() and (~taut).any()
    assert np.all(slack[taut] == 0) and np.all(slack[~taut] == slack_side)
    assert np.all(stop == 0)
    np.testing.assert_allclose(tau[taut], SEA.K_s * d[taut], rtol=1e-9)
    # one spring alone: tau_L = r k (e0 + r |d|) sign(d) = K_s/2 (|d| + e0/r) sign(d)
    sign = np.sign(d[~taut])
    np.testing.assert_allclose(tau[~taut], sign * SEA.K_s / 2 * (np.abs(d[~taut]) + e0 / R),
                               rtol=1e-9)


def test_end_stop_and_slack_engage_together_at_half_travel_pretension(built_fmus):
    """Paper pretension (half the travel): one side slack exactly when the other hits its stop."""
    mech = MechanismParams()
    rows = _drive(built_fmus, {}, 50.0, seconds=0.4)
    d, tau, slack, stop = rows[:, 0], rows[:, 1], rows[:, 3], rows[:, 4]
    inside = d < mech.spring_pretension / R
    assert inside.any() and (~inside).any()
    assert np.all((slack == 0) == inside) and np.all((stop == 0) == inside)
    assert np.all(slack[~inside] == 2) and np.all(stop[~inside] == 1)
    e1 = mech.spring_pretension + R * d[~inside]
    k_stop = mech.stop_stiffness_ratio * K_SPRING
    expected = R * (K_SPRING * e1 + k_stop * (e1 - mech.spring_travel))
    np.testing.assert_allclose(tau[~inside], expected, rtol=1e-9)


@pytest.mark.parametrize("omega_d", [80.0, -80.0])
def test_velocity_command_saturates_at_omega_max(built_fmus, omega_d):
    over = _drive(built_fmus, {}, omega_d, seconds=0.05)
    at_limit = _drive(built_fmus, {}, math.copysign(SEA.omega_max, omega_d), seconds=0.05)
    assert np.all(over[:, 2] == math.copysign(SEA.omega_max, omega_d))
    np.testing.assert_array_equal(over, at_limit)


def test_sensor_is_quantised_to_the_encoder_resolution(built_fmus):
    res = MechanismParams().encoder_resolution
    plant = Slave(built_fmus["SeaPlant"], {"load_mode": 1, "noise_variance": 0.0})
    y = plant.run(0, 300, 1e-3, lambda k: {"omega_d": 3.0, "phi_L_in": 0.3 * math.sin(k / 20)},
                  ["tau_L", "tau_L_meas"])
    plant.free()
    counts = y[:, 1] / (R * K_SPRING * res)          # r k (n1 - n2) res with integer n_i
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.max(np.abs(y[:, 1] - y[:, 0])) <= R * K_SPRING * res * (1 + 1e-9)
    assert np.any(y[:, 1] != y[:, 0])


def test_sensor_noise_is_seeded_gaussian_with_the_given_variance(built_fmus):
    params = {"noise_variance": 0.01, "encoder_resolution": 0.0}
    runs = []
    for seed in (7, 7, 8):
        plant = Slave(built_fmus["SeaPlant"], {**params, "seed": seed})
        runs.append(plant.run(0, 2000, 1e-3, lambda k: {}, ["tau_L", "tau_L_meas"]))
        plant.free()
    noise = runs[0][:, 1] - runs[0][:, 0]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][:, 1], runs[2][:, 1])
    assert np.var(noise) == pytest.approx(0.01, rel=0.1)   # 2000 samples: +-6 % (2 sigma)
    assert abs(np.mean(noise)) < 4 * 0.1 / math.sqrt(2000)


CONFIGS = {
    "fixed": ({"load_mode": 0, "phi_L0": 0.2, "phi_A0": 0.1},
              lambda k: {"omega_d": 5 * math.sin(k / 30)}),
    "prescribed": ({"load_mode": 1},
                   lambda k: {"omega_d": 2.0, "phi_L_in": 0.4 * math.sin(k / 25)}),
    "free": ({"load_mode": 2, "noise_variance": 1e-4, "seed": 3},
             lambda k: {"omega_d": 4 * math.sin(k / 40), "tau_h": 0.01 * math.cos(k / 15)}),
}


@pytest.mark.parametrize("config", CONFIGS)
def test_fmu_is_a_thin_adapter_over_the_core_plant(built_fmus, config):
    """Bit for bit the outputs of sea_fmu.core.plant.SeaPlantModel with the same inputs."""
    params, inputs = CONFIGS[config]
    h, n = 2e-3, 300
    plant = Slave(built_fmus["SeaPlant"], params)
    y = plant.run(0, n, h, inputs, list(OUTPUT_NAMES))
    plant.free()
    mech_names = ("J_L", "b_L", "encoder_resolution")
    core = SeaPlantModel(SEA, MechanismParams(**{k: v for k, v in params.items()
                                                 if k in mech_names}),
                         load_mode=params["load_mode"],
                         noise_variance=params.get("noise_variance", 0.0),
                         seed=params.get("seed", 0))
    core.reset(params.get("phi_A0", 0.0), params.get("phi_L0", 0.0))
    ref = np.empty_like(y)
    for k in range(n):
        u = inputs(k)
        core.step(k * h, h, u.get("omega_d", 0.0), u.get("phi_L_in", 0.0), u.get("tau_h", 0.0))
        ref[k] = [core.outputs()[name] for name in OUTPUT_NAMES]
    np.testing.assert_array_equal(y, ref)


def test_outputs_are_valid_after_initialisation(built_fmus):
    plant = Slave(built_fmus["SeaPlant"], {"phi_A0": 0.5, "phi_L0": 0.2, **IDEAL})
    tau_L, phi_A, phi_L = plant.reals(["tau_L", "phi_A", "phi_L"])
    plant.free()
    assert (phi_A, phi_L) == (0.5, 0.2)
    assert tau_L == pytest.approx(SEA.K_s * 0.3, rel=1e-12)


@pytest.mark.parametrize("m", [2, 10])
def test_one_step_of_m_ms_is_m_steps_of_1_ms_with_the_input_held(built_fmus, m):
    """The plant's substeps do not depend on how the host splits its steps (same max_substep)."""
    names = list(OUTPUT_NAMES)
    one, many = Slave(built_fmus["SeaPlant"], IDEAL), Slave(built_fmus["SeaPlant"], IDEAL)
    for j in range(20):
        omega = 5.0 * math.sin(j / 3)
        one.step(j * m * 1e-3, m * 1e-3, omega_d=omega)
        for i in range(m):
            many.step((j * m + i) * 1e-3, 1e-3, omega_d=omega)
        np.testing.assert_allclose(one.reals(names), many.reals(names), rtol=1e-12, atol=1e-15)
    one.free()
    many.free()


def test_a_non_finite_state_fails_the_step_and_never_reaches_the_outputs(built_fmus):
    """A prescribed load step of 1e308 fails the step instead of publishing tau_L_meas = 0."""
    from fmpy.fmi1 import FMICallException

    s = Slave(built_fmus["SeaPlant"], {"load_mode": 1})
    s.step(0.0, 1e-3, phi_L_in=0.01)
    before = s.reals(list(OUTPUT_NAMES))
    with pytest.raises(FMICallException) as info:
        s.step(1e-3, 1e-3, phi_L_in=1e308)
    assert info.value.status == 2                            # fmi2Discard
    assert s.reals(list(OUTPUT_NAMES)) == before
    errors = [m for st, _, m in s.messages if st >= 3]
    assert errors and "t = 0.001 s" in errors[-1], errors
    s.f.terminate()
    s.f.freeInstance()
