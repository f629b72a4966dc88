"""The designs for a plant with an input delay, against python-control.

Independent references: ``control.pade`` for the approximant, and the closed loops
built by ``control.feedback`` from the same ``P Pade(T_d)`` and the designs' blocks.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.core.discrete import DiscreteBlock
from sea_fmu.core.errors import DesignError, ParameterError
from sea_fmu.core.model import plant_polynomials
from sea_fmu.core.params import T_D_MAX, DesignWeights, SeaParams
from sea_fmu.core.synthesis import (
    PADE_ORDER,
    PADE_ORDER_MAX,
    PADE_PHASE_TOL_DEG,
    Structure,
    bandwidth,
    delay_cost,
    design,
    design_two_dof,
    h2_two_dof,
    mirror,
    pade,
    pade_phase_error_deg,
    phase_deg,
)

W = 2 * np.pi * np.logspace(-1, 3, 400)  # 0.1 Hz to 1 kHz [rad/s]


def freq(sys, w=W) -> np.ndarray:
    return np.asarray(sys(1j * w)).reshape(-1)


def delayed_tf(T_d: float, order: int):
    """P(s) e^{-s T_d} with python-control's own Pade approximant."""
    P = plant_polynomials(SeaParams())
    num, den = control.pade(T_d, order)
    return control.tf(P.num, P.den) * control.tf(num, den)


CASES = [(T_d, order, structure)
         for T_d in (0.5e-3, 1.5e-3, 3e-3, 10e-3)
         for order in (1, 2, 3)
         for structure in (Structure.TWO_DOF, Structure.PI)
         if not (T_d == 10e-3 and order == 1)]  # refused: see test_too_low_an_order...


@pytest.mark.parametrize("T_d, order", [(1e-3, 1), (1.5e-3, 2), (3e-3, 3), (T_D_MAX, 4)])
def test_pade_is_python_controls(T_d, order):
    ours = pade(T_d, order)
    num, den = control.pade(T_d, order)
    scale = den[-1]
    np.testing.assert_allclose(ours.num, np.asarray(num) / scale, rtol=1e-12)
    np.testing.assert_allclose(ours.den, np.asarray(den) / scale, rtol=1e-12)


@pytest.mark.parametrize("T_d, order, structure", CASES)
def test_G1_is_the_closed_loop_of_python_control(T_d, order, structure):
    """G1 = C1 P_d/(1 + P_d C2) from control.feedback, P_d with control.pade."""
    d = design(structure, SeaParams(T_d=T_d), pade_order=order)
    Pd = delayed_tf(T_d, order)
    loop = control.feedback(Pd, control.tf(d.C2.num, d.C2.den))
    closed = control.tf(d.C1.num, d.C1.den) * loop
    np.testing.assert_allclose(freq(d.G1), freq(closed), rtol=1e-7, atol=1e-9)
    assert np.all(control.poles(loop).real < 0)


