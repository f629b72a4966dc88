"""Frequency-domain analysis of a torque design: bandwidth, margins, sensitivity, noise.

All frequencies are in rad/s inside and reported in Hz where the name says so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

from sea_fmu.core.discrete import Method, sampled_loop
from sea_fmu.core.model import Rational
from sea_fmu.core.synthesis import TorqueDesign, _pmul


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


def noise_gains(design: TorqueDesign, Ts: float, method: Method | str = Method.TUSTIN,
                f_min: float = 0.0) -> NoiseGains:
    """Std amplification of white feedback noise to torque and command, see :class:`NoiseGains`.

    Parameters
    ----------
    design : TorqueDesign
    Ts : float
        Sample time [s].
    method : Method
        Discretisation of the controller.
    f_min : float
        If positive, only the noise power above ``f_min`` [Hz] counts: what a
        detrended record of about ``1/f_min`` seconds shows. The 2-DOF loop has a
        slow pole (a root of ``d_lk`` near -0.05 rad/s) that carries much of the
        stationary torque variance and that a record of seconds cannot see.

    Notes
    -----
    The stationary variance is the impulse-response energy ``sum_k C A^k b b' A'^k C'``,
    summed by doubling (``W <- W + A^m W A'^m``, ``m = 2^i``); unlike a Lyapunov
    solver this stays accurate with poles at ``|z| = 1 - 5e-5``.
    """
    A, B, C, D = sampled_loop(design, Ts, method)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return NoiseGains(float("inf"), float("inf"))
    b, d = B[:, 1:2], D[:, 1]
    if f_min > 0.0:
        w = np.linspace(2 * np.pi * f_min * Ts, np.pi, 20000)  # rad/sample
        eye = np.eye(A.shape[0])
        H = np.array([(C @ np.linalg.solve(np.exp(1j * x) * eye - A, b))[:, 0] + d for x in w])
        var = np.trapezoid(np.abs(H) ** 2, w, axis=0) / np.pi
    else:
        W, An = b @ b.T, A.copy()
        for _ in range(60):
            W, An = W + An @ W @ An.T, An @ An
            if np.max(np.abs(An)) < 1e-300:
                break
        var = np.diag(C @ W @ C.T) + d ** 2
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


def control_effort(design: TorqueDesign, w_max: float = 1e5) -> float:
    """Peak gain from torque reference to command, ``max |C1/(1 + P C2)|`` [rad/s per N.m].

    For the 2-DOF design ``C1/(1 + P C2) = G1/P``, whose high-frequency gain is
    ``d_rho(0)/(b(0) rho)``: a reference step of ``x`` N.m asks for about that many
    times ``x`` rad/s at once.
    """
    w = np.logspace(-2, np.log10(w_max), 3000)
    s = 1j * w
    u = design.C1(s) / (1.0 + design.plant(s) * design.C2(s))
    return float(np.max(np.abs(u)))


@dataclass(frozen=True)
class TradeOff:
    """Figures of the 2-DOF design over a grid of weights (arrays of equal shape).

    Attributes
    ----------
    rho, lam, k : numpy.ndarray
        The weights.
    bandwidth_hz : numpy.ndarray
        -3 dB bandwidth of ``G1`` [Hz].
    noise_torque, noise_command : numpy.ndarray
        Noise gains of the sampled loop (see :class:`NoiseGains`).
    effort : numpy.ndarray
        Peak reference-to-command gain [rad/s per N.m] (see :func:`control_effort`).
    Ms : numpy.ndarray
        Sensitivity peak [1].
    """

    rho: np.ndarray
    lam: np.ndarray
    k: np.ndarray
    bandwidth_hz: np.ndarray
    noise_torque: np.ndarray
    noise_command: np.ndarray
    effort: np.ndarray
    Ms: np.ndarray


def trade_off(rho, lam, k, sea=None, Ts: float = 1e-3) -> TradeOff:
    """Evaluate the 2-DOF design on the broadcast grid of ``rho``, ``lam``, ``k``.

    Parameters
    ----------
    rho, lam, k : array_like
        Weights; broadcast against each other.
    sea : SeaParams, optional
        Plant parameters (Table 1 by default).
    Ts : float
        Sample time for the noise gains [s].
    """
    from sea_fmu.core.params import DesignWeights, SeaParams
    from sea_fmu.core.synthesis import design_two_dof

    sea = sea or SeaParams()
    R, L, K = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (rho, lam, k)))
    out = {name: np.empty(R.shape) for name in
           ("bandwidth_hz", "noise_torque", "noise_command", "effort", "Ms")}
    for idx in np.ndindex(R.shape):
        d = design_two_dof(sea, DesignWeights(rho=R[idx], lam=L[idx], k=K[idx]))
        out["bandwidth_hz"][idx] = bandwidth(d.G1)[0] / (2 * np.pi)
        g = noise_gains(d, Ts)
        out["noise_torque"][idx], out["noise_command"][idx] = g.torque, g.command
        out["effort"][idx] = control_effort(d)
        out["Ms"][idx] = margins(d).Ms
    return TradeOff(R.copy(), L.copy(), K.copy(), **out)
