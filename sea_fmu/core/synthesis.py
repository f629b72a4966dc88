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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .errors import DesignError
from .model import Rational, load_polynomials, plant_polynomials
from .params import DesignWeights, PIGains, SeaParams, check_value

#: Relative distance of a root to the imaginary axis below which it is "on" it.
AXIS_TOL = 1e-9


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
    aa = _pmul(mirror(a), a)
    bb = _pmul(mirror(b), b)
    bb = np.concatenate([np.zeros(aa.size - bb.size), bb])
    d_rho = spectral_factor(weights.rho ** 2 * aa + bb, "rho^2 a(-s)a(s) + b(-s)b(s)")
    d_lk = spectral_factor(weights.k ** 2 * aa + weights.lam ** 2 * bb,
                           "k^2 a(-s)a(s) + lam^2 b(-s)b(s)")
    c = _pmul(d_rho, d_lk)
    p, q = solve_diophantine(a, b, c)
    if abs(p[-1]) <= 1e-12 * np.max(np.abs(p)):
        raise DesignError("the solution of a p + b q = d_rho d_lk is not type 0 (p(0) = 0)")
    return {"d_rho": d_rho, "d_lk": d_lk, "p": p, "q": q, "n1": d_rho[-1] / b[-1] * d_lk, "c": c}


def design_two_dof(sea: SeaParams = SeaParams(),
                   weights: DesignWeights = DesignWeights()) -> TorqueDesign:
    """H2-optimal stabilising 2-DOF torque controller (paper Section III-A).

    Parameters
    ----------
    sea : SeaParams
        Plant parameters (Table 1 by default).
    weights : DesignWeights
        ``rho``, ``lam``, ``k`` (paper: 0.0005, 1, 1).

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
    P = plant_polynomials(sea)
    a, b = trim(P.den), trim(P.num)
    h2 = h2_two_dof(a, b, weights)
    c = h2["c"]
    G1 = Rational(b * (h2["d_rho"][-1] / b[-1]), h2["d_rho"])
    G2 = _load_path(sea, a, h2["p"], c)
    design = TorqueDesign(Structure.TWO_DOF, sea, P, load_polynomials(sea), h2["p"], h2["n1"],
                          h2["q"], c, G1, G2, {"d_rho": h2["d_rho"], "d_lk": h2["d_lk"]})
    if not design.is_internally_stable():
        raise DesignError("the 2-DOF design is not internally stable")
    return design


def design_pi(sea: SeaParams = SeaParams(), gains: PIGains = PIGains()) -> TorqueDesign:
    """The 1-DOF PI torque controller ``C_tau = Kp + Ki/s`` on the torque error.

    Expressed in the 2-DOF form with ``C1 = C2 = (Kp s + Ki)/s``.

    Raises
    ------
    DesignError
        If the closed loop is unstable.
    """
    P = plant_polynomials(sea)
    a, b = trim(P.den), trim(P.num)
    p = np.array([1.0, 0.0])
    q = np.array([gains.Kp, gains.Ki])
    c = trim(np.polyadd(_pmul(a, p), _pmul(b, q)))
    G1 = Rational(_pmul(b, q), c)
    G2 = _load_path(sea, a, p, c)
    design = TorqueDesign(Structure.PI, sea, P, load_polynomials(sea), p, q.copy(), q, c, G1, G2)
    if not design.is_internally_stable():
        raise DesignError(f"the PI loop with Kp={gains.Kp:g}, Ki={gains.Ki:g} is unstable")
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
           weights: DesignWeights = DesignWeights(), gains: PIGains = PIGains()) -> TorqueDesign:
    """Factory: the 2-DOF or the PI design by ``structure`` code (0 or 1)."""
    try:
        structure = Structure(int(check_value("structure", structure, minimum=None)))
    except ValueError:
        raise DesignError(f"structure: must be 0 (2-DOF) or 1 (PI), got {structure!r}") from None
    return design_two_dof(sea, weights) if structure is Structure.TWO_DOF else design_pi(sea, gains)
