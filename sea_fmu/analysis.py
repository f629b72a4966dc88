"""Frequency-domain analysis of a torque design: bandwidth, margins, sensitivity, noise.

All frequencies are in rad/s inside and reported in Hz where the name says so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from sea_fmu.discrete import Method, discretise
from sea_fmu.model import Rational
from sea_fmu.synthesis import TorqueDesign, _pmul


def frequency_response(H: Rational, w: np.ndarray) -> np.ndarray:
    """``H(j w)`` on the grid ``w`` [rad/s]."""
    return H(1j * np.asarray(w, dtype=float))


def bandwidth(H: Rational, w_min: float = 1e-2, w_max: float = 1e5) -> tuple[float, float]:
    """The -3 dB bandwidth of ``H`` and the phase there.

    The first frequency where ``|H(jw)|`` falls below ``|H(0)|/sqrt(2)``.

    Returns
    -------
    w_b : float
        Bandwidth [rad/s] (``nan`` if never reached below ``w_max``).
    phase : float
        Unwrapped phase of ``H`` at ``w_b`` [deg].
    """
    w = np.logspace(np.log10(w_min), np.log10(w_max), 4000)
    mag = np.abs(frequency_response(H, w))
    level = abs(H(0.0)) / np.sqrt(2.0)
    below = np.nonzero(mag < level)[0]
    if below.size == 0:
        return float("nan"), float("nan")
    i = below[0]
    if i == 0:
        return float(w[0]), float(np.degrees(np.angle(H(1j * w[0]))))
    w_b = brentq(lambda x: abs(H(1j * x)) - level, w[i - 1], w[i], xtol=1e-12, rtol=1e-12)
    phase = np.unwrap(np.angle(frequency_response(H, np.append(w[:i], w_b))))[-1]
    return float(w_b), float(np.degrees(phase))


@dataclass(frozen=True)
class Margins:
    """Stability margins of the loop ``L = P C2``.

    Attributes
    ----------
    gain_margin_db : float
        Gain margin [dB] (``inf`` if the phase never crosses -180 deg).
    phase_margin_deg : float
        Phase margin [deg].
    w_gain_crossover, w_phase_crossover : float
        Crossover frequencies [rad/s] (``nan`` where absent).
    Ms : float
        Peak of the sensitivity ``|1/(1 + L)|`` [1].
    Mt : float
        Peak of the complementary sensitivity ``|L/(1 + L)|`` [1].
    """

    gain_margin_db: float
    phase_margin_deg: float
    w_gain_crossover: float
    w_phase_crossover: float
    Ms: float
    Mt: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def loop(design: TorqueDesign) -> Rational:
    """The loop transfer ``L = P C2``."""
    return Rational(_pmul(design.plant.num, design.q), _pmul(design.plant.den, design.p))


def margins(design: TorqueDesign, w_min: float = 1e-3, w_max: float = 1e5) -> Margins:
    """Gain and phase margins and sensitivity peaks of ``L = P C2``."""
    L = loop(design)
    w = np.logspace(np.log10(w_min), np.log10(w_max), 20000)
    Lw = frequency_response(L, w)
    mag = np.abs(Lw)
    phase = np.unwrap(np.angle(Lw))

    def crossing(values: np.ndarray, target: float, f) -> float:
        idx = np.nonzero(np.diff(np.sign(values - target)))[0]
        if idx.size == 0:
            return float("nan")
        i = idx[0]
        return float(brentq(f, w[i], w[i + 1], xtol=1e-12))

    w_gc = crossing(mag, 1.0, lambda x: abs(L(1j * x)) - 1.0)
    # phase crossover where the unwrapped phase passes -180 deg (mod 360)
    shifted = (phase + np.pi) / (2 * np.pi)
    idx = np.nonzero(np.diff(np.floor(shifted)))[0]
    w_pc = float("nan")
    if idx.size:
        i = idx[0]
        k = np.floor(shifted[i + 1]) if shifted[i + 1] > shifted[i] else np.floor(shifted[i])
        target = 2 * np.pi * k - np.pi
        w_pc = float(brentq(lambda x: np.interp(x, w, phase) - target, w[i], w[i + 1]))
    gm = float("inf") if np.isnan(w_pc) else float(-20 * np.log10(abs(L(1j * w_pc))))
    pm = float("nan")
    if not np.isnan(w_gc):
        pm = (float(np.degrees(np.interp(w_gc, w, phase))) + 180.0) % 360.0
        pm = pm - 360.0 if pm > 180.0 else pm
    S = np.abs(1.0 / (1.0 + Lw))
    T = np.abs(Lw / (1.0 + Lw))
    return Margins(gm, pm, w_gc, w_pc, float(S.max()), float(T.max()))


@dataclass(frozen=True)
class NoiseGains:
    """Response of the sampled loop to white noise on the torque feedback.

    The plant is discretised exactly (ZOH) and the controller as it runs, so the
    figures are per unit standard deviation of the noise sample.

    Attributes
    ----------
    torque : float
        Std of the true torque ``tau_L`` per std of the noise [1].
    command : float
        Std of the command ``omega_d`` per std of the noise [rad/s per N.m].
    """

    torque: float
    command: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def sampled_loop(design: TorqueDesign, Ts: float, method: Method | str = Method.TUSTIN):
    """Closed sampled loop ``(A, B, C, D)`` from inputs ``[r, n]`` to outputs ``[tau_L, u]``.

    Plant ZOH-discretised (exact at the samples), controller as run by the FMU
    (unsaturated), sensor noise ``n`` added to the torque feedback.
    """
    Ap, Bp, Cp, Dp = discretise([design.plant.num], design.plant.den, Ts, Method.ZOH)
    Ac, Bc, Cc, Dc = discretise([design.n1, -design.q], design.p, Ts, method)
    np_, nc = Ap.shape[0], Ac.shape[0]
    dr, dy = Dc[0]
    # u = Cc xc + dr r + dy (Cp xp + n)
    A = np.block([[Ap + dy * Bp @ Cp, Bp @ Cc], [np.outer(Bc[:, 1], Cp[0]), Ac]])
    B = np.block([[Bp * dr, Bp * dy], [Bc[:, :1], Bc[:, 1:2]]])
    C = np.block([[Cp, np.zeros((1, nc))], [dy * Cp, Cc]])
    D = np.array([[0.0, 0.0], [dr, dy]])
    assert A.shape == (np_ + nc, np_ + nc)
    return A, B, C, D


def noise_gains(design: TorqueDesign, Ts: float,
                method: Method | str = Method.TUSTIN) -> NoiseGains:
    """Std amplification of white feedback noise to torque and command, see :class:`NoiseGains`."""
    A, B, C, D = sampled_loop(design, Ts, method)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return NoiseGains(float("inf"), float("inf"))
    b = B[:, 1:2]
    W = scipy.linalg.solve_discrete_lyapunov(A, b @ b.T)
    var = np.diag(C @ W @ C.T) + D[:, 1] ** 2
    return NoiseGains(float(np.sqrt(var[0])), float(np.sqrt(var[1])))


@dataclass(frozen=True)
class DesignSummary:
    """The figures ``sea-fmu design`` prints for one design."""

    bandwidth_hz: float
    phase_at_bandwidth_deg: float
    margins: Margins
    noise: NoiseGains
    closed_loop_poles: np.ndarray


def summarise(design: TorqueDesign, Ts: float = 1e-3) -> DesignSummary:
    """Bandwidth of ``G1``, margins of ``P C2`` and noise gains at ``Ts`` [s]."""
    w_b, ph = bandwidth(design.G1)
    return DesignSummary(w_b / (2 * np.pi), ph, margins(design), noise_gains(design, Ts),
                         design.closed_loop_poles)
