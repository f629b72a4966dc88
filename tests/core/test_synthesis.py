"""The H2 2-DOF synthesis against the paper and against independent closed forms."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sea_fmu.core.errors import DesignError
from sea_fmu.core.params import DesignWeights, PIGains, SeaParams
from sea_fmu.core.synthesis import (
    design_pi,
    design_two_dof,
    h2_two_dof,
    mirror,
    solve_diophantine,
    spectral_factor,
)

PAPER = design_two_dof()

# The paper's printed C1 and C2 (Section IV-A), 3 significant digits.
PAPER_PRINT = [
    ("C1 num", PAPER.C1.num, [6.90e-4, 0.0517, 1.40, 0.0651]),
    ("C1 den", PAPER.C1.den, [3.45e-7, 5.07e-5, 0.00346, 0.0651]),
    ("C2 num", PAPER.C2.num, [3.22e-5, 0.00241, 0.0651]),
    ("C2 den", PAPER.C2.den, [3.45e-7, 5.07e-5, 0.00346, 0.0651]),
]


@pytest.mark.parametrize("label, ours, printed", PAPER_PRINT, ids=[p[0] for p in PAPER_PRINT])
def test_paper_coefficients_within_1_percent(label, ours, printed):
    np.testing.assert_allclose(ours, printed, rtol=1e-2)


# reference numbers, computed independently from Table 1 of the paper
VERIFIED = [
    ("d_rho", PAPER.spectral["d_rho"], [3.450e-7, 5.0730e-5, 3.4620e-3, 0.065122]),
    ("d_lk", PAPER.spectral["d_lk"], [6.900e-4, 0.051632, 1.39631, 0.065122]),
    ("p", PAPER.p, [3.450e-7, 5.0746e-5, 3.46437e-3, 0.065181]),
    ("q", PAPER.q, [3.22465e-5, 2.41153e-3, 0.065122]),
]


@pytest.mark.parametrize("label, ours, ref", VERIFIED, ids=[v[0] for v in VERIFIED])
def test_verified_polynomials(label, ours, ref):
    np.testing.assert_allclose(ours, ref, rtol=2e-4)


def test_spectral_factors_solve_their_equations():
    w = DesignWeights()
    a, b = PAPER.plant.den, PAPER.plant.num
    for d, (x, y) in ((PAPER.spectral["d_rho"], (w.rho, 1.0)),
                      (PAPER.spectral["d_lk"], (w.k, w.lam))):
        lhs = x**2 * np.polymul(mirror(a), a)
        lhs = np.polyadd(lhs, y**2 * np.polymul(mirror(b), b))
        np.testing.assert_allclose(np.polymul(mirror(d), d), lhs, rtol=1e-9,
                                   atol=1e-12 * np.max(np.abs(lhs)))
        assert np.all(np.roots(d).real < 0)


def test_diophantine_identity():
    # a p + b q = d_rho d_lk (step 4)
    a, b = PAPER.plant.den, PAPER.plant.num
    lhs = np.polyadd(np.polymul(a, PAPER.p), np.polymul(b, PAPER.q))
    rhs = np.polymul(PAPER.spectral["d_rho"], PAPER.spectral["d_lk"])
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-12 * np.max(np.abs(rhs)))


def test_c2_strictly_proper_type0_plant_order():
    assert PAPER.p.size - 1 == PAPER.plant.den.size - 1  # plant order
    assert PAPER.q.size < PAPER.p.size                   # strictly proper
    assert PAPER.p[-1] != 0                              # type 0: no integrator


def test_g1_closed_form():
    # independent closed form G1 = b d_rho(0) / (b(0) d_rho), the paper's Section III-A
    b, d = PAPER.plant.num, PAPER.spectral["d_rho"]
    w = np.logspace(-2, 4, 50)
    s = 1j * w
    closed = np.polyval(b, s) * d[-1] / (b[-1] * np.polyval(d, s))
    P, C1, C2 = PAPER.plant(s), PAPER.C1(s), PAPER.C2(s)
    np.testing.assert_allclose(P * C1 / (1 + P * C2), closed, rtol=1e-9)
    np.testing.assert_allclose(PAPER.G1(s), closed, rtol=1e-12)


def test_g2_is_load_path_with_loop_closed():
    w = np.logspace(-2, 4, 50)
    s = 1j * w
    G = PAPER.load(s)
    np.testing.assert_allclose(PAPER.G2(s), G / (1 + PAPER.plant(s) * PAPER.C2(s)), rtol=1e-8)
    assert PAPER.G2.den.size == 7  # G's denominator cancelled into a: order 6, not 8


def test_pi_baseline():
    pi = design_pi()
    np.testing.assert_allclose(pi.C1.num, [204.0, 111.0])
    np.testing.assert_allclose(pi.C1.den, [1.0, 0.0])
    assert pi.is_internally_stable()


def test_pi_unstable_gains_are_rejected():
    with pytest.raises(DesignError, match="unstable"):
        design_pi(gains=PIGains(Kp=1e5, Ki=1e7))


@pytest.mark.parametrize("a, b, match", [
    ([1.0, 1.0, 0.0], [1.0, 1.0], "not coprime"),        # common root -1
    ([1.0, 3.0, 2.0, 0.0], [1.0, 2.0], "not coprime"),   # common root -2
    ([1.0, 1.0, 0.0], [1.0, 0.0], "P\\(0\\) != 0"),     # b(0) = 0
])
def test_design_preconditions(a, b, match):
    with pytest.raises(DesignError, match=match):
        h2_two_dof(np.array(a), np.array(b), DesignWeights())


@pytest.mark.parametrize("poly, match", [
    ([-1.0, 0.0, 0.0], "imaginary axis"),         # -s^2 = (-s)(s): root at 0
    ([1.0, 0.0, 1.0], "wrong sign"),              # 1 - w^2 < 0 on the axis: no factor
    ([1.0, 0.0, 2.0, 0.0, 1.0], "imaginary axis"),  # (s^2 + 1)^2
    ([1.0, 1.0, 1.0], "odd powers"),
    ([1.0, 0.0, 0.0, 1.0], "odd"),
])
def test_spectral_factor_errors(poly, match):
    with pytest.raises(DesignError, match=match):
        spectral_factor(np.array(poly))


def test_spectral_factor_simple():
    # -s^2 + 1 = (1 - s)(1 + s): stable factor s + 1
    np.testing.assert_allclose(spectral_factor(np.array([-1.0, 0.0, 1.0])), [1.0, 1.0])


def test_diophantine_rejects_improper_plant():
    with pytest.raises(DesignError, match="strictly proper"):
        solve_diophantine(np.array([1.0, 1.0]), np.array([1.0, 2.0]), np.array([1.0, 2.0, 1.0]))


plausible = st.fixed_dictionaries({
    "J_A": st.floats(1e-4, 5e-3),
    "b_f": st.floats(0.0, 0.05),
    "K_s": st.floats(0.01, 1.0),
    "K_pv": st.floats(0.005, 0.5),
    "K_iv": st.floats(0.1, 10.0),
})
weights = st.fixed_dictionaries({
    "rho": st.floats(1e-4, 1e-1),
    "lam": st.floats(0.1, 10.0),
    "k": st.floats(0.1, 10.0),
})


@settings(max_examples=60, deadline=None)
@given(plausible, weights)
def test_random_designs_stable_and_youla(params, w):
    d = design_two_dof(SeaParams(**params), DesignWeights(**w))
    assert d.is_internally_stable()
    # Youla: M X + N Y = 1 with M = a/d_rho, N = b/d_rho, X = p/d_lk, Y = q/d_lk
    s = 1j * np.logspace(-2, 3, 25)
    f, h = d.spectral["d_rho"], d.spectral["d_lk"]
    M = np.polyval(d.plant.den, s) / np.polyval(f, s)
    N = np.polyval(d.plant.num, s) / np.polyval(f, s)
    X = np.polyval(d.p, s) / np.polyval(h, s)
    Y = np.polyval(d.q, s) / np.polyval(h, s)
    np.testing.assert_allclose(M * X + N * Y, 1.0, rtol=1e-6, atol=1e-6)
    # tracking depends on rho only: G1(0) = 1
    assert abs(d.G1(0.0) - 1.0) < 1e-9
