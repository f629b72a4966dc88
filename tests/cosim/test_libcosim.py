"""The SeaPlant + SeaController closed loop in libcosimpy (Open Simulation Platform).

Scenario: load fixed, 2-DOF torque control, tau_ref = 0.033 sin(2 pi 2 t) N.m
(Fig. 9 of the paper), h = Ts = 1 ms, 1 s. libcosim cannot drive a source
signal itself; the controller's ``tau_ref`` is set before every step through
an *override manipulator* (applied at the start of the next step).

Coupling order: libcosim's fixed-step algorithm steps all slaves from ``t`` with
the inputs transferred after the previous step, i.e. a *Jacobi* scheme: the
plant's ``omega_d`` over ``[t, t + h]`` is the controller output of the previous
step (one more sample of delay than this project's Gauss-Seidel master, which
steps the controller first). The reference is therefore an fmpy FMU2Slave loop
doing the same Jacobi exchange.

Tolerance: *bit-identical*, once the fmpy loop uses libcosim's time points.
libcosim keeps time as integer nanoseconds and hands the FMUs
``t_k = k * 1_000_000 / 1e9`` and ``h_k = t_(k+1) - t_k`` as doubles; ``h_k``
differs from 1e-3 in the last bit for most k, and the plant's RK4 substep maps
are made for the ``h`` it gets. With those same doubles every slave sees the
same inputs and does the same arithmetic (measured difference 0.0). Stepping
the fmpy loop with ``t = k * 1e-3, h = 1e-3`` instead differs by ~2e-14
(rounding only; checked against 1e-12 of each signal's range). The
Gauss-Seidel loop is compared too: its extra sample of delay is visible
(~1 % of the amplitude), so the Jacobi match is not vacuous.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

libcosim = pytest.importorskip("libcosimpy")

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from libcosimpy.CosimEnums import CosimExecutionState  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

from sea_fmu.core.interface import variable  # noqa: E402
from sea_fmu.fmu.build import fmu_path  # noqa: E402

pytestmark = pytest.mark.hosts
pytestmark = [pytestmark, pytest.mark.slow]

H = 1e-3
N = 1000
AMP, FREQ = 0.033, 2.0
PLANT_OUT = ("tau_L", "tau_L_meas", "phi_A", "omega_A", "omega_cmd")
RTOL = 1e-12  # of each signal's range: rounding of h only


def vr(model: str, name: str) -> int:
    return variable(model, name)[0]


def tau_ref(k: int) -> float:
    return AMP * math.sin(2 * math.pi * FREQ * k * H)


@pytest.fixture(scope="module")
def paths():
    return {name: fmu_path(name) for name in ("SeaPlant", "SeaController")}


def run_libcosim(paths, plant_params: dict) -> tuple[np.ndarray, np.ndarray]:
    """Plant outputs and controller omega_d after each of the N steps."""
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=round(H * 1e9))  # [ns]
    p = ex.add_local_slave(CosimLocalSlave(str(paths["SeaPlant"]), "plant"))
    c = ex.add_local_slave(CosimLocalSlave(str(paths["SeaController"]), "controller"))
    for name, value in plant_params.items():
        if isinstance(value, int):
            ex.integer_initial_value(p, vr("SeaPlant", name), value)
        else:
            ex.real_initial_value(p, vr("SeaPlant", name), value)
    ex.connect_real_variables(p, vr("SeaPlant", "tau_L_meas"), c,
                              vr("SeaController", "tau_meas"))
    ex.connect_real_variables(p, vr("SeaPlant", "phi_L"), c, vr("SeaController", "phi_L_meas"))
    ex.connect_real_variables(c, vr("SeaController", "omega_d"), p, vr("SeaPlant", "omega_d"))
    override = CosimManipulator.create_override()
    ex.add_manipulator(override)
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    plant_vrs = [vr("SeaPlant", n) for n in PLANT_OUT]
    ref_vr = [vr("SeaController", "tau_ref")]
    ys, ws = np.empty((N, len(PLANT_OUT))), np.empty(N)
    for k in range(N):
        override.slave_real_values(c, ref_vr, [tau_ref(k)])
        assert ex.step(), f"libcosim step {k} failed: {ex.status()}"
        ys[k] = observer.last_real_values(p, plant_vrs)
        ws[k] = observer.last_real_values(c, [vr("SeaController", "omega_d")])[0]
    status = ex.status()
    assert int(status.error_code) == 0, status
    assert status.state in (CosimExecutionState.STOPPED.value, CosimExecutionState.RUNNING.value)
    return ys, ws


class _Fmu:
    def __init__(self, path, tmp, name, params=None):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=tmp),
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.f.instantiate()
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        for n, value in (params or {}).items():
            (self.f.setInteger if isinstance(value, int) else self.f.setReal)(
                [self.vr[n]], [value])
        self.f.exitInitializationMode()

    def get(self, names):
        return self.f.getReal([self.vr[n] for n in names])

    def set(self, **values):
        self.f.setReal([self.vr[n] for n in values], list(values.values()))


def ns_time(k: int) -> float:
    """libcosim's k-th communication point: integer nanoseconds converted to seconds."""
    return k * round(H * 1e9) / 1e9


