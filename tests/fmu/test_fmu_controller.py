"""SeaController FMU against the core controller and an independent discretisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_harness import Slave, session_fmu_folder, session_fmus
from scipy import signal

from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.core.discrete import Method
from sea_fmu.core.params import DesignWeights, PIGains, SeaParams
from sea_fmu.core.sources import SOURCE_KINDS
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
    """With Table 1's design, a 0.033 N.m step drives C1's ~2000 rad/s per N.m past +-50 rad/s."""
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


# --------------------------------------------------------------------------- multi-rate
@pytest.mark.parametrize("m", [2, 10, 16])
def test_a_step_of_m_samples_is_m_steps_of_one_with_the_inputs_held(built_fmus, m):
    """doStep(t, m Ts) runs the m samples that m doStep(Ts) with the same inputs run."""
    params = {"mode": 1, "I_d": 0.03, "B_d": 1e-3}
    one, many = Slave(built_fmus["SeaController"], params), Slave(built_fmus["SeaController"],
                                                                  params)
    for j in range(N // m):
        held = _inputs(j * m)
        one.step(j * m * TS, m * TS, **held)
        for i in range(m):
            many.step((j * m + i) * TS, TS, **held)
        assert one.reals(["omega_d", "tau_d"]) == many.reals(["omega_d", "tau_d"]), j
    one.free()
    many.free()


def _loop(built_fmus, h: float, hold: int, params: dict, n: int) -> np.ndarray:
    """Controller and plant stepped by ``h``; tau_L at t = k*hold*h (k = 1, 2, ...).

    Both FMUs' inputs are updated every ``hold`` steps only (``hold = 1``: each step).
    """
    ctrl = Slave(built_fmus["SeaController"], params)
    plant = Slave(built_fmus["SeaPlant"], {"noise_variance": 0.0})
    meas, phi = plant.reals(["tau_L_meas", "phi_L"])
    out = []
    for k in range(n):
        if k % hold == 0:
            ctrl.set(tau_ref=0.01, tau_meas=meas, phi_L_meas=phi)
            for i in range(hold):
                ctrl.step((k + i) * h, h)
            plant.set(omega_d=ctrl.get("omega_d"))
        plant.step(k * h, h)
        if (k + 1) % hold == 0:
            meas, phi, tau = plant.reals(["tau_L_meas", "phi_L", "tau_L"])
            out.append(tau)
    ctrl.free()
    plant.free()
    return np.array(out)


@pytest.mark.parametrize("structure", [0, 1], ids=["2-DOF", "PI"])
def test_a_10_ms_loop_is_the_1_ms_loop_with_its_inputs_held_over_10_ms(built_fmus, structure):
    """Controller (10 samples per step) and plant at h = 10 ms, against 1 ms steps.

    Holding both FMUs' inputs over 10 ms in the 1 ms loop gives the 10 ms loop bit
    for bit: the held inputs are the whole difference. (The free 1 ms loop differs
    by what they change; see the next test.)
    """
    params = {"structure": structure}
    coarse = _loop(built_fmus, 10 * TS, 1, params, 50)
    held = _loop(built_fmus, TS, 10, params, 500)
    np.testing.assert_array_equal(coarse, held)
    assert np.ptp(coarse) > 0.005


def test_a_10_ms_pi_loop_agrees_with_the_1_ms_loop_up_to_the_held_inputs(built_fmus):
    """PI torque loop (bandwidth ~1.7 Hz), 0.01 N.m step: 10 ms vs 1 ms at common times.

    A 10 ms hold of the measurement and of the command delays the loop by about
    5 ms: within 3 % of the step while it rises, 0.3 % once settled (t >= 0.5 s).
    The 2-DOF loop (12 Hz) is not shown here: with the feedback held over 10 ms it
    no longer tracks (it needs Ts-rate feedback; see the previous test).
    """
    fine = _loop(built_fmus, TS, 1, {"structure": 1}, 1000)[9::10]
    coarse = _loop(built_fmus, 10 * TS, 1, {"structure": 1}, 100)
    diff = np.abs(fine - coarse)
    assert diff.max() <= 0.03 * 0.01, diff.max()
    assert diff[50:].max() <= 0.003 * 0.01, diff[50:].max()
    assert diff.max() > 0.0                                 # the holds do change the loop


FMPY_MODELS = ("SeaPlant", "SeaController", "HumanArm", "SignalSource")


@pytest.fixture(scope="module")
def all_fmus(tmp_path_factory):
    from sea_fmu.fmu.build import build_fmus

    session_fmus(tmp_path_factory)  # the three model FMUs: only SignalSource is built here
    return build_fmus(session_fmu_folder(tmp_path_factory), names=FMPY_MODELS)


# inputs and parameters under which each FMU's outputs are not all zero
NON_ZERO = {
    "SeaPlant": ({}, ("omega_d", 1.0), "tau_L"),
    "SeaController": ({}, ("tau_ref", 0.01), "omega_d"),
    "HumanArm": ({}, None, "tau_h"),
    "SignalSource": ({"kind": SOURCE_KINDS.index("sine"), "amplitude": 1.0, "frequency": 2.0},
                     None, "y"),
}


@pytest.mark.parametrize("output_interval", [None, 0.01], ids=["defaults", "0.01 s"])
@pytest.mark.parametrize("model", FMPY_MODELS)
def test_fmpy_simulate_fmu_runs_every_fmu_to_the_stop_time(all_fmus, model, output_interval):
    """``fmpy.simulate_fmu(path)`` as a user calls it: every row, finite, non-zero where driven."""
    import fmpy

    path = str(all_fmus[model])
    md = fmpy.read_model_description(path)
    stop = float(md.defaultExperiment.stopTime)
    kw = {} if output_interval is None else {"output_interval": output_interval}
    plain = fmpy.simulate_fmu(path, **kw)
    assert plain["time"][-1] == pytest.approx(stop)
    params, signal, output = NON_ZERO[model]
    if signal is not None:
        name, value = signal
        kw["input"] = np.array([(0.0, value), (stop, value)],
                               dtype=[("time", float), (name, float)])
    driven = fmpy.simulate_fmu(path, start_values=params, **kw)
    assert driven["time"][-1] == pytest.approx(stop) and len(driven) == len(plain)
    for result in (plain, driven):
        for name in result.dtype.names:
            assert np.all(np.isfinite(result[name])), name
    assert np.abs(driven[output]).max() > 0.0


def test_fmpy_fails_loudly_on_a_last_step_that_is_not_a_multiple_of_Ts(all_fmus, capsys):
    """stop 10.5 ms at 1 ms output: fmpy's last step is 0.5 ms.

    The controller discards it naming h and Ts; fmpy asks fmi2Terminated, which
    is false, retries and gets fmi2Error (doStep in stepFailed): an exception,
    not rows of zeros.
    """
    import fmpy
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException):
        fmpy.simulate_fmu(str(all_fmus["SeaController"]), stop_time=0.0105,
                          output_interval=1e-3)
    captured = capsys.readouterr()
    printed = captured.out + captured.err  # fmpy's logger, or the master's if it was set up first
    assert "not a whole number of samples Ts = 0.001 s" in printed
    assert "0.0005" in printed
