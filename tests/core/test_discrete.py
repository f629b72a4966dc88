"""Discretised controller blocks against their continuous designs."""

import warnings

import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim

from sea_fmu.core.controller import ControllerConfig, Mode, SeaControllerModel
from sea_fmu.core.discrete import (
    DiscreteBlock,
    DiscreteTorqueController,
    Method,
    discretise,
    realise,
)
from sea_fmu.core.errors import DesignError, ParameterError
from sea_fmu.core.synthesis import design_pi, design_two_dof

TWO, PI = design_two_dof(), design_pi()
BLOCKS = {"C1": TWO.C1, "C2": TWO.C2, "CL": TWO.CL, "PI": PI.C1}
TS = 1e-3


def discrete_response(H, Ts, method, w):
    A, B, C, D = discretise([H.num], H.den, Ts, method)
    z = np.exp(1j * w * Ts)
    return np.array([(C @ np.linalg.solve(zi * np.eye(A.shape[0]) - A, B) + D)[0, 0]
                     for zi in z])


@pytest.mark.parametrize("name", BLOCKS)
@pytest.mark.parametrize("method, rtol", [(Method.TUSTIN, 0.01), (Method.ZOH, 0.02)])
def test_discrete_matches_continuous_below_nyquist(name, method, rtol):
    # below a tenth of the Nyquist band (w < 0.1 pi/Ts) Tustin's warping error is
    # ~(w Ts/2)^2/3 < 0.1 %; ZOH passes the direct feedthrough D = H(inf) at once
    # and delays the strictly proper rest by half a sample (to second order in w Ts)
    H = BLOCKS[name]
    w = np.logspace(-1, np.log10(0.1 * np.pi / TS), 40)
    hc = H(1j * w)
    if method is Method.ZOH:
        d_inf = H.num[0] / H.den[0] if H.num.size == H.den.size else 0.0
        hc = d_inf + (hc - d_inf) * np.exp(-0.5j * w * TS)
    hd = discrete_response(H, TS, method, w)
    err = np.abs(hd - hc) / np.maximum(np.abs(hc), 1e-3 * np.max(np.abs(hc)))
    assert err.max() < rtol


def test_realisation_is_exact():
    w = np.logspace(-1, 3, 20)
    for H in BLOCKS.values():
        A, B, C, D = realise([H.num], H.den)
        resp = [(C @ np.linalg.solve(1j * x * np.eye(A.shape[0]) - A, B) + D)[0, 0] for x in w]
        np.testing.assert_allclose(resp, H(1j * w), rtol=1e-9)


def test_improper_block_rejected():
    with pytest.raises(DesignError, match="improper"):
        realise([np.array([1.0, 0.0, 0.0])], np.array([1.0, 1.0]))


@pytest.mark.parametrize("design", [TWO, PI], ids=["2-dof", "pi"])
def test_unsaturated_controller_equals_tustin_c1_minus_c2(design):
    # independent: scipy's bilinear discretisation of C1 and C2 separately
    n = 3000
    t = np.arange(n) * TS
    rng = np.random.default_rng(1)
    r = 0.01 * np.sin(2 * np.pi * 2 * t)
    y = 0.002 * rng.standard_normal(n)
    ref = []
    for H, u in ((design.C1, r), (design.C2, y)):
        num, den, _ = cont2discrete((H.num, H.den), TS, method="bilinear")[:3]
        ref.append(dlsim((num.ravel(), den, TS), u)[1].ravel())
    expected = ref[0] - ref[1]
    ctrl = DiscreteTorqueController(design, TS, omega_max=1e9)
    got = np.array([ctrl.step(ri, yi).omega_d for ri, yi in zip(r, y)])
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))


@pytest.mark.parametrize("design", [TWO, PI], ids=["2-dof", "pi"])
def test_saturation_and_anti_windup(design):
    ctrl = DiscreteTorqueController(design, TS, omega_max=50.0)
    # a torque error the loop cannot remove: the measured torque stays at 0
    out = [ctrl.step(0.5 if k < 2000 else 0.0, 0.0) for k in range(3000)]
    cmd = np.array([o.omega_d for o in out])
    assert np.max(np.abs(cmd)) <= 50.0
    assert np.any(cmd == 50.0)
    # leaving saturation: the command comes off the limit within 0.1 s of the reference drop
    assert np.all(np.abs(cmd[2100:]) < 50.0)
    if design is PI:
        # counterfactual: the same PI with its output merely clamped winds up its integral
        # to Ki * 0.5 N.m * 2 s = 111 rad/s and then stays at the limit: the recovery
        # check above is one that a controller without anti-windup fails
        Kp, Ki = design.q
        integral, naive = 0.0, []
        for k in range(3000):
            e = 0.5 if k < 2000 else 0.0
            naive.append(min(max(Kp * e + integral, -50.0), 50.0))
            integral += Ki * e * TS
        assert np.all(np.array(naive[2100:]) == 50.0)


