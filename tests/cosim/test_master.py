"""The co-simulation master (sea_fmu.cosim.master) on the built-in FMUs and a failing test FMU.

Reference for the closed loop: the independent closed form of the 2-DOF design,
``G1 = (b/b(0)) (d_rho(0)/d_rho)`` (sea_fmu.core.synthesis.design_two_dof().G1, paper
Section III-A), simulated in continuous time by scipy.
"""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from scipy import signal as sps

from sea_fmu.core.sources import Constant, Sine, Step
from sea_fmu.core.synthesis import design_two_dof
from sea_fmu.cosim import fmi
from sea_fmu.cosim.interrupt import Interrupted
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.plan import Connection, InstanceConfig, SimulationError, derive_order

H = 1e-3  # communication step = controller sample time Ts [s]
STEP = 0.01  # [N.m], small enough that omega_d stays below the 50 rad/s saturation


def loop(python_fmus, source, stop, coupling="gauss-seidel", record=None, plant=None, ctrl=None,
         connections=None, **kwargs) -> Master:
    """The load-fixed torque loop of paper Fig. 9 (controller declared first)."""
    conns = connections if connections is not None else [
        Connection(("controller", "omega_d"), ("plant", "omega_d")),
        Connection(("plant", "tau_L_meas"), ("controller", "tau_meas")),
        Connection(("plant", "phi_L"), ("controller", "phi_L_meas")),
    ]
    return Master([InstanceConfig("controller", python_fmus["SeaController"], ctrl or {"mode": 0}),
                   InstanceConfig("plant", python_fmus["SeaPlant"], plant or {"load_mode": 0})],
                  conns, sources={("controller", "tau_ref"): source},
                  record=record if record is not None else [("plant", "tau_L"),
                                                           ("controller", "omega_d")],
                  start=0.0, stop=stop, step=H, coupling=coupling, **kwargs)


def g1_step(t, t_step, height):
    G1 = design_two_dof().G1
    y = np.zeros_like(t)
    on = t >= t_step - 1e-12
    _, y[on] = sps.step((G1.num, G1.den), T=t[on] - t[on][0])
    return height * y


# ----------------------------------------------------------------------------- (a)


def test_step_response_matches_G1_within_half_a_percent(python_fmus):
    data = loop(python_fmus, Step(STEP, start=0.01), 0.4).run()
    t = data["time"]
    err = np.max(np.abs(data["plant.tau_L"] - g1_step(t, 0.01, STEP))) / STEP
    assert err < 0.005, err            # measured 1.7e-4 (Tustin C1/C2 + ZOH at 1 ms)
    assert np.max(np.abs(data["controller.omega_d"])) < 50.0   # linear: never saturated
    assert data["plant.tau_L"][-1] == pytest.approx(STEP, rel=2e-3)


def test_sine_response_matches_G1_within_two_percent_rms(python_fmus):
    f = 2.0
    data = loop(python_fmus, Sine(STEP, f), 1.5).run()
    t = data["time"]
    Hj = design_two_dof().G1(2j * np.pi * f)
    theory = STEP * abs(Hj) * np.sin(2 * np.pi * f * t + np.angle(Hj))
    w = t >= 0.5                        # the slowest closed-loop pole is -28 rad/s
    e = data["plant.tau_L"][w] - theory[w]
    rel = np.sqrt(np.mean(e ** 2)) / np.sqrt(np.mean(theory[w] ** 2))
    assert rel < 0.02, rel              # measured 0.63 %: the ZOH's half-sample delay
    assert rel > 1e-4                   # ...which is real: the comparison is not vacuous


# ----------------------------------------------------------------------------- (b)


@pytest.mark.parametrize("source, stop", [(Step(STEP, start=0.01), 0.3), (Sine(STEP, 2.0), 1.0)],
                         ids=["step", "sine"])
