"""Bandwidth, margins and noise figures of the designs."""

import numpy as np
import pytest

from sea_fmu.analysis.loop import (
    bandwidth,
    control_effort,
    margins,
    noise_gains,
    sampled_loop,
    summarise,
    trade_off,
)
from sea_fmu.core.model import Rational
from sea_fmu.core.synthesis import design_pi, design_two_dof


def test_first_order_bandwidth():
    # 1/(s/10 + 1): -3 dB at 10 rad/s, phase -45 deg (closed form)
    w, ph = bandwidth(Rational(np.array([1.0]), np.array([0.1, 1.0])))
    assert w == pytest.approx(10.0, rel=1e-9)
    assert ph == pytest.approx(-45.0, abs=1e-6)


def test_two_dof_bandwidth():
    # docs/user_guide.md: -3 dB bandwidth of G1 12.2 Hz, phase -85 deg there (model, not the
    # paper's hardware estimate of 17 Hz / 130 deg)
    w, ph = bandwidth(design_two_dof().G1)
    assert w / (2 * np.pi) == pytest.approx(12.2, abs=0.05)
    assert ph == pytest.approx(-85.0, abs=1.0)


def test_pi_bandwidth():
    # the model: the PI loop on the same P(s) has a -3 dB bandwidth near 1.7 Hz
    w, _ = bandwidth(design_pi().G1)
    assert w / (2 * np.pi) == pytest.approx(1.7, abs=0.1)


@pytest.mark.parametrize("design", [design_two_dof(), design_pi()], ids=["2-dof", "pi"])
def test_margins_consistent_with_frequency_response(design):
    m = margins(design)
    L = lambda w: design.plant(1j * w) * design.C2(1j * w)  # noqa: E731
    assert abs(L(m.w_gain_crossover)) == pytest.approx(1.0, rel=1e-6)
    if np.isfinite(m.gain_margin_db):
        assert np.angle(L(m.w_phase_crossover), deg=True) == pytest.approx(180.0, abs=0.5) or \
            np.angle(L(m.w_phase_crossover), deg=True) == pytest.approx(-180.0, abs=0.5)
    assert m.Ms >= 1.0 - 1e-9


def test_noise_gain_against_lyapunov_and_parseval():
    # independent routes to the stationary variance: scipy's discrete Lyapunov solver,
    # and Parseval (integral of |H(e^jw)|^2 over the band) as f_min -> 0
    import scipy.linalg

    d = design_two_dof()
    A, B, C, D = sampled_loop(d, 1e-3)
    b = B[:, 1:2]
    W = scipy.linalg.solve_discrete_lyapunov(A, b @ b.T)
    expected = np.sqrt(np.diag(C @ W @ C.T) + D[:, 1] ** 2)
    g = noise_gains(d, 1e-3)
    assert (g.torque, g.command) == pytest.approx(tuple(expected), rel=1e-6)
    # the command's noise is broadband: a 0.5 Hz high-pass of the variance hardly changes it,
    # the torque's sits at the slow pole near 0.007 Hz and mostly disappears
    hp = noise_gains(d, 1e-3, f_min=0.5)
    assert hp.command == pytest.approx(g.command, rel=0.02)
    assert hp.torque < 0.5 * g.torque


def test_noise_gain_of_command_matches_simulation():
    # the command's noise path is dominated by fast modes: 20 s of simulation suffice
    d = design_two_dof()
    A, B, C, D = sampled_loop(d, 1e-3)
    n = np.random.default_rng(0).standard_normal(20_000)
    x = np.zeros(A.shape[0])
    u = np.empty(n.size)
    for i, ni in enumerate(n):
        u[i] = C[1] @ x + D[1, 1] * ni
        x = A @ x + B[:, 1] * ni
    assert np.std(u[500:]) == pytest.approx(noise_gains(d, 1e-3).command, rel=0.03)


def test_two_dof_rejects_noise_better_than_pi():
    two, pi = summarise(design_two_dof()), summarise(design_pi())
    assert two.noise.command < pi.noise.command
    assert two.bandwidth_hz > pi.bandwidth_hz


def test_effort_high_frequency_gain():
    # C1/(1+P C2) = G1/P -> d_rho(0)/(b(0) rho) at high frequency (~2000 for Table 1)
    d = design_two_dof()
    expected = d.spectral["d_rho"][-1] / (d.plant.num[-1] * 0.0005)
    assert control_effort(d) == pytest.approx(expected, rel=0.01)
    assert 1900 < control_effort(d) < 2100


def test_trade_off_grid():
    t = trade_off(np.array([2e-4, 5e-4, 2e-3])[:, None], 1.0, np.array([0.5, 1.0, 2.0])[None, :])
    assert t.bandwidth_hz.shape == (3, 3)
    # tracking depends on rho only (G1 = b d_rho(0)/(b(0) d_rho))
    np.testing.assert_allclose(t.bandwidth_hz, t.bandwidth_hz[:, :1].repeat(3, axis=1))
    assert np.all(np.diff(t.bandwidth_hz[:, 0]) < 0)  # more effort weight: slower
    assert np.all(np.diff(t.effort[:, 0]) < 0)
