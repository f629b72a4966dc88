"""Rendered impedance, compensators and passivity (sea_fmu.core.impedance)."""

import numpy as np
import pytest

from sea_fmu.core.errors import ParameterError
from sea_fmu.core.impedance import (
    CompensatorKind,
    compensator,
    largest_passive_stiffness,
    passivity,
    rendered_impedance,
    rendered_stiffness,
)
from sea_fmu.core.synthesis import design_pi, design_two_dof

TWO = design_two_dof()
KS = TWO.sea.K_s
W2 = 2 * np.pi * 2.0  # the paper's 2 Hz handle motion


@pytest.mark.parametrize("ratio", [0.2, 0.6, 1.0, 1.4])
def test_paper_compensator_is_eq8(ratio):
    # eq. (8): tau_L = G1 tau_d + (1 - G1) G2 phi_L with tau_d = -I_d phi_L
    I_d = ratio * KS
    s = 1j * np.logspace(-1, 3, 30)
    Z = rendered_impedance(TWO, I_d, compensator(TWO, CompensatorKind.PAPER))(s)
    np.testing.assert_allclose(Z, I_d * TWO.G1(s) - (1 - TWO.G1(s)) * TWO.G2(s), rtol=1e-10)


@pytest.mark.parametrize("design", [TWO, design_pi()], ids=["2-dof", "pi"])
@pytest.mark.parametrize("ratio", [0.2, 1.4])
def test_inverse_compensator_identity(design, ratio):
    # Z = I_d (G1 + LP (1 - G1)) - (1 - LP) G2 with LP = 1/(s/wc + 1)^2
    I_d, fc = ratio * KS, 100.0
    C = compensator(design, CompensatorKind.INVERSE, I_d, fc)
    s = 1j * np.logspace(-1, 3, 30)
    LP = 1.0 / (s / (2 * np.pi * fc) + 1.0) ** 2
    G1, G2 = design.G1(s), design.G2(s)
    np.testing.assert_allclose(rendered_impedance(design, I_d, C)(s),
                               I_d * (G1 + LP * (1 - G1)) - (1 - LP) * G2, rtol=1e-8)


def test_inverse_compensator_beats_the_paper_at_2hz():
    # across 0.2..1.4 K_s the inverse compensator's worst stiffness error is smaller
    errs = {}
    for kind in CompensatorKind:
        errs[kind] = max(abs(rendered_stiffness(TWO, r * KS, compensator(TWO, kind, r * KS),
                                                2.0) / (r * KS) - 1) for r in (0.2, 0.6, 1.0, 1.4))
    assert errs[CompensatorKind.INVERSE] < errs[CompensatorKind.PAPER]


def test_without_compensator_the_spring_is_felt():
    # with C_L = 0 the load sees I_d G1 - G2, and -G2(j w) ~ K_s K_iv/(K_s + K_iv) at 2 Hz
    # because the 2-DOF feedback C2 is weak (loop crossover near 0.05 rad/s)
    k = rendered_stiffness(TWO, 0.2 * KS, None, 2.0)
    assert k == pytest.approx(np.real(0.2 * KS * TWO.G1(1j * W2) - TWO.G2(1j * W2)))
    assert k > KS


def test_rendered_stiffness_is_least_squares_slope():
    # the LS slope of tau_h = Re(Z A e^{jwt}) on phi = A sin(wt) is Re Z
    I_d = 0.6 * KS
    Z = rendered_impedance(TWO, I_d, TWO.G2)(1j * W2)
    t = np.linspace(0, 1.0, 20001)[:-1]
    phi = 0.3 * np.sin(W2 * t)
    tau_h = np.real(Z * 0.3 * np.exp(1j * (W2 * t - np.pi / 2)))
    slope = np.polyfit(phi, tau_h, 1)[0]
    assert slope == pytest.approx(rendered_stiffness(TWO, I_d, TWO.G2, 2.0), rel=1e-6)


def test_passivity_sign_is_energy_flow():
    # work done by the human over one cycle, W = pi A^2 Im Z: negative where "active"
    I_d = 1.4 * KS
    C = compensator(TWO, CompensatorKind.INVERSE, I_d)
    p = passivity(TWO, I_d, C)
    assert not p.passive
    w = p.w_min_damping
    Z = rendered_impedance(TWO, I_d, C)(1j * w)
    t = np.linspace(0, 2 * np.pi / w, 200001)
    dphi = w * np.cos(w * t)  # phi = sin(w t)
    tau_h = np.real(Z * np.exp(1j * (w * t - np.pi / 2)))
    work = np.trapezoid(tau_h * dphi, t)
    assert work == pytest.approx(np.pi * Z.imag, rel=1e-4)
    assert work < 0
    assert p.min_damping == pytest.approx(Z.imag / w)


def test_largest_passive_stiffness_is_a_boundary():
    C = lambda I_d: compensator(TWO, CompensatorKind.INVERSE, I_d)  # noqa: E731
    grid_max = 2 * KS
    best = largest_passive_stiffness(TWO, C, grid_max, n=41)
    assert 0 < best < grid_max
    step = grid_max / 40
    assert passivity(TWO, best, C(best)).passive
    assert not passivity(TWO, best + step, C(best + step)).passive
    # without a compensator the spring's own -G2 makes any I_d > 0 active
    assert largest_passive_stiffness(TWO, None, grid_max, n=41) == 0.0


def test_bad_cutoff_names_the_field():
    with pytest.raises(ParameterError, match="compensator_cutoff_hz"):
        compensator(TWO, CompensatorKind.INVERSE, 0.01, cutoff_hz=-5)