def test_jacobi_and_gauss_seidel_agree_within_one_step_of_delay(python_fmus, source, stop):
    """Jacobi differs from Gauss-Seidel by one communication step of delay.

    Under Gauss-Seidel (controller first) the plant integrates over [t_n, t_n+1]
    the command computed from the measurement at t_n; under Jacobi it integrates
    the command computed at t_n-1. So the Jacobi response is the Gauss-Seidel one
    delayed by one step h, up to the loop's reaction to that extra delay:
    ``max |y_J - y_GS| <= max_n |y_GS[n+1] - y_GS[n]|`` (5 % slack for that
    reaction), and the one-step-shifted responses agree to 0.2 % of the
    amplitude (measured 0.005 %: the feedforward C1 dominates the response).
    """
    gs = loop(python_fmus, source, stop, "gauss-seidel").run()["plant.tau_L"]
    ja = loop(python_fmus, source, stop, "jacobi").run()["plant.tau_L"]
    one_step = np.max(np.abs(np.diff(gs)))
    assert np.max(np.abs(ja - gs)) <= 1.05 * one_step
    assert np.max(np.abs(ja[1:] - gs[:-1])) <= 2e-3 * STEP
    assert np.max(np.abs(ja - gs)) > 0.1 * one_step   # the delay is there


# ----------------------------------------------------------------------------- semantics


def test_recording_rows_times_and_inputs(python_fmus):
    m = loop(python_fmus, Sine(STEP, 2.0), 0.1, record=[
        ("controller", "tau_ref"), ("plant", "omega_d"), ("controller", "omega_d"),
        ("plant", "tau_L"), ("plant", "slack"), ("controller", "Ts")])
    data = m.run()
    assert data.dtype.names == ("time", "controller.tau_ref", "plant.omega_d",
                                "controller.omega_d", "plant.tau_L", "plant.slack",
                                "controller.Ts")
    n = np.arange(101)
    assert np.array_equal(data["time"], 0.0 + n * H)
    # an input row holds the value applied over [t_n, t_n + h): the source at t_n
    np.testing.assert_array_equal(data["controller.tau_ref"], Sine(STEP, 2.0).values(n * H))
    # Gauss-Seidel: the plant's command over [t_n, t_n+1] is the controller output
    # after its step from t_n, i.e. the controller's row at t_n+1
    np.testing.assert_array_equal(data["plant.omega_d"][:-1], data["controller.omega_d"][1:])
    assert np.all(data["plant.slack"] == 0) and np.all(data["controller.Ts"] == H)


def test_jacobi_feeds_the_previous_outputs(python_fmus):
    data = loop(python_fmus, Sine(STEP, 2.0), 0.05, "jacobi",
                record=[("plant", "omega_d"), ("controller", "omega_d")]).run()
    np.testing.assert_array_equal(data["plant.omega_d"], data["controller.omega_d"])


def test_output_interval_records_every_kth_step(python_fmus):
    full = loop(python_fmus, Sine(STEP, 2.0), 0.1).run()
    sparse = loop(python_fmus, Sine(STEP, 2.0), 0.1, output_interval=0.005).run()
    assert sparse.size == 21
    np.testing.assert_array_equal(sparse["time"], full["time"][::5])
    np.testing.assert_array_equal(sparse["plant.tau_L"], full["plant.tau_L"][::5])


def test_connection_factor_offset_and_summed_source(python_fmus):
    conns = [Connection(("controller", "omega_d"), ("plant", "omega_d")),
             Connection(("plant", "tau_L_meas"), ("controller", "tau_meas"), 2.0, 0.001),
             Connection(("plant", "phi_L"), ("controller", "phi_L_meas"))]
    m = Master([InstanceConfig("controller", python_fmus["SeaController"]),
                InstanceConfig("plant", python_fmus["SeaPlant"])], conns,
               sources={("controller", "tau_ref"): Step(STEP, start=0.005),
                        ("controller", "phi_L_meas"): Constant(0.25)},
               record=[("plant", "tau_L_meas"), ("controller", "tau_meas"), ("plant", "phi_L"),
                       ("controller", "phi_L_meas")], stop=0.05, step=H)
    d = m.run()
    np.testing.assert_array_equal(d["controller.tau_meas"], 2.0 * d["plant.tau_L_meas"] + 0.001)
    np.testing.assert_array_equal(d["controller.phi_L_meas"], d["plant.phi_L"] + 0.25)


def test_two_instances_of_one_fmu_are_independent(python_fmus):
    ctrl, plant = python_fmus["SeaController"], python_fmus["SeaPlant"]
    inst = [InstanceConfig("c1", ctrl), InstanceConfig("p1", plant),
            InstanceConfig("c2", ctrl), InstanceConfig("p2", plant)]
    conns = []
    for k in ("1", "2"):
        conns += [Connection(("c" + k, "omega_d"), ("p" + k, "omega_d")),
                  Connection(("p" + k, "tau_L_meas"), ("c" + k, "tau_meas"))]
    m = Master(inst, conns, sources={("c1", "tau_ref"): Step(STEP), ("c2", "tau_ref"): Step(STEP),
                                     ("c2", "phi_L_ref"): Constant(0.0)},
               record=[("p1", "tau_L"), ("p2", "tau_L")], stop=0.05, step=H)
    d = m.run()
    np.testing.assert_array_equal(d["p1.tau_L"], d["p2.tau_L"])
    assert d["p1.tau_L"][-1] > 0.5 * STEP
    assert fmi.extract(plant) == fmi.extract(plant)  # extracted once
    assert fmi.model_info(plant) is fmi.model_info(plant)  # read once