def run_fmpy(paths, tmp, plant_params: dict, jacobi: bool,
             libcosim_times: bool = True) -> tuple[np.ndarray, np.ndarray]:
    plant = _Fmu(paths["SeaPlant"], str(tmp / "p"), "plant", plant_params)
    ctrl = _Fmu(paths["SeaController"], str(tmp / "c"), "controller")
    ys, ws = np.empty((N, len(PLANT_OUT))), np.empty(N)
    for k in range(N):
        if libcosim_times:
            t, h = ns_time(k), ns_time(k + 1) - ns_time(k)
        else:
            t, h = k * H, H
        tau_meas, phi_L = plant.get(["tau_L_meas", "phi_L"])
        w_prev = ctrl.get(["omega_d"])[0]
        ctrl.set(tau_ref=tau_ref(k), tau_meas=tau_meas, phi_L_meas=phi_L)
        if jacobi:          # both from t with the values exchanged after the last step
            plant.set(omega_d=w_prev)
            ctrl.f.doStep(t, h)
        else:               # Gauss-Seidel: controller first, plant gets the new command
            ctrl.f.doStep(t, h)
            plant.set(omega_d=ctrl.get(["omega_d"])[0])
        plant.f.doStep(t, h)
        ys[k] = plant.get(PLANT_OUT)
        ws[k] = ctrl.get(["omega_d"])[0]
    for fmu in (plant, ctrl):
        fmu.f.terminate()
        fmu.f.freeInstance()
    return ys, ws


@pytest.mark.parametrize("plant_params", [{}, {"noise_variance": 0.01, "seed": 3}],
                         ids=["clean", "fig9-noise"])
def test_libcosim_matches_a_jacobi_fmpy_loop_bit_for_bit(paths, tmp_path, plant_params):
    ys, ws = run_libcosim(paths, plant_params)
    ys_ref, ws_ref = run_fmpy(paths, tmp_path, plant_params, jacobi=True)
    assert np.array_equal(ys, ys_ref), np.abs(ys - ys_ref).max(axis=0)
    assert np.array_equal(ws, ws_ref)
    assert np.abs(ys_ref[:, 0]).max() > 0.02   # the loop tracked the 0.033 N.m sine


def test_libcosim_matches_a_jacobi_loop_at_decimal_times_to_rounding(paths, tmp_path):
    ys, _ = run_libcosim(paths, {})
    ys_ref, _ = run_fmpy(paths, tmp_path, {}, jacobi=True, libcosim_times=False)
    scale = np.abs(ys_ref).max(axis=0)
    assert np.all(np.abs(ys - ys_ref) <= RTOL * scale), np.abs(ys - ys_ref).max(axis=0)


def test_libcosim_is_not_the_gauss_seidel_order(paths, tmp_path):
    ys, _ = run_libcosim(paths, {})
    ys_gs, _ = run_fmpy(paths, tmp_path, {}, jacobi=False)
    diff = np.abs(ys[:, 0] - ys_gs[:, 0]).max()  # measured 4.1e-4 N.m
    assert diff > 3e-3 * AMP  # one sample of extra delay at 2 Hz is visible
    assert diff < 0.5 * AMP   # ...but it is the same, stable loop


def test_libcosim_matches_the_project_master_in_jacobi_order(paths):
    """Same FMUs, step and coupling order (Jacobi) in sea_fmu.cosim.master; the master's
    grid is t0 + n h with h = 1e-3 exactly, libcosim's is integer nanoseconds, so
    the agreement is to rounding (RTOL of each signal's range), not bitwise."""
    master = pytest.importorskip("sea_fmu.cosim.master")
    from sea_fmu.core.sources import Sine

    m = master.Master(
        [master.InstanceConfig("controller", paths["SeaController"]),
         master.InstanceConfig("plant", paths["SeaPlant"])],
        [master.Connection(("controller", "omega_d"), ("plant", "omega_d")),
         master.Connection(("plant", "tau_L_meas"), ("controller", "tau_meas")),
         master.Connection(("plant", "phi_L"), ("controller", "phi_L_meas"))],
        sources={("controller", "tau_ref"): Sine(AMP, FREQ)},
        record=[("plant", n) for n in PLANT_OUT], stop=N * H, step=H, coupling="jacobi")
    data = m.run()
    ref = np.column_stack([data[f"plant.{n}"] for n in PLANT_OUT])[1:]
    ys, _ = run_libcosim(paths, {})
    scale = np.abs(ref).max(axis=0)
    assert np.all(np.abs(ys - ref) <= RTOL * scale), np.abs(ys - ref).max(axis=0)
