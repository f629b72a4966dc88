"""SeaController FMU against the core controller and an independent discretisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal
from test_fmus import Slave, session_fmus

from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.core.discrete import Method
from sea_fmu.core.params import DesignWeights, PIGains, SeaParams
from sea_fmu.core.synthesis import design_two_dof


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    return session_fmus(tmp_path_factory)


TS = 1e-3
N = 400
RNG = np.random.default_rng(20240611)
T = np.arange(N) * TS
INPUTS = {
    "tau_ref": 0.02 * np.sin(2 * math.pi * 2 * T),
    "phi_L_ref": 0.1 * (T >= 0.1),
    "tau_meas": 0.015 * np.sin(2 * math.pi * 2 * T - 0.3) + 1e-3 * RNG.standard_normal(N),
    "phi_L_meas": 0.5 * np.sin(2 * math.pi * 2 * T),
}


def _inputs(k: int, scale: float = 1.0) -> dict[str, float]:
    return {name: scale * float(x[k]) for name, x in INPUTS.items()}


def run_fmu(built_fmus, params, n=N, scale=1.0) -> np.ndarray:
    ctrl = Slave(built_fmus["SeaController"], params)
    out = ctrl.run(0, n, params.get("Ts", TS), lambda k: _inputs(k, scale), ["omega_d", "tau_d"])
    ctrl.free()
    return out


# FMU parameters -> the equivalent core configuration.
CASES = {
    "torque 2-DOF": ({}, ControllerConfig()),
    "torque PI": ({"structure": 1}, ControllerConfig(structure=1)),
    "impedance 2-DOF": ({"mode": 1, "I_d": 0.03, "B_d": 1e-3},
                        ControllerConfig(mode=1, I_d=0.03, B_d=1e-3)),
    "impedance inverse compensator": (
        {"mode": 1, "compensator_kind": 1, "compensator_cutoff_hz": 40.0},
        ControllerConfig(mode=1, compensator_kind=1, compensator_cutoff_hz=40.0)),
    "impedance no compensator": ({"mode": 1, "compensator": False},
                                 ControllerConfig(mode=1, compensator=False)),
    "new design: rho, K_s, Ts": (
        {"rho": 0.002, "K_s": 0.06, "Ts": 5e-4},
        ControllerConfig(weights=DesignWeights(rho=0.002), sea=SeaParams(K_s=0.06), Ts=5e-4)),
    "ZOH, PI gains": ({"method": 1, "structure": 1, "Kp": 150.0, "Ki": 80.0},
                      ControllerConfig(method=Method.ZOH, structure=1,
                                       gains=PIGains(Kp=150.0, Ki=80.0))),
}


@pytest.mark.parametrize("case", CASES)
def test_fmu_matches_the_core_controller_sample_for_sample(built_fmus, case):
    params, config = CASES[case]
    fmu = run_fmu(built_fmus, params)
    core = SeaControllerModel(config)
    ref = np.array([(core.step(**_inputs(k)), core.tau_d) for k in range(N)])
    np.testing.assert_array_equal(fmu, ref)


def test_parameters_change_the_design(built_fmus):
    default, other = run_fmu(built_fmus, {}), run_fmu(built_fmus, {"rho": 0.002})
    assert np.max(np.abs(default[:, 0] - other[:, 0])) > 1e-3


def _tustin(num, den, u):
    numd, dend, _ = signal.cont2discrete((num, den), TS, method="bilinear")
    return signal.dlsim((np.ravel(numd), dend, TS), u)[1][:, 0]


def test_unsaturated_2dof_is_tustin_of_C1_r_minus_C2_y(built_fmus):
    """Independent: scipy's bilinear transform of C1 = n1/p and C2 = q/p (no anti-windup path)."""
    scale = 0.25  # |omega_d| stays well below omega_max
    fmu = run_fmu(built_fmus, {"compensator": False}, scale=scale)[:, 0]
    d = design_two_dof()
    r, y = scale * INPUTS["tau_ref"], scale * INPUTS["tau_meas"]
    ref = _tustin(d.n1, d.p, r) - _tustin(d.q, d.p, y)
    assert np.max(np.abs(fmu)) < 0.5 * 50.0
    assert np.max(np.abs(fmu - ref)) <= 1e-7 * np.max(np.abs(ref))


def test_unsaturated_pi_is_tustin_of_the_papers_204_plus_111_over_s(built_fmus):
    """Independent of the synthesis: C_tau = 204 + 111/s on the torque error (paper)."""
    scale = 0.25
    fmu = run_fmu(built_fmus, {"structure": 1, "compensator": False}, scale=scale)[:, 0]
    e = scale * (INPUTS["tau_ref"] - INPUTS["tau_meas"])
    ref = _tustin([204.0, 111.0], [1.0, 0.0], e)
    assert np.max(np.abs(fmu - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_command_is_computed_from_the_inputs_at_t(built_fmus):
    """After doStep(t, Ts), omega_d is the command from the inputs set before it."""
    ctrl = Slave(built_fmus["SeaController"], {"compensator": False})
    assert ctrl.reals(["omega_d", "tau_d"]) == [0.0, 0.0]   # valid after initialisation
    ctrl.step(0.0, TS, tau_ref=0.01)
    omega_1, tau_d = ctrl.reals(["omega_d", "tau_d"])
    ctrl.free()
    core = SeaControllerModel(ControllerConfig(compensator=False))
    assert omega_1 == core.step(0.01, 0.0, 0.0, 0.0) and omega_1 > 0 and tau_d == 0.01


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_torque_step_saturates_omega_d(built_fmus, sign):
    """design.md: a 0.033 N.m step drives C1's ~2000 rad/s per N.m past +-50 rad/s."""
    ctrl = Slave(built_fmus["SeaController"])
    out = ctrl.run(0, 50, TS, lambda k: {"tau_ref": sign * 0.05}, ["omega_d"])[:, 0]
    ctrl.free()
    assert out[0] == sign * 50.0
    assert np.all(np.abs(out) <= 50.0)


def test_closed_loop_with_the_plant_fmu_tracks_a_torque_step(built_fmus):
    """Controller then plant each Ts (Gauss-Seidel); equals the core loop bit for bit."""
    from sea_fmu.core.plant import SeaPlantModel

    ctrl = Slave(built_fmus["SeaController"])
    plant = Slave(built_fmus["SeaPlant"], {"noise_variance": 0.0})
    core_c, core_p = SeaControllerModel(), SeaPlantModel()
    tau_ref, n = 0.01, 300
    fmu_tau, core_tau = [], []
    meas, phi = plant.reals(["tau_L_meas", "phi_L"])
    for k in range(n):
        ctrl.step(k * TS, TS, tau_ref=tau_ref, tau_meas=meas, phi_L_meas=phi)
        plant.step(k * TS, TS, omega_d=ctrl.get("omega_d"))
        meas, phi, tau = plant.reals(["tau_L_meas", "phi_L", "tau_L"])
        fmu_tau.append(tau)
        u = core_c.step(tau_ref, 0.0, core_p.tau_L_meas, core_p.phi_L)
        core_p.step(k * TS, TS, u)
        core_tau.append(core_p.tau_L)
    ctrl.free()
    plant.free()
    np.testing.assert_array_equal(fmu_tau, core_tau)
    assert fmu_tau[-1] == pytest.approx(tau_ref, rel=0.02)