def test_derive_order_breaks_cycles_by_declaration_order():
    c = [Connection(("ctrl", "u"), ("plant", "u")), Connection(("plant", "y"), ("ctrl", "y")),
         Connection(("plant", "y"), ("arm", "y")), Connection(("arm", "f"), ("plant", "f")),
         Connection(("plant", "y"), ("scope", "y"))]
    assert derive_order(["ctrl", "arm", "plant", "scope"], c) == ["ctrl", "arm", "plant", "scope"]
    # the loop is broken at the first declared instance that feeds another one
    assert derive_order(["scope", "plant", "ctrl", "arm"], c) == ["plant", "scope", "ctrl", "arm"]
    assert derive_order(["a", "b"], []) == ["a", "b"]
    # a pure chain is sorted whatever the declaration order
    chain = [Connection(("src", "y"), ("mid", "u")), Connection(("mid", "y"), ("dst", "u"))]
    assert derive_order(["dst", "mid", "src"], chain) == ["src", "mid", "dst"]


def test_the_sampled_controller_steps_first_whatever_the_declaration_order(python_fmus):
    """SeaController's omega_d is a discrete output: loops are broken there."""
    m = Master([InstanceConfig("plant", python_fmus["SeaPlant"]),
                InstanceConfig("controller", python_fmus["SeaController"])],
               [Connection(("controller", "omega_d"), ("plant", "omega_d")),
                Connection(("plant", "tau_L_meas"), ("controller", "tau_meas"))],
               sources={("controller", "tau_ref"): Step(STEP, start=0.01)},
               record=[("plant", "tau_L")], stop=0.1, step=H)
    assert m.order == ["controller", "plant"]
    ref = loop(python_fmus, Step(STEP, start=0.01), 0.1).run()
    assert np.array_equal(m.run()["plant.tau_L"], ref["plant.tau_L"])


def test_explicit_order_is_used(python_fmus):
    m = loop(python_fmus, Constant(0.0), 0.01, order=["plant", "controller"])
    assert m.order == ["plant", "controller"]
    m.run()


@pytest.mark.parametrize("kwargs, match", [
    ({"stop": 0.0105}, "whole number of steps"),
    ({"stop": -1.0}, "must be greater than start"),
    ({"output_interval": 0.0015}, "whole multiple"),
    ({"stop": 1e-9}, "at least one step"),
    ({"stop": 500.0006}, "whole number of steps"),
    ({"stop": 1e9, "step": 1e-6}, "MAX_STEPS"),
    ({"output_interval": 1e300}, "must not exceed stop - start"),
    ({"coupling": "newton"}, "coupling"),
    ({"order": ["plant"]}, "every instance"),
])
def test_bad_master_settings(python_fmus, kwargs, match):
    """Refused in the constructor, before any FMU is loaded (the grid: limits.time_grid)."""
    args = {"stop": 0.01, **kwargs}
    stop = args.pop("stop")
    if "step" in args:
        step = args.pop("step")
        with pytest.raises(SimulationError, match=match):
            Master([InstanceConfig("plant", python_fmus["SeaPlant"])], stop=stop, step=step, **args)
        return
    with pytest.raises(SimulationError, match=match):
        loop(python_fmus, Constant(0.0), stop, **args)


def test_duplicate_instance_names_and_unknown_instances(python_fmus):
    with pytest.raises(SimulationError, match="unique"):
        plant = python_fmus["SeaPlant"]
        Master([InstanceConfig("a", plant), InstanceConfig("a", plant)])
    with pytest.raises(SimulationError, match="unknown instance 'b'"):
        Master([InstanceConfig("a", python_fmus["SeaPlant"])], record=[("b", "x")])


# ----------------------------------------------------------------------------- errors


def _all_freed(m: Master) -> bool:
    return all(i.fmu is None and not i.instantiated for i in m.instances)