@pytest.mark.parametrize("T_d, order, structure", CASES[::3])
def test_G2_is_the_load_path_of_python_control(T_d, order, structure):
    """G2 = G/(1 + P_d C2): the load path has no delay, the loop has."""
    d = design(structure, SeaParams(T_d=T_d), pade_order=order)
    Pd = delayed_tf(T_d, order)
    G = control.tf(d.load.num, d.load.den)
    ref = freq(G * control.feedback(1, Pd * control.tf(d.C2.num, d.C2.den)))
    np.testing.assert_allclose(freq(d.G2), ref, rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("T_d", [0.5e-3, 3e-3, 10e-3])
def test_spectral_factor_of_the_non_minimum_phase_plant(T_d):
    """b_d has right-half-plane zeros; d_rho is Hurwitz and factors the even polynomial."""
    w = DesignWeights()
    d = design_two_dof(SeaParams(T_d=T_d), w)
    a, b = d.plant.den, d.plant.num
    assert np.any(np.roots(b).real > 0)
    even = w.rho ** 2 * np.polymul(mirror(a), a) + np.polyadd(
        np.zeros(2 * a.size - 1), np.polymul(mirror(b), b))
    d_rho = d.spectral["d_rho"]
    assert np.all(np.roots(d_rho).real < 0)
    np.testing.assert_allclose(np.polymul(mirror(d_rho), d_rho), even,
                               rtol=1e-9, atol=1e-12 * np.max(np.abs(even)))
    assert d.is_internally_stable()


@pytest.mark.parametrize("T_d, order", [(1.5e-3, 2), (3e-3, 2), (10e-3, 3)])
def test_the_2dof_G1_is_the_delay_free_G1_times_the_approximant(T_d, order):
    """Closed form: a_d(-s)a_d(s) and b_d(-s)b_d(s) both gain d(-s)d(s), so d_rho gains
    d and G1_d = G1 n/d. The H2 design keeps its bandwidth; the delay costs phase."""
    delayed = design_two_dof(SeaParams(T_d=T_d), pade_order=order)
    free = design_two_dof(SeaParams())
    D = pade(T_d, order)
    np.testing.assert_allclose(freq(delayed.G1), freq(free.G1) * freq(D), rtol=1e-7)
    cost = delay_cost(SeaParams(T_d=T_d), pade_order=order)
    assert cost.bandwidth_hz == pytest.approx(cost.bandwidth_no_delay_hz, rel=1e-9)
    wb = 2 * np.pi * cost.bandwidth_hz
    lag = cost.phase_no_delay_deg - cost.phase_at_bandwidth_deg
    assert lag == pytest.approx(np.degrees(wb * T_d), abs=PADE_PHASE_TOL_DEG)


def test_the_pi_loop_loses_damping_to_the_delay():
    """The PI gains do not see the plant: with the delay its G1 peaks higher."""
    free = design(Structure.PI, SeaParams())
    delayed = design(Structure.PI, SeaParams(T_d=3e-3))
    assert np.max(np.abs(freq(delayed.G1))) > np.max(np.abs(freq(free.G1)))
    assert bandwidth(delayed.G1) != pytest.approx(bandwidth(free.G1), rel=1e-3)


# The omega T_d at which the [N/N] approximant's phase error reaches 1 deg, as
# synthesis.PADE_ORDER states them (rounded to two decimals).
REACH = {1: 0.60, 2: 1.72, 3: 3.08, 4: 4.56}


@pytest.mark.parametrize("order, reach", REACH.items())
def test_pade_phase_error_reach(order, reach):
    T = 0.01
    assert pade_phase_error_deg(T, order, 0.99 * reach / T) < PADE_PHASE_TOL_DEG
    assert pade_phase_error_deg(T, order, 1.01 * reach / T) > PADE_PHASE_TOL_DEG


def test_T_D_MAX_is_what_the_highest_order_represents_at_the_paper_bandwidth():
    wb = bandwidth(design_two_dof(SeaParams()).G1)
    assert pade_phase_error_deg(T_D_MAX, PADE_ORDER_MAX, wb) <= PADE_PHASE_TOL_DEG
    design_two_dof(SeaParams(T_d=T_D_MAX), pade_order=PADE_ORDER_MAX)


@pytest.mark.parametrize("T_d, order", [(1.5e-3, 2), (3e-3, 3), (T_D_MAX, PADE_ORDER_MAX)])
def test_the_blocks_discretise_accurately_up_to_the_highest_order(T_d, order):
    """Tustin of C1, C2 and C_L = G2 against the continuous blocks at the warped
    frequency (exact for Tustin): the realisations keep their accuracy."""
    Ts = 1e-3
    d = design_two_dof(SeaParams(T_d=T_d), pade_order=order)
    w = 2 * np.pi * np.array([1.0, 10.0, 100.0])
    z = np.exp(1j * w * Ts)
    for H in (d.C1, d.C2, d.G2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # scipy's rcond note on the canonical form
            block = DiscreteBlock(H, Ts)
        n = block.A.shape[0]
        Hd = [(block.C @ np.linalg.solve(zk * np.eye(n) - block.A, block.B))[0] + block.D
              for zk in z]
        np.testing.assert_allclose(Hd, H(1j * 2 / Ts * np.tan(w * Ts / 2)), rtol=1e-6)


def test_the_structured_design_is_the_generic_one():
    """h2_two_dof on a_d = a d, b_d = b n (the spectral factorisation of the non-minimum
    phase plant) gives the controller the structured route gives."""
    sea = SeaParams(T_d=3e-3)
    d = design_two_dof(sea)
    generic = h2_two_dof(d.plant.den, d.plant.num, DesignWeights())
    for key, ours in (("p", d.p), ("q", d.q), ("n1", d.n1)):
        np.testing.assert_allclose(generic[key], ours, rtol=1e-6,
                                   atol=1e-9 * np.max(np.abs(ours)))
    assert d.G2.den.size - 1 == 2 * 3 + PADE_ORDER  # d cancelled: 2 deg a + N


@pytest.mark.parametrize("T_d, order, words", [
    (10e-3, 1, "use pade_order >= 2"), (30e-3, PADE_ORDER, "use pade_order >= 3"),
])
def test_too_low_an_order_for_the_delay_is_refused(T_d, order, words):
    with pytest.raises(DesignError, match=f"T_d: .*{words}"):
        design_two_dof(SeaParams(T_d=T_d), pade_order=order)


@pytest.mark.parametrize("order", [0, PADE_ORDER_MAX + 1, 2.5, "two", True])
def test_bad_pade_orders_are_refused(order):
    with pytest.raises(ParameterError, match="pade_order"):
        ControllerConfig(pade_order=order)


def test_controller_designs_for_the_delay_it_is_given():
    cfg = ControllerConfig.from_values({"T_d": 1.5e-3, "pade_order": 3})
    ctrl = SeaControllerModel(cfg)
    assert ctrl.design.pade_order == 3 and ctrl.design.plant.den.size == 3 + 3 + 1
    assert ControllerConfig().pade_order == PADE_ORDER
    assert SeaControllerModel().design.pade_order == 0  # T_d = 0: no approximant


def test_phase_is_unwrapped_past_180_deg():
    D = pade(10e-3, 4)
    w = 400.0  # w T_d = 4 rad: past -180 deg
    assert phase_deg(D, w) == pytest.approx(-np.degrees(4.0), abs=1.0)
