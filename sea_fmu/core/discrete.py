"""Discrete-time realisations of the controller blocks, run by the controller FMU.

Every block is a state-space system ``x+ = A x + B u, y = C x + D u`` obtained
from continuous rational functions with a common denominator, Tustin by default, ZOH
selectable (:func:`to_discrete`: the formulas of :func:`scipy.signal.cont2discrete`).

Saturation and anti-windup
--------------------------
The torque controller ``p u = n1 r - q y`` (``C1 = n1/p``, ``C2 = q/p``) is run in
the observer form of Astrom & Wittenmark: with a Hurwitz polynomial ``f`` of the
same degree and leading coefficient as ``p``,

    f u = n1 r - q y + (f - p) sat(u)

which is the original controller while ``sat(u) = u`` and whose dynamics are
those of ``f`` while the command saturates, so no state winds up. ``f`` defaults
to ``d_rho`` for the 2-DOF design and to ``s + Ki/Kp`` for the PI (that is the
classic "automatic reset" PI with tracking time ``Ti = Kp/Ki``). With Tustin the
saturated output enters with a direct feedthrough ``D_u``; the scalar loop
``u = v + D_u sat(u)`` is solved exactly at each sample.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .errors import DesignError
from .model import Rational
from .params import check_value
from .synthesis import Structure, TorqueDesign, trim


class Method(StrEnum):
    """Discretisation method."""

    TUSTIN = "tustin"
    ZOH = "zoh"


#: Integer code of the controller FMU's ``method`` parameter -> discretisation method.
METHOD_CODES = {0: Method.TUSTIN.value, 1: Method.ZOH.value}


def realise(numerators: list[np.ndarray], den: np.ndarray):
    """Observable canonical realisation of ``[n_1/den, ..., n_k/den]``.

    Parameters
    ----------
    numerators : list of array_like
        Numerators of degree at most ``deg den`` (proper blocks).
    den : array_like
        Common denominator.

    Returns
    -------
    A, B, C, D : numpy.ndarray
        ``(m x m)``, ``(m x k)``, ``(1 x m)``, ``(1 x k)`` with ``m = deg den``.
    """
    den = trim(den)
    m = den.size - 1
    monic = den / den[0]
    A = np.zeros((m, m))
    A[:, 0] = -monic[1:]
    A[:-1, 1:] = np.eye(m - 1) if m > 1 else A[:-1, 1:]
    B = np.zeros((m, len(numerators)))
    D = np.zeros((1, len(numerators)))
    for i, num in enumerate(numerators):
        num = trim(num) / den[0]
        if num.size - 1 > m:
            raise DesignError(f"block {i} is improper: deg num {num.size - 1} > deg den {m}")
        num = np.concatenate([np.zeros(m + 1 - num.size), num])
        D[0, i] = num[0]
        B[:, i] = num[1:] - num[0] * monic[1:]
    C = np.zeros((1, m))
    if m:
        C[0, 0] = 1.0
    return A, B, C, D


def discretise(numerators: list[np.ndarray], den: np.ndarray, Ts: float,
               method: Method | str = Method.TUSTIN):
    """Discrete ``(A, B, C, D)`` of the blocks ``n_i/den`` at sample time ``Ts`` [s]."""
    Ts = check_value("Ts", Ts)
    method = Method(method)
    A, B, C, D = realise(numerators, den)
    if A.shape[0] == 0:
        return A, B, C, D
    with warnings.catch_warnings():
        # scipy notes an ill-conditioned matrix on the canonical forms of a design for a
        # delayed plant (Pade poles far above the loop's); the blocks keep their accuracy
        # up to PADE_ORDER_MAX (tests/core/test_synthesis_delay.py measures it)
        warnings.filterwarnings("ignore", message="An ill-conditioned matrix")
        return to_discrete(A, B, C, D, Ts, method)


def to_discrete(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, Ts: float,
                method: Method = Method.TUSTIN):
    """``(Ad, Bd, Cd, Dd)`` of the continuous ``(A, B, C, D)`` sampled every ``Ts`` [s].

    The operations of :func:`scipy.signal.cont2discrete` (``"bilinear"``: the generalised
    bilinear transform with alpha = 1/2; ``"zoh"``: the exponential of the augmented
    matrix), on :mod:`scipy.linalg` alone: importing :mod:`scipy.signal` costs about a
    second of CPU before every run and sweep. ``tests/core/test_discrete.py`` checks the
    two agree to the last bit. :mod:`scipy.linalg` itself (~0.5 s) is imported here, at
    the first design, not with this module: finding an up-to-date native FMU designs
    nothing (checking a scenario's controller still does).
    """
    from scipy import linalg

    if method is Method.TUSTIN:
        alpha = 0.5
        ima = np.eye(A.shape[0]) - alpha * Ts * A
        Ad = linalg.solve(ima, np.eye(A.shape[0]) + (1.0 - alpha) * Ts * A)
        Bd = linalg.solve(ima, Ts * B)
        Cd = linalg.solve(ima.transpose(), C.transpose()).transpose()
        return Ad, Bd, Cd, D + alpha * np.dot(C, Bd)
    em = np.vstack((np.hstack((A, B)), np.zeros((B.shape[1], A.shape[0] + B.shape[1]))))
    ms = linalg.expm(Ts * em)[:A.shape[0], :]
    return ms[:, :A.shape[1]], ms[:, A.shape[1]:], C, D


#: The sampled loop's matrix is squared at most this often by :func:`is_schur_stable`.
SCHUR_SQUARINGS = 64
#: ``max |A^(2^i)|`` above which the loop is unstable, below which it is stable.
SCHUR_GROWTH, SCHUR_DECAY = 1e150, 1e-150


def sampled_loop(design: TorqueDesign, Ts: float, method: Method | str = Method.TUSTIN):
    """Closed sampled loop ``(A, B, C, D)`` from inputs ``[r, n]`` to outputs ``[tau_L, u]``.

    The design's plant (its input delay as the Pade approximant the design used)
    ZOH-discretised, exact at the samples; the controller ``[C1, -C2]`` discretised by
    ``method`` as the controller runs it (unsaturated); sensor noise ``n`` added to the
    torque feedback.
    """
    Ap, Bp, Cp, Dp = discretise([design.plant.num], design.plant.den, Ts, Method.ZOH)
    Ac, Bc, Cc, Dc = discretise([design.n1, -design.q], design.p, Ts, method)
    nc = Ac.shape[0]
    dr, dy = Dc[0]
    # u = Cc xc + dr r + dy (Cp xp + n)
    A = np.block([[Ap + dy * Bp @ Cp, Bp @ Cc], [np.outer(Bc[:, 1], Cp[0]), Ac]])
    B = np.block([[Bp * dr, Bp * dy], [Bc[:, :1], Bc[:, 1:2]]])
    C = np.block([[Cp, np.zeros((1, nc))], [dy * Cp, Cc]])
    D = np.array([[0.0, 0.0], [dr, dy]])
    return A, B, C, D


def is_schur_stable(A: np.ndarray) -> bool:
    """True if every eigenvalue of ``A`` is inside the unit circle, by repeated squaring.

    ``A^(2^i)`` tends to 0 exactly when the spectral radius is below 1: stable once its
    largest entry is below :data:`SCHUR_DECAY`, unstable once above :data:`SCHUR_GROWTH`
    (or not finite) or if neither happens in :data:`SCHUR_SQUARINGS` squarings (a pole
    within about 2e-17 of the circle: 2^64 of its powers do not reach 1e-150). The
    native synthesis runs the same test (``schur_stable`` in ``sea_synthesis.c``), so
    both give the same verdict.
    """
    M = np.array(A, dtype=float)
    for _ in range(SCHUR_SQUARINGS):
        m = float(np.max(np.abs(M), initial=0.0))
        if not m <= SCHUR_GROWTH:
            return False
        if m < SCHUR_DECAY:
            return True
        M = M @ M
    return False


def check_sampled_loop(design: TorqueDesign, Ts: float,
                       method: Method | str = Method.TUSTIN) -> None:
    """Refuse a design whose loop, sampled at ``Ts`` as the controller runs, is unstable.

    The rule of every place a controller is designed (:class:`~sea_fmu.core.controller.
    SeaControllerModel`, so ``validate``, ``run`` and the pythonfmu controller;
    ``sea-fmu design``; the native synthesis with the same test and message).

    Raises
    ------
    DesignError
        Naming the sample time and the discretisation.
    """
    method = Method(method)
    with np.errstate(all="ignore"):
        A = sampled_loop(design, Ts, method)[0]
        stable = bool(np.all(np.isfinite(A))) and is_schur_stable(A)
    if not stable:
        what = "2-DOF" if design.structure is Structure.TWO_DOF else "PI"
        raise DesignError(f"Ts: the {what} loop sampled at Ts = {Ts:g} s ({method.value}) is "
                          f"unstable: the discretised controller does not stabilise the "
                          f"sampled plant; shorten Ts or detune the design")


class DiscreteBlock:
    """A discrete SISO block ``y = H(z) u`` with a ``step``.

    Parameters
    ----------
    H : Rational
        Continuous transfer function to discretise.
    Ts : float
        Sample time [s].
    method : Method
        Tustin or ZOH.
    """

    def __init__(self, H: Rational, Ts: float, method: Method | str = Method.TUSTIN):
        self.A, B, self.C, D = discretise([H.num], H.den, Ts, method)
        self.B = B[:, 0]
        self.D = float(D[0, 0])
        n = self.A.shape[0]
        # one product per sample: [x+; y] = [[A, B], [C, D]] [x; u]
        self._M = np.block([[self.A, B], [self.C.reshape(1, n), D]])
        self._v = np.zeros(n + 1)

    @property
    def x(self) -> np.ndarray:
        """The state (a copy)."""
        return self._v[:-1].copy()

    @x.setter
    def x(self, value) -> None:
        self._v[:-1] = value

    def step(self, u: float) -> float:
        """Output at this sample, then advance the state by one sample."""
        v = self._v
        v[-1] = u
        z = self._M @ v
        v[:-1] = z[:-1]
        return float(z[-1])

    def reset(self) -> None:
        self._v[:] = 0.0


@dataclass
class TorqueLoopOutput:
    """One sample of the torque controller."""

    omega_d: float      #: saturated velocity command [rad/s]
    unsaturated: float  #: command before saturation [rad/s]


class DiscreteTorqueController:
    """``u = C1 r - C2 y`` at sample time ``Ts`` with saturation and anti-windup.

    Parameters
    ----------
    design : TorqueDesign
        The 2-DOF or PI design.
    Ts : float
        Sample time [s].
    omega_max : float
        Saturation of the command [rad/s].
    method : Method
        Tustin (default) or ZOH.
    aw_poly : array_like, optional
        Anti-windup polynomial ``f``; see the module notes for the default.
    """

    def __init__(self, design: TorqueDesign, Ts: float, omega_max: float,
                 method: Method | str = Method.TUSTIN, aw_poly: np.ndarray | None = None):
        self.Ts = check_value("Ts", Ts)
        self.omega_max = check_value("omega_max", omega_max)
        p = trim(design.p)
        if aw_poly is None:
            if design.structure is Structure.TWO_DOF:
                aw_poly = design.spectral["d_rho"]
            else:
                aw_poly = np.array([1.0, design.q[-1] / design.q[0]])
        f = trim(np.asarray(aw_poly, dtype=float))
        if f.size != p.size:
            raise DesignError(f"anti-windup polynomial must have degree {p.size - 1}")
        f = f * (p[0] / f[0])
        if not np.all(np.roots(f).real < 0):
            raise DesignError("anti-windup polynomial must be Hurwitz")
        self.f = f
        self.A, self.B, self.C, D = discretise([design.n1, -design.q, f - p], f, Ts, method)
        C = self.C
        self._Dr, self._Dy, self._Du = (float(v) for v in D[0])
        if self._Du >= 1.0:
            raise DesignError(f"anti-windup feedthrough {self._Du:g} >= 1: pick another f")
        n = self.A.shape[0]
        # v = [x; r; y; sat(u)]: the output before saturation, C x + D_r r + D_y y, is one
        # product, the state update [A, B] v another
        self._out = np.concatenate([C[0], [self._Dr, self._Dy]])
        self._AB = np.hstack([self.A, self.B])
        self._v = np.zeros(n + 3)

    @property
    def feedthrough(self) -> tuple[float, float, float]:
        """The direct feedthrough ``(D_r, D_y, D_u)`` of the observer form: the command
        before saturation is ``C x + D_r r + D_y y + D_u sat(u)`` [1]."""
        return self._Dr, self._Dy, self._Du

    @property
    def x(self) -> np.ndarray:
        """The state (a copy)."""
        return self._v[:-3].copy()

    @x.setter
    def x(self, value) -> None:
        self._v[:-3] = value

    def step(self, r: float, y: float) -> TorqueLoopOutput:
        """Compute the command for this sample and advance one sample.

        Parameters
        ----------
        r : float
            Torque reference [N.m].
        y : float
            Measured torque [N.m].
        """
        state = self._v
        state[-3] = r
        state[-2] = y
        v = float(self._out @ state[:-1])
        u = v / (1.0 - self._Du)
        lim = self.omega_max
        if u > lim:
            u_s = lim
            u = v + self._Du * lim
        elif u < -lim:
            u_s = -lim
            u = v - self._Du * lim
        else:
            u_s = u
        state[-1] = u_s
        state[:-3] = self._AB @ state
        return TorqueLoopOutput(u_s, u)

    def reset(self) -> None:
        self._v[:] = 0.0