def test_bad_parameter_fails_at_initialisation_naming_instance_and_variable(python_fmus):
    m = loop(python_fmus, Constant(0.0), 0.05, plant={"load_mode": 0, "K_s": -1.0})
    with pytest.raises(SimulationError) as exc:
        m.run()
    e = exc.value
    assert (e.instance, e.variable, e.time) == ("plant", "K_s", 0.0)
    assert "must be > 0" in str(e) and "t = 0 s" in str(e)
    assert _all_freed(m)


def test_wrong_step_for_the_controller_is_an_error_naming_it(python_fmus):
    m = loop(python_fmus, Constant(0.0), 0.05, ctrl={"mode": 0, "Ts": 2e-3})
    with pytest.raises(SimulationError) as exc:
        m.run()
    assert exc.value.instance == "controller"
    assert exc.value.time == 0.0
    assert "Discard" in str(exc.value) and "Ts" in str(exc.value)
    assert _all_freed(m)


def test_nan_output_is_an_error_naming_instance_variable_and_time(python_fmus, nan_fmu):
    m = Master([InstanceConfig("controller", python_fmus["SeaController"]),
                InstanceConfig("bad", nan_fmu, {"t_nan": 0.02}),
                InstanceConfig("plant", python_fmus["SeaPlant"])],
               [Connection(("controller", "omega_d"), ("bad", "u")),
                Connection(("bad", "y"), ("plant", "omega_d")),
                Connection(("plant", "tau_L_meas"), ("controller", "tau_meas"))],
               sources={("controller", "tau_ref"): Step(STEP)}, stop=0.1, step=H)
    with pytest.raises(SimulationError) as exc:
        m.run()
    e = exc.value
    assert (e.instance, e.variable) == ("bad", "y")
    assert e.time == pytest.approx(0.02)
    assert "nan" in str(e)
    assert _all_freed(m)


def test_recorded_nan_is_caught_at_the_recording_step(python_fmus, nan_fmu):
    m = Master([InstanceConfig("bad", nan_fmu, {"t_nan": 0.03})], record=[("bad", "y")],
               stop=0.1, step=H, output_interval=0.01)
    with pytest.raises(SimulationError) as exc:
        m.run()
    assert (exc.value.instance, exc.value.variable) == ("bad", "y")
    assert exc.value.time == pytest.approx(0.03)


def test_keyboard_interrupt_frees_every_instance(python_fmus):
    m = loop(python_fmus, Constant(0.0), 0.5)

    def progress(_):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        m.run(progress=progress, progress_every=10)
    assert _all_freed(m)


@pytest.mark.parametrize("signum, count, at_call", [
    (signal.SIGINT, 1, 2), (signal.SIGTERM, 1, 2), (signal.SIGINT, 3, 2),
    (signal.SIGTERM, 1, -1),  # after the last step: still raised, not lost
], ids=["sigint", "sigterm", "three-sigints", "sigterm-after-the-last-step"])
def test_signals_are_deferred_to_the_end_of_the_step(python_fmus, signum, count, at_call):
    """SIGINT or SIGTERM (however many) during a run stops it cleanly after the current
    step with Interrupted(signum), never inside an FMU; the handlers are restored."""
    m = loop(python_fmus, Constant(0.0), 0.1)
    calls = []

    def progress(k):
        calls.append(k)
        last = sum(calls) == m.n_steps
        if len(calls) == at_call or (at_call == -1 and last):
            for _ in range(count):
                signal.raise_signal(signum)

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(Interrupted) as info:
        m.run(progress=progress, progress_every=10)
    assert info.value.signum == signum
    assert isinstance(info.value, KeyboardInterrupt)
    assert _all_freed(m)
    assert {s: signal.getsignal(s) for s in before} == before
    assert not any(lab in ("Error", "Fatal") for (_, lab, _, _) in m.log)
    if at_call > 0:
        assert sum(calls) == 10 * at_call  # stopped at the end of the step it arrived in


def test_rerun_is_bit_identical_with_sensor_noise(python_fmus):
    a = loop(python_fmus, Sine(0.033, 2.0), 0.2, plant={"load_mode": 0, "noise_variance": 0.01,
                                                  "seed": 3}).run()
    b = loop(python_fmus, Sine(0.033, 2.0), 0.2, plant={"load_mode": 0, "noise_variance": 0.01,
                                                  "seed": 3}).run()
    assert a.tobytes() == b.tobytes()
    assert not math.isclose(float(np.std(np.diff(a["plant.tau_L"]))), 0.0)