def test_discrete_block_step_and_reset():
    blk = DiscreteBlock(TWO.C2, TS)
    y0 = [blk.step(1.0) for _ in range(5)]
    blk.reset()
    assert [blk.step(1.0) for _ in range(5)] == y0


def test_controller_impedance_and_compensator():
    cfg = ControllerConfig(mode=Mode.IMPEDANCE, I_d=0.02, compensator=False)
    m = SeaControllerModel(cfg)
    m.step(0.0, 0.0, 0.0, 0.1)
    assert m.tau_d == pytest.approx(-0.002)
    state = m.get_state()
    a = [m.step(0.0, 0.0, 0.001 * k, 0.1) for k in range(20)]
    m.set_state(state)
    b = [m.step(0.0, 0.0, 0.001 * k, 0.1) for k in range(20)]
    assert a == b


@pytest.mark.parametrize("kwargs, field", [
    ({"mode": 3}, "mode"),
    ({"structure": 7}, "structure"),
    ({"Ts": 0.0}, "Ts"),
    ({"I_d": -1.0}, "I_d"),
    ({"method": "euler"}, "method"),
])
def test_controller_config_errors(kwargs, field):
    with pytest.raises(ParameterError, match=field):
        ControllerConfig(**kwargs)


@pytest.mark.parametrize("name", ["tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas"])
def test_nan_input_names_the_input(name):
    m = SeaControllerModel()
    args = {"tau_ref": 0.0, "phi_L_ref": 0.0, "tau_meas": 0.0, "phi_L_meas": 0.0, name: np.nan}
    with pytest.raises(ParameterError, match=name):
        m.step(**args)


def test_config_from_fmu_parameter_values():
    # the one mapping from SeaController FMU parameters to the core configuration
    cfg = ControllerConfig.from_values({"structure": 1, "Kp": 150.0, "rho": 0.001, "K_s": 0.06,
                                        "method": 1, "compensator": 0, "tau_ref": 0.3})
    assert cfg.structure == 1 and cfg.gains.Kp == 150.0 and cfg.weights.rho == 0.001
    assert cfg.sea.K_s == 0.06 and cfg.method == Method.ZOH and cfg.compensator is False
    assert ControllerConfig.from_values({}) == ControllerConfig()


@pytest.mark.parametrize("values, field", [({"method": 7}, "method"), ({"method": True}, "method"),
                                           ({"rho": -1.0}, "rho"), ({"K_iv": 0.0}, "K_iv")])
def test_config_from_bad_values_names_the_field(values, field):
    with pytest.raises(ParameterError, match=field):
        ControllerConfig.from_values(values)


def _delayed_design(order):
    from dataclasses import replace

    from sea_fmu.core.params import SeaParams

    return design_two_dof(replace(SeaParams(), T_d=0.005), pade_order=order)


@pytest.mark.parametrize("method, scipy_name", [(Method.TUSTIN, "bilinear"),
                                                (Method.ZOH, "zoh")])
def test_to_discrete_is_scipys_cont2discrete_to_the_last_bit(method, scipy_name):
    """sea_fmu's own sampling (no scipy.signal import) does the operations of
    scipy.signal.cont2discrete: bit-identical blocks, one process, one machine. The
    blocks of the Fig. 9 designs, of a delayed plant (Pade order 4, the ill-conditioned
    case) and of random systems with several inputs and outputs."""
    from sea_fmu.core.discrete import to_discrete

    systems = []
    for d in (TWO, PI, _delayed_design(4)):
        for H in (d.C1, d.C2, d.CL):
            if H is not None and np.size(H.den) > 1:
                systems.append(realise([H.num], H.den))
    rng = np.random.default_rng(7)
    for n, m, p in [(1, 1, 1), (4, 2, 3), (7, 3, 2)]:
        systems.append((rng.normal(size=(n, n)) * 50, rng.normal(size=(n, m)),
                        rng.normal(size=(p, n)), rng.normal(size=(p, m))))
    assert len(systems) >= 8
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for A, B, C, D in systems:
            ours = to_discrete(A, B, C, D, TS, method)
            theirs = cont2discrete((A, B, C, D), TS, method=scipy_name)[:4]
            for a, b in zip(ours, theirs):
                np.testing.assert_array_equal(a, b)
