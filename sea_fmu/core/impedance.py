"""Impedance rendering: rendered stiffness, driving-point impedance and passivity.

With the torque loop closed, ``tau_L = G1 r + G2 phi_L`` where ``r`` is the
torque controller's reference. The impedance law and the compensator give
``r = tau_d - C_L phi_L`` with ``tau_d = -(I_d + B_d D(s)) phi_L`` (``phi_Ld = 0``,
``D`` the controller's filtered derivative), so the load sees

    Z(s) = -tau_L/phi_L = G1 (I_d + B_d D + C_L) - G2        [N.m/rad]

(the paper's eq. 8 for ``C_L = G2``: ``Z = I_d G1 - (1 - G1) G2``). The rendered
stiffness at a frequency ``w`` is ``Re Z(jw)``, which is what a least-squares fit
of ``tau_L`` against a sinusoidal ``phi_L`` returns. The port the human drives is
``tau_h/omega_L = Z(s)/s``; it is passive iff ``Z`` is stable and
``Re(Z(jw)/(jw)) = Im Z(jw)/w >= 0`` for all ``w``: this "equivalent damping"
[N.m.s/rad] going negative marks where the actuator injects energy.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .errors import DesignError
from .model import Rational
from .params import check_value
from .synthesis import TorqueDesign, _pmul, divide_exact, trim


class CompensatorKind(IntEnum):
    """Which torque compensator ``C_L`` (the SeaController FMU's ``compensator_kind``)."""

    PAPER = 0     #: ``C_L = G2`` (paper, eq. 8)
    INVERSE = 1   #: ``C_L = G2/G1`` made proper with a second-order low-pass


def compensator(design: TorqueDesign, kind: CompensatorKind | int = CompensatorKind.PAPER,
                I_d: float = 0.0, cutoff_hz: float = 50.0) -> Rational:
    """The torque compensator ``C_L`` [N.m/rad] of the given kind.

    Parameters
    ----------
    design : TorqueDesign
        The torque loop (``G1``, ``G2``).
    kind : CompensatorKind
        ``PAPER``: ``C_L = G2``, which leaves ``Z = I_d G1 - (1 - G1) G2``.
        ``INVERSE``: the ``C_L`` that makes ``Z = I_d`` exactly,
        ``(G2 + I_d (1 - G1))/G1``, made proper by ``LP = 1/(s/w_c + 1)^2``; it
        leaves ``Z = I_d (G1 + LP (1 - G1)) - (1 - LP) G2``, whose error vanishes
        well below ``w_c``. It has the zeros of ``G1`` (those of ``b``) as poles,
        so it needs them stable (true for the SEA: ``b = K_s (K_pv s + K_iv)``).
    I_d : float
        The virtual stiffness the compensator is for [N.m/rad] (``INVERSE`` only).
    cutoff_hz : float
        Corner ``w_c/(2 pi)`` of the low-pass [Hz] (``INVERSE`` only).

    Raises
    ------
    DesignError
        If ``G1`` has zeros in the closed right half plane (``INVERSE``).
    """
    kind = CompensatorKind(int(kind))
    if kind is CompensatorKind.PAPER:
        return design.G2
    wc = 2 * np.pi * check_value("compensator_cutoff_hz", cutoff_hz)
    I_d = check_value("I_d", I_d, strict=False)
    n1, d1 = trim(design.G1.num), trim(design.G1.den)
    n2, d2 = trim(design.G2.num), trim(design.G2.den)
    if np.any(np.roots(n1).real >= 0):
        raise DesignError("G1 has zeros in the closed right half plane: it cannot be inverted")
    # G2 = n2/(d1 rest): G1's denominator divides G2's (d_rho for the 2-DOF design,
    # a p + b q for the PI); then (G2 + I_d (1 - G1))/G1 = (n2 + I_d (d1 - n1) rest)/(rest n1)
    rest = divide_exact(d2, d1)
    if rest is None:
        n2, rest = _pmul(n2, d1), d2
    num = np.polyadd(n2, I_d * _pmul(np.polysub(d1, n1), rest))
    den = _pmul(rest, n1, np.array([1 / wc**2, 2 / wc, 1.0]))
    if trim(num).size > trim(den).size:
        raise DesignError("the inverse compensator is improper even with the low-pass")
    return Rational(trim(num), trim(den))


def rendered_impedance(design: TorqueDesign, I_d: float, C_L: Rational | None,
                       B_d: float = 0.0, T_f: float = 2e-3):
    """``Z(s) = G1 (I_d + B_d D + C_L) - G2`` as a callable of ``s`` [N.m/rad].

    Parameters
    ----------
    design : TorqueDesign
    I_d : float
        Virtual stiffness [N.m/rad].
    C_L : Rational or None
        The compensator, or None without one.
    B_d : float
        Virtual damping [N.m.s/rad].
    T_f : float
        Time constant of the controller's velocity filter ``D = s/(T_f s + 1)`` [s].
    """
    def Z(s):
        s = np.asarray(s, dtype=complex)
        law = I_d + B_d * s / (T_f * s + 1.0)
        if C_L is not None:
            law = law + C_L(s)
        return design.G1(s) * law - design.G2(s)
    return Z


def rendered_stiffness(design: TorqueDesign, I_d: float, C_L: Rational | None,
                       frequency_hz: float, B_d: float = 0.0) -> float:
    """Least-squares stiffness ``Re Z(jw)`` at a sinusoidal motion of ``frequency_hz`` [N.m/rad]."""
    w = 2 * np.pi * frequency_hz
    return float(np.real(rendered_impedance(design, I_d, C_L, B_d)(1j * w)))


@dataclass(frozen=True)
class Passivity:
    """Passivity of the port ``tau_h/omega_L = Z(s)/s`` for one virtual stiffness.

    Attributes
    ----------
    I_d : float
        Virtual stiffness [N.m/rad].
    passive : bool
        ``Im Z(jw) >= -tol |Z(jw)|`` on the whole grid.
    min_damping : float
        Least equivalent damping ``Im Z(jw)/w`` on the grid [N.m.s/rad].
    w_min_damping : float
        Where it occurs [rad/s].
    band : tuple of float
        First and last frequency where the port is active [rad/s] (nan if none).
    """

    I_d: float
    passive: bool
    min_damping: float
    w_min_damping: float
    band: tuple[float, float]


def passivity(design: TorqueDesign, I_d: float, C_L: Rational | None, B_d: float = 0.0,
              w: np.ndarray | None = None, tol: float = 1e-9) -> Passivity:
    """Check passivity of the rendered impedance on a frequency grid (see module notes)."""
    w = np.logspace(-2, 4, 3000) if w is None else np.asarray(w, dtype=float)
    Zw = rendered_impedance(design, I_d, C_L, B_d)(1j * w)
    damping = Zw.imag / w
    active = Zw.imag < -tol * np.abs(Zw)
    i = int(np.argmin(damping))
    band = (float(w[active][0]), float(w[active][-1])) if active.any() else (np.nan, np.nan)
    return Passivity(float(I_d), not bool(active.any()), float(damping[i]), float(w[i]), band)


def largest_passive_stiffness(design: TorqueDesign, C_L, I_max: float, B_d: float = 0.0,
                              n: int = 200) -> float:
    """Largest ``I_d`` in ``[0, I_max]`` on an ``n``-point grid whose port is passive.

    Parameters
    ----------
    C_L : Rational, None or callable
        The compensator, or a function ``I_d -> Rational`` for one that depends on
        ``I_d`` (the inverse compensator).

    Returns ``nan`` when even ``I_d = 0`` is not passive.
    """
    best = float("nan")
    for I_d in np.linspace(0.0, I_max, n):
        C = C_L if C_L is None or isinstance(C_L, Rational) else C_L(I_d)
        if not passivity(design, I_d, C, B_d).passive:
            break
        best = float(I_d)
    return best
