"""Controller synthesis: the H2-optimal 2-DOF design, the PI baseline, impedance.

The 2-DOF design follows the paper's Section III-A (after Huang & Qiu) with
``P = b/a``:

1. ``rho^2 a(-s) a(s) + b(-s) b(s) = d_rho(-s) d_rho(s)``, ``d_rho`` stable;
2. ``k^2 a(-s) a(s) + lam^2 b(-s) b(s) = d_lk(-s) d_lk(s)``, ``d_lk`` stable;
3. ``C2 = q/p``, the unique strictly proper solution of plant order of
   ``a p + b q = d_rho d_lk`` (it is type 0);
4. ``C1 = d_rho(0)/b(0) * d_lk/p``.

Then ``G1 = P C1/(1 + P C2) = (b/b(0)) (d_rho(0)/d_rho)``: the tracking depends on
``rho`` only. The load-motion path is ``G2 = G/(1 + P C2)`` and the paper's torque
compensator is ``C_L = G2`` (eq. 8). Polynomials are highest power first.

Input delay
-----------
A plant with the input delay ``T_d`` (``SeaParams.T_d``) is ``P(s) e^{-s T_d}``. Both
designs use ``P_d = (b n_N)/(a d_N)`` with ``n_N/d_N`` the ``[N/N]`` Pade approximant
of ``e^{-s T_d}`` (:func:`pade`, ``N = pade_order``; nothing is added for ``T_d = 0``).
``n_N(s) = d_N(-s)`` has all its roots in the right half plane, so ``P_d`` is non-
minimum phase. The H2 steps above hold unchanged for it: ``rho^2 a_d(-s) a_d(s) +
b_d(-s) b_d(s)`` is even and positive on the imaginary axis whatever the zeros of
``b_d``, its roots come in pairs ``+-s`` that :func:`spectral_factor` splits in
``sigma = s^2``, and ``d_rho`` keeps the stable one of each pair. So
``G1 = (b_d/b_d(0)) (d_rho(0)/d_rho)`` keeps the approximant's right-half-plane zeros
(the delay cannot be cancelled) and ``d_rho`` slows down to match: that is what the
delay costs in bandwidth (:func:`delay_cost`). The load path ``G`` has no delay (it
is the spring's response to the handle); ``G2 = G/(1 + P_d C2)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .errors import DesignError
from .model import Rational, load_polynomials, plant_polynomials
from .params import T_D_MAX, DesignWeights, PIGains, SeaParams, check_value

#: Relative distance of a root to the imaginary axis below which it is "on" it.
AXIS_TOL = 1e-9
#: Order of the Pade approximant of the input delay a design uses by default, and the
#: largest accepted. The phase error of the ``[N/N]`` approximant of ``e^{-jw T_d}``
#: reaches :data:`PADE_PHASE_TOL_DEG` at ``w T_d`` = 0.60, 1.72, 3.08, 4.56 for
#: N = 1 .. 4 (tests/core/test_synthesis_delay.py measures them); order 2 is within
#: 0.08 deg up to ``w T_d = 1`` and so represents delays up to 22 ms at the paper's
#: 12.2 Hz bandwidth, with one state more than order 1 in C1, C2 and C_L = G2. Above
#: order 4 the blocks' canonical realisations (:mod:`sea_fmu.core.discrete`) lose
#: accuracy in double precision (measured at order 6: C_L off by 10 % after Tustin).
PADE_ORDER = 2
PADE_ORDER_MAX = 4
#: A design refuses a delay whose approximant is off by more than this phase at the
#: loop's -3 dB bandwidth [deg] (raise ``pade_order``).
PADE_PHASE_TOL_DEG = 1.0
#: The shortest delay each Pade order takes [s] (index = order; order 1 takes any, and
#: represents every delay below 7.8 ms within PADE_PHASE_TOL_DEG at the paper's
#: bandwidth, order 2 below 22 ms, so these never refuse an order a delay needs). The
#: ``[N/N]`` approximant of a delay ``T_d`` has poles near ``2N/T_d`` rad/s; for shorter
#: delays the controller blocks' canonical realisations (:mod:`sea_fmu.core.discrete`)
#: lose their accuracy in double precision, ZOH most. Measured over ``Ts`` = 1e-4 ..
#: 1e-2 s: at these minima the pythonfmu and the native controller (same design, scipy's
#: and the C matrix exponential) give closed-loop torques within 5e-6 of their range (a
#: 2 Hz sine, ZOH, 2-DOF; Tustin within 1e-11); at a tenth of them up to 6e-4, and
#: shorter still the two sides disagreed on accepting the design and the sampled loop
#: was unstable (a 1 us delay at order 4). The native synthesis has the same table
#: (``pade_t_d_min`` in ``sea_synthesis.c``; tests/cosim/test_adversarial_validate.py).
PADE_T_D_MIN = (0.0, 0.0, 3e-6, 1e-4, 5e-4)


class Structure(IntEnum):
    """Torque-controller structure (the SeaController FMU's ``structure`` code)."""

    TWO_DOF = 0
    PI = 1


def trim(poly: np.ndarray, rtol: float = 0.0) -> np.ndarray:
    """Drop leading coefficients that are zero (or, with ``rtol``, tiny relative to the largest).

    Coefficients of these polynomials span many decades (1e-18 to 1), so only exact
    zeros are dropped by default.
    """
    poly = np.atleast_1d(np.asarray(poly, dtype=float))
    scale = np.max(np.abs(poly)) if poly.size else 0.0
    nz = np.nonzero(np.abs(poly) > rtol * scale)[0]
    return poly[nz[0]:] if nz.size else np.zeros(1)


def mirror(poly: np.ndarray) -> np.ndarray:
    """Coefficients of ``x(-s)`` given those of ``x(s)``."""
    poly = np.asarray(poly, dtype=float)
    n = poly.size - 1
    return poly * (-1.0) ** (n - np.arange(poly.size))


def spectral_factor(even: np.ndarray, name: str = "polynomial") -> np.ndarray:
    """Stable spectral factor ``d`` with ``d(-s) d(s) = even(s)``.

    Parameters
    ----------
    even : array_like
        Coefficients of an even polynomial in ``s`` (highest power first) that
        is positive on the imaginary axis.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray
        Coefficients of the Hurwitz factor ``d`` (positive leading coefficient).

    Raises
    ------
    DesignError
        If the polynomial is not even, or has roots on the imaginary axis (no
        stable factor exists).

    Notes
    -----
    The roots are found in ``sigma = s^2`` (halving the degree keeps the pairs
    ``+-s`` exact); each ``sigma`` gives the root ``s = -sqrt(sigma)`` with
    negative real part.
    """
    even = trim(even)
    deg = even.size - 1
    if deg % 2:
        raise DesignError(f"{name}: degree {deg} is odd; not of the form x(-s)x(s)")
    odd = even[1::2]
    if np.any(np.abs(odd) > 1e-10 * np.max(np.abs(even))):
        raise DesignError(f"{name}: has odd powers of s; not of the form x(-s)x(s)")
    in_sigma = even[0::2]  # polynomial in sigma = s^2
    n = deg // 2
    lead = in_sigma[0] * (-1) ** n  # d0^2 must equal (-1)^n * leading coefficient
    if lead <= 0:
        raise DesignError(f"{name}: leading coefficient has the wrong sign for a factor")
    sig = np.roots(in_sigma) if n > 0 else np.array([])
    roots = -np.sqrt(sig.astype(complex))
    roots = np.where(roots.real > 0, -roots, roots)
    scale = np.maximum(np.abs(roots), 1e-300)
    on_axis = np.abs(roots.real) <= AXIS_TOL * scale
    if np.any(on_axis):
        bad = ", ".join(f"{r:.6g}" for r in roots[on_axis])
        raise DesignError(f"{name}: roots on the imaginary axis ({bad}); no stable spectral factor")
    d = np.sqrt(lead) * np.poly(roots) if n > 0 else np.array([np.sqrt(lead)])
    if np.max(np.abs(d.imag)) > 1e-8 * np.max(np.abs(d.real)):
        raise DesignError(f"{name}: spectral factor is not real")
    return np.real(d)


def check_coprime(a: np.ndarray, b: np.ndarray, rtol: float = 1e-8) -> None:
    """Raise :class:`DesignError` if ``a`` and ``b`` share a root."""
    for root in np.roots(a):
        scale = np.sum(np.abs(b) * max(1.0, abs(root)) ** np.arange(b.size - 1, -1, -1))
        if abs(np.polyval(b, root)) <= rtol * scale:
            raise DesignError(f"a(s) and b(s) are not coprime: common root {root:.6g}")


def solve_diophantine(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``a p + b q = c`` with ``deg p = deg a`` and ``deg q = deg a - 1``.

    Parameters
    ----------
    a, b, c : array_like
        ``deg b < deg a = n`` and ``deg c <= 2n``; ``a``, ``b`` coprime.

    Returns
    -------
    p, q : numpy.ndarray
        The unique solution; ``q/p`` is strictly proper and of the plant's order.
    """
    a, b, c = trim(a), trim(b), trim(c)
    n = a.size - 1
    if b.size - 1 >= n:
        raise DesignError("the plant must be strictly proper (deg b < deg a)")
    if c.size - 1 > 2 * n:
        raise DesignError(f"deg c = {c.size - 1} exceeds 2 deg a = {2 * n}")
    m = 2 * n + 1
    S = np.zeros((m, m))
    for j in range(n + 1):  # columns for p_j, shifting a
        S[j:j + a.size, j] = a
    bpad = np.concatenate([np.zeros(n + 1 - b.size), b])  # b as degree n (leading 0s)
    for j in range(n):  # columns for q_j
        S[j + 1:j + 1 + n + 1, n + 1 + j] = bpad
    rhs = np.concatenate([np.zeros(m - c.size), c])
    # column scaling makes the badly scaled Sylvester system well conditioned
    colscale = np.max(np.abs(S), axis=0)
    x = np.linalg.solve(S / colscale, rhs) / colscale
    return x[:n + 1], x[n + 1:]


def _pmul(*polys: np.ndarray) -> np.ndarray:
    out = np.array([1.0])
    for p in polys:
        out = np.polymul(out, p)
    return out


def check_pade_order(order) -> int:
    """``order`` as an int if it is a whole number in ``1 .. PADE_ORDER_MAX``.

    Raises
    ------
    ParameterError
        Naming ``pade_order``.
    """
    value = check_value("pade_order", order, minimum=1, strict=False, maximum=PADE_ORDER_MAX)
    if value != int(value):
        from .errors import ParameterError

        raise ParameterError("pade_order", f"must be a whole number, got {order!r}")
    return int(value)


def pade(T_d: float, order: int = PADE_ORDER) -> Rational:
    """The ``[N/N]`` Pade approximant ``n(s)/d(s)`` of the delay ``e^{-s T_d}``.

    ``d(s) = sum_k c_k (s T_d)^k``, ``n(s) = d(-s)``, with
    ``c_k = (2N - k)! N! / ((2N)! k! (N - k)!)`` (so ``d(0) = 1``).

    Parameters
    ----------
    T_d : float
        Delay [s], ``0 <= T_d <= T_D_MAX``; 0 gives ``1/1``.
    order : int
        ``N``, 1 to :data:`PADE_ORDER_MAX`.

    Returns
    -------
    Rational
        Numerator and denominator, highest power first.

    Examples
    --------
    >>> p = pade(1e-3, 1)            # (1 - s T/2)/(1 + s T/2)
    >>> [float(c) for c in p.num], [float(c) for c in p.den]
    ([-0.0005, 1.0], [0.0005, 1.0])
    """
    T_d = check_value("T_d", T_d, strict=False, maximum=T_D_MAX)
    N = check_pade_order(order)
    if T_d == 0.0:
        return Rational(np.array([1.0]), np.array([1.0]))
    from math import factorial

    c = [factorial(2 * N - k) * factorial(N) / (factorial(2 * N) * factorial(k)
                                                 * factorial(N - k)) * T_d ** k
         for k in range(N + 1)]
    den = np.array(c[::-1])
    return Rational(mirror(den), den)


def phase_deg(G: Rational, w: float, points: int = 2000) -> float:
    """Phase of ``G(jw)`` [deg], unwrapped continuously from ``w = 0``."""
    grid = np.linspace(0.0, w, points)
    return float(np.degrees(np.unwrap(np.angle(G(1j * grid)))[-1]))


def pade_phase_error_deg(T_d: float, order: int, w: float) -> float:
    """``|phase of the approximant - (-w T_d)|`` at ``w`` [rad/s], in degrees."""
    return abs(phase_deg(pade(T_d, order), w) + np.degrees(w * T_d))


def _check_approximant(sea: SeaParams, order: int, G1: Rational, what: str) -> None:
    """Refuse a delay the approximant does not represent at the loop's bandwidth."""
    if sea.T_d == 0.0:
        return
    wb = bandwidth(G1)
    if not np.isfinite(wb):
        return
    err = pade_phase_error_deg(sea.T_d, order, wb)
    if err > PADE_PHASE_TOL_DEG:
        need = next((n for n in range(order + 1, PADE_ORDER_MAX + 1)
                     if pade_phase_error_deg(sea.T_d, n, wb) <= PADE_PHASE_TOL_DEG), None)
        hint = (f"use pade_order >= {need}" if need else
                f"no order up to {PADE_ORDER_MAX} does")
        raise DesignError(f"T_d: the order-{order} Pade approximant of the {sea.T_d:g} s delay "
                          f"is off by {err:.3g} deg at the {what} bandwidth "
                          f"{wb / (2 * np.pi):.4g} Hz (at most {PADE_PHASE_TOL_DEG:g} deg); "
                          f"{hint}")


def check_delay_order(T_d: float, order: int) -> None:
    """Refuse a delay too short for its Pade order (:data:`PADE_T_D_MIN`).

    The first check of every design (the native synthesis makes it first too, with the
    same message).

    Raises
    ------
    DesignError
        Naming ``T_d``, the shortest delay the order takes and the highest order that
        takes this one.
    """
    if T_d == 0.0 or not 1 <= order <= PADE_ORDER_MAX or not T_d < PADE_T_D_MIN[order]:
        return
    lower = order - 1
    while lower > 1 and T_d < PADE_T_D_MIN[lower]:
        lower -= 1
    raise DesignError(f"T_d: the {T_d:g} s delay is too short for the order-{order} Pade "
                      f"approximant (it needs T_d >= {PADE_T_D_MIN[order]:g} s: the controller "
                      f"cannot be realised accurately in double precision below); use "
                      f"pade_order <= {lower}, or T_d = 0")


def delayed_plant(sea: SeaParams, pade_order: int = PADE_ORDER) -> Rational:
    """``P(s)`` times the Pade approximant of ``e^{-s T_d}`` (``P`` itself for ``T_d = 0``).

    Raises
    ------
    DesignError
        If the delay is too short for the order (:func:`check_delay_order`).
    """
    check_delay_order(sea.T_d, pade_order)
    P = plant_polynomials(sea)
    if sea.T_d == 0.0:
        return P
    D = pade(sea.T_d, pade_order)
    return Rational(_pmul(P.num, D.num), _pmul(P.den, D.den))


@dataclass(frozen=True)
class TorqueDesign:
    """A torque controller ``u = C1 r - C2 y`` for the plant ``P``, with its loop.

    Attributes
    ----------
    structure : Structure
        2-DOF or PI.
    sea : SeaParams
        Plant parameters the design was made for.
    plant, load : Rational
        ``P(s)`` and ``G(s)``.
    p, n1, q : numpy.ndarray
        ``C1 = n1/p`` and ``C2 = q/p`` share the denominator ``p``.
    char_poly : numpy.ndarray
        Closed-loop characteristic polynomial ``a p + b q``.
    G1, G2 : Rational
        ``tau_d -> tau_L`` and ``phi_L -> tau_L`` with the loop closed.
    spectral : dict
        ``d_rho`` and ``d_lk`` for the 2-DOF design (empty for PI).
    pade_order : int
        Order of the delay's Pade approximant in ``plant`` (0: ``sea.T_d = 0``, none).
    """

    structure: Structure
    sea: SeaParams
    plant: Rational
    load: Rational
    p: np.ndarray
    n1: np.ndarray
    q: np.ndarray
    char_poly: np.ndarray
    G1: Rational
    G2: Rational
    spectral: dict[str, np.ndarray] = field(default_factory=dict)
    pade_order: int = 0

    @property
    def C1(self) -> Rational:
        """Feedforward part ``C1 = n1/p`` [rad/s per N.m]."""
        return Rational(self.n1, self.p)

    @property
    def C2(self) -> Rational:
        """Feedback part ``C2 = q/p`` [rad/s per N.m]."""
        return Rational(self.q, self.p)

    @property
    def CL(self) -> Rational:
        """The paper's torque compensator ``C_L = G2`` [N.m/rad]."""
        return self.G2

    @property
    def closed_loop_poles(self) -> np.ndarray:
        """Roots of the characteristic polynomial [rad/s], sorted."""
        return np.sort_complex(np.roots(self.char_poly))

    def is_internally_stable(self) -> bool:
        """True if every closed-loop pole (root of ``a p + b q``) is in the open LHP.

        This is internal stability of the loop with ``[C1 C2]`` realised as one
        block over the common denominator ``p``, as :mod:`sea_fmu.core.discrete` runs
        it. (Realising ``C1`` and ``C2`` separately would also need ``p``
        Hurwitz; it is for the 2-DOF design, and ``p = s`` for the PI.)
        """
        return bool(np.all(np.roots(self.char_poly).real < 0))


def h2_two_dof(a: np.ndarray, b: np.ndarray, weights: DesignWeights) -> dict[str, np.ndarray]:
    """Steps 1-5 of the H2 2-DOF design for any strictly proper ``P = b/a``.

    Parameters
    ----------
    a, b : array_like
        Denominator and numerator of the plant, highest power first.
    weights : DesignWeights
        ``rho``, ``lam``, ``k``.

    Returns
    -------
    dict
        ``d_rho``, ``d_lk``, ``p``, ``q`` (``C2 = q/p``), ``n1`` (``C1 = n1/p``)
        and ``c = d_rho d_lk = a p + b q``.

    Raises
    ------
    DesignError
        If ``b(0) = 0`` (``P(0) = 0``), ``a`` and ``b`` share a root, or a
        spectral factor does not exist.
    """
    a, b = trim(a), trim(b)
    if abs(b[-1]) <= 1e-14 * np.max(np.abs(b)):
        raise DesignError("b(0) = 0: the 2-DOF design needs P(0) != 0")
    check_coprime(a, b)
    pair = _spectral_pair(a, b, weights)
    d_rho, d_lk = pair["d_rho"], pair["d_lk"]
    c = _pmul(d_rho, d_lk)
    p, q = solve_diophantine(a, b, c)
    if abs(p[-1]) <= 1e-12 * np.max(np.abs(p)):
        raise DesignError("the solution of a p + b q = d_rho d_lk is not type 0 (p(0) = 0)")
    return {"d_rho": d_rho, "d_lk": d_lk, "p": p, "q": q, "n1": d_rho[-1] / b[-1] * d_lk, "c": c}


def h2_two_dof_delayed(a: np.ndarray, b: np.ndarray, delay: Rational,
                       weights: DesignWeights) -> dict[str, np.ndarray]:
    """:func:`h2_two_dof` for ``P_d = (b n)/(a d)``, ``n/d`` a Pade approximant (``n(s) = d(-s)``).

    The same design as ``h2_two_dof(a d, b n, weights)`` (the tests compare them),
    computed with the approximant's structure: ``d_rho = d d_rho0`` and
    ``d_lk = d d_lk0`` with the delay-free factors (``a_d(-s) a_d(s)`` and
    ``b_d(-s) b_d(s)`` both gain ``d(-s) d(s)``), and ``q = d q1`` (``d`` divides
    ``b_d q = c - a_d p``), so ``a_d p + b_d q = d_rho d_lk`` becomes
    ``a p + b n q1 = d d_rho0 d_lk0`` with ``deg q1 < deg a``, whose Sylvester system
    is that of the delay-free plant's size plus ``N``. Exact cancellations then stay
    exact: ``G2 = G a p/(d d_rho0 d_lk0)``, of order ``2 deg a + N`` instead of
    ``2 (deg a + N)``.

    Returns
    -------
    dict
        As :func:`h2_two_dof` (``c = d^2 d_rho0 d_lk0``), plus ``c_over_d``
        (``d d_rho0 d_lk0``, the denominator of ``G2``).
    """
    a, b = trim(a), trim(b)
    n, d = trim(delay.num), trim(delay.den)
    h0 = _spectral_pair(a, b, weights)
    d_rho, d_lk = _pmul(d, h0["d_rho"]), _pmul(d, h0["d_lk"])
    rhs = _pmul(d, h0["d_rho"], h0["d_lk"])
    bn = _pmul(b, n)
    p, q1 = _solve_bezout(a, bn, rhs)
    if abs(p[-1]) <= 1e-12 * np.max(np.abs(p)):
        raise DesignError("the solution of a p + b q = d_rho d_lk is not type 0 (p(0) = 0)")
    return {"d_rho": d_rho, "d_lk": d_lk, "p": p, "q": _pmul(d, q1),
            "n1": d_rho[-1] / bn[-1] * d_lk, "c": _pmul(d, rhs), "c_over_d": rhs}


def _spectral_pair(a: np.ndarray, b: np.ndarray, weights: DesignWeights) -> dict[str, np.ndarray]:
    """``d_rho`` and ``d_lk`` of steps 1-2 for ``P = b/a``."""
    aa = _pmul(mirror(a), a)
    bb = _pmul(mirror(b), b)
    bb = np.concatenate([np.zeros(aa.size - bb.size), bb])
    return {"d_rho": spectral_factor(weights.rho ** 2 * aa + bb, "rho^2 a(-s)a(s) + b(-s)b(s)"),
            "d_lk": spectral_factor(weights.k ** 2 * aa + weights.lam ** 2 * bb,
                                    "k^2 a(-s)a(s) + lam^2 b(-s)b(s)")}


def _solve_bezout(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The solution of ``a x + b y = c`` with ``deg y < deg a`` (``a``, ``b`` coprime).

    ``deg x = deg c - deg a``; needs ``deg b + deg a - 1 <= deg c``.
    """
    na, nb, nc = a.size - 1, b.size - 1, c.size - 1
    nx = nc - na
    if nx < 0 or nb + na - 1 > nc:
        raise DesignError(f"a x + b y = c: degrees {na}, {nb}, {nc} admit no solution")
    m = nc + 1
    S = np.zeros((m, m))
    for j in range(nx + 1):
        S[j:j + a.size, j] = a
    for j in range(na):
        row = m - (nb + 1) - (na - 1 - j)
        S[row:row + b.size, nx + 1 + j] = b
    colscale = np.max(np.abs(S), axis=0)
    x = np.linalg.solve(S / colscale, c) / colscale
    return x[:nx + 1], x[nx + 1:]


def design_two_dof(sea: SeaParams = SeaParams(),
                   weights: DesignWeights = DesignWeights(),
                   pade_order: int = PADE_ORDER) -> TorqueDesign:
    """H2-optimal stabilising 2-DOF torque controller (paper Section III-A).

    Parameters
    ----------
    sea : SeaParams
        Plant parameters (Table 1 by default), the input delay ``T_d`` included.
    weights : DesignWeights
        ``rho``, ``lam``, ``k`` (paper: 0.0005, 1, 1).
    pade_order : int
        Order of the Pade approximant of ``e^{-s T_d}`` (unused for ``T_d = 0``).

    Returns
    -------
    TorqueDesign

    Raises
    ------
    DesignError
        If ``P(0) = 0``, ``a`` and ``b`` are not coprime, a spectral factor does
        not exist, or the result is not internally stable.

    Examples
    --------
    >>> d = design_two_dof()
    >>> round(float(d.G1(0).real), 12)
    1.0
    """
    order = check_pade_order(pade_order)
    P = delayed_plant(sea, order)
    a, b = trim(P.den), trim(P.num)
    if sea.T_d > 0:
        P0 = plant_polynomials(sea)
        h2 = h2_two_dof_delayed(trim(P0.den), trim(P0.num), pade(sea.T_d, order), weights)
        G2 = _load_path(sea, trim(P0.den), h2["p"], h2["c_over_d"])
    else:
        h2 = h2_two_dof(a, b, weights)
        G2 = _load_path(sea, a, h2["p"], h2["c"])
    c = h2["c"]
    G1 = Rational(b * (h2["d_rho"][-1] / b[-1]), h2["d_rho"])
    design = TorqueDesign(Structure.TWO_DOF, sea, P, load_polynomials(sea), h2["p"], h2["n1"],
                          h2["q"], c, G1, G2, {"d_rho": h2["d_rho"], "d_lk": h2["d_lk"]},
                          order if sea.T_d > 0 else 0)
    if not design.is_internally_stable():
        raise DesignError("the 2-DOF design is not internally stable")
    _check_approximant(sea, order, G1, "2-DOF design's")
    return design


def design_pi(sea: SeaParams = SeaParams(), gains: PIGains = PIGains(),
              pade_order: int = PADE_ORDER) -> TorqueDesign:
    """The 1-DOF PI torque controller ``C_tau = Kp + Ki/s`` on the torque error.

    Expressed in the 2-DOF form with ``C1 = C2 = (Kp s + Ki)/s``. The gains do not
    depend on the plant; its loop (``G1``, ``G2``, the stability check) is that of the
    plant with the Pade-approximated input delay, as for the 2-DOF design.

    Raises
    ------
    DesignError
        If the closed loop is unstable.
    """
    order = check_pade_order(pade_order)
    P = delayed_plant(sea, order)
    a, b = trim(P.den), trim(P.num)
    p = np.array([1.0, 0.0])
    q = np.array([gains.Kp, gains.Ki])
    c = trim(np.polyadd(_pmul(a, p), _pmul(b, q)))
    G1 = Rational(_pmul(b, q), c)
    G2 = _load_path(sea, a, p, c)
    design = TorqueDesign(Structure.PI, sea, P, load_polynomials(sea), p, q.copy(), q, c, G1, G2,
                          pade_order=order if sea.T_d > 0 else 0)
    if not design.is_internally_stable():
        raise DesignError(f"the PI loop with Kp={gains.Kp:g}, Ki={gains.Ki:g} is unstable"
                          + (f" for the input delay T_d = {sea.T_d:g} s" if sea.T_d else ""))
    _check_approximant(sea, order, G1, "PI loop's")
    return design


def _load_path(sea: SeaParams, a: np.ndarray, p: np.ndarray, c: np.ndarray) -> Rational:
    """``G2 = G/(1 + P C2) = G a p / c``.

    ``G``'s denominator divides ``a`` (``a = s den_G`` for this model); it is
    divided out so ``G2`` is realised at its minimal order (6, not 8).
    """
    G = load_polynomials(sea)
    quot = divide_exact(a, G.den)
    if quot is not None:
        return Rational(_pmul(G.num, quot, p), c)
    return Rational(_pmul(G.num, a, p), _pmul(G.den, c))


def divide_exact(num: np.ndarray, factor: np.ndarray, rtol: float = 1e-9) -> np.ndarray | None:
    """``num / factor`` if ``factor`` divides ``num`` (remainder below ``rtol``), else None.

    Quotient coefficients below ``1e-12`` of the largest are set to exactly zero, so
    a structural zero (a factor ``s``) stays exact.
    """
    quot, rem = np.polydiv(np.asarray(num, float), np.asarray(factor, float))
    if np.max(np.abs(rem), initial=0.0) > rtol * np.max(np.abs(num)):
        return None
    return np.where(np.abs(quot) <= 1e-12 * np.max(np.abs(quot)), 0.0, quot)


def impedance_torque(I_d: float, phi_L_ref: float, phi_L: float,
                     B_d: float = 0.0, omega_L: float = 0.0) -> float:
    """Desired torque of the impedance law ``tau_d = I_d (phi_Ld - phi_L) - B_d omega_L``.

    Parameters
    ----------
    I_d : float
        Desired virtual stiffness [N.m/rad] (paper: 0.2 to 1.4 K_s).
    phi_L_ref, phi_L : float
        Reference and measured load angle [rad].
    B_d : float
        Desired virtual damping [N.m.s/rad] (0 in the paper).
    omega_L : float
        Load velocity [rad/s].

    Returns
    -------
    float
        Desired torque [N.m].
    """
    return I_d * (phi_L_ref - phi_L) - B_d * omega_L


def design(structure: Structure | int, sea: SeaParams = SeaParams(),
           weights: DesignWeights = DesignWeights(), gains: PIGains = PIGains(),
           pade_order: int = PADE_ORDER) -> TorqueDesign:
    """Factory: the 2-DOF or the PI design by ``structure`` code (0 or 1)."""
    try:
        structure = Structure(int(check_value("structure", structure, minimum=None)))
    except ValueError:
        raise DesignError(f"structure: must be 0 (2-DOF) or 1 (PI), got {structure!r}") from None
    if structure is Structure.TWO_DOF:
        return design_two_dof(sea, weights, pade_order)
    return design_pi(sea, gains, pade_order)


def bandwidth(G: Rational, w_max: float = 1e5) -> float:
    """The -3 dB bandwidth of ``G`` [rad/s]: the lowest ``w`` with ``|G(jw)| = |G(0)|/sqrt 2``.

    Found on a logarithmic grid (1e-2 to ``w_max`` rad/s, 200 points a decade) and
    refined by bisection; ``inf`` if ``|G|`` stays above the level.
    """
    level = abs(G(0.0)) / np.sqrt(2.0)
    w = np.logspace(-2, np.log10(w_max), int(200 * (np.log10(w_max) + 2)) + 1)
    below = np.nonzero(np.abs(G(1j * w)) < level)[0]
    if below.size == 0:
        return float("inf")
    i = int(below[0])
    if i == 0:
        return float(w[0])
    lo, hi = float(w[i - 1]), float(w[i])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if abs(G(1j * mid)) < level:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class DelayCost:
    """What the input delay costs the torque loop (:func:`delay_cost`).

    For the H2 2-DOF design the cost is phase, not magnitude: with
    ``P_d = P n/d`` and ``n(s) = d(-s)``, ``a_d(-s) a_d(s)`` and ``b_d(-s) b_d(s)``
    both gain the factor ``d(-s) d(s)``, so ``d_rho`` gains ``d`` and
    ``G1_d = G1 n/d``: the delay-free design's ``G1`` times the approximant. Its -3 dB
    bandwidth is unchanged and its phase there falls by the delay's ``w_b T_d``
    (up to the approximant's error). The PI loop, whose gains do not see the plant,
    loses bandwidth and damping instead.

    Attributes
    ----------
    T_d : float
        The delay [s].
    pade_order : int
        Order of its Pade approximant in the designs.
    bandwidth_hz, bandwidth_no_delay_hz : float
        -3 dB bandwidth of the 2-DOF design's ``G1`` with and without the delay [Hz].
    phase_at_bandwidth_deg, phase_no_delay_deg : float
        Phase of that ``G1`` at its bandwidth, with and without the delay [deg].
    pi_bandwidth_hz, pi_bandwidth_no_delay_hz : float
        -3 dB bandwidth of the PI loop's ``G1`` with and without the delay [Hz].
    """

    T_d: float
    pade_order: int
    bandwidth_hz: float
    bandwidth_no_delay_hz: float
    phase_at_bandwidth_deg: float
    phase_no_delay_deg: float
    pi_bandwidth_hz: float
    pi_bandwidth_no_delay_hz: float

    def describe(self) -> list[str]:
        """Two lines: the 2-DOF design's bandwidth and phase, the PI's bandwidth."""
        lag = self.phase_no_delay_deg - self.phase_at_bandwidth_deg
        return [f"input delay T_d = {self.T_d * 1e3:.4g} ms (Pade order {self.pade_order}): "
                f"2-DOF bandwidth {self.bandwidth_hz:.4g} Hz (without the delay "
                f"{self.bandwidth_no_delay_hz:.4g} Hz), phase there "
                f"{self.phase_at_bandwidth_deg:.4g} deg ({self.phase_no_delay_deg:.4g} deg "
                f"without): {lag:.3g} deg more lag",
                f"PI bandwidth {self.pi_bandwidth_hz:.4g} Hz with the delay, "
                f"{self.pi_bandwidth_no_delay_hz:.4g} Hz without"]


def delay_cost(sea: SeaParams, weights: DesignWeights = DesignWeights(),
               gains: PIGains = PIGains(), pade_order: int = PADE_ORDER) -> DelayCost:
    """Both designs' bandwidths (and the 2-DOF phase) with ``sea.T_d`` against without it.

    Examples
    --------
    >>> cost = delay_cost(SeaParams(T_d=1.5e-3))
    >>> round(cost.bandwidth_hz, 6) == round(cost.bandwidth_no_delay_hz, 6)
    True
    >>> cost.phase_at_bandwidth_deg < cost.phase_no_delay_deg
    True
    """
    free = sea.with_(T_d=0.0)
    two, two0 = design_two_dof(sea, weights, pade_order), design_two_dof(free, weights)
    wb, wb0 = bandwidth(two.G1), bandwidth(two0.G1)
    pi_wb = bandwidth(design_pi(sea, gains, pade_order).G1)
    pi_wb0 = bandwidth(design_pi(free, gains).G1)
    hz = 1 / (2 * np.pi)
    return DelayCost(sea.T_d, two.pade_order, wb * hz, wb0 * hz, phase_deg(two.G1, wb),
                     phase_deg(two0.G1, wb0), pi_wb * hz, pi_wb0 * hz)
