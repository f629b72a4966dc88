"""The linear plant with the load fixed, sampled exactly for a delayed held input.

With the load clamped (``phi_L = 0``) and both cables taut, the plant of
:mod:`sea_fmu.core.plant` is linear with the state ``x = (phi_A, omega_A, z)`` (``z`` the
servo integrator) and the input ``v(t) = omega_cmd(t - T_d)``::

    dphi_A/dt = omega_A
    J_A domega_A/dt = K_pv (v - omega_A) + K_iv z - b_f omega_A - K_s phi_A
    dz/dt = v - omega_A
    tau_L = K_s phi_A

so that ``tau_L(s) = P(s) e^{-s T_d} omega_cmd(s)`` with the ``P(s)`` of
:mod:`sea_fmu.core.model`.

The recorded command ``u[n]`` is held over ``[t_n, t_n + h)`` (a co-simulation step, the
plant's zero-order hold). With ``T_d = (m + f) h`` (``m`` whole, ``0 <= f < 1``) the
delayed input is ``u[n-m-1]`` over the first ``f h`` of the step and ``u[n-m]`` over the
rest, so the sampled model is exact (no approximation of the delay)::

    x[n+1] = Phi(h) x[n] + Phi((1-f) h) Gamma(f h) u[n-m-1] + Gamma((1-f) h) u[n-m]

with ``Phi(t) = e^{A t}`` and ``Gamma(t) = int_0^t e^{A s} ds B``, both from one matrix
exponential. The output sequences are computed with ``scipy.signal.lfilter`` of the
equivalent transfer function (fast: about 0.1 ms for 10,000 samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

__all__ = ["PHYSICAL", "OUTPUTS", "state_space", "sampled", "simulate", "response",
           "coefficients", "from_coefficients"]

#: The physical parameters of the linear plant, in the order used throughout.
PHYSICAL = ("J_A", "b_f", "K_pv", "K_iv", "K_s")
#: Outputs the model predicts: spring torque [N.m], winch angle [rad] and speed [rad/s].
OUTPUTS = ("tau_L", "phi_A", "omega_A")


def state_space(p: dict[str, float]) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(A, B, C)`` of the clamped plant; ``C`` maps each name of :data:`OUTPUTS` to a row.

    Parameters
    ----------
    p : dict
        ``J_A`` [kg.m2], ``b_f`` [N.m.s/rad], ``K_pv`` [N.m.s/rad], ``K_iv`` [N.m/rad],
        ``K_s`` [N.m/rad].
    """
    J, bf, kpv, kiv, ks = (float(p[n]) for n in PHYSICAL)
    A = np.array([[0.0, 1.0, 0.0],
                  [-ks / J, -(kpv + bf) / J, kiv / J],
                  [0.0, -1.0, 0.0]])
    B = np.array([0.0, kpv / J, 1.0])
    C = {"tau_L": np.array([ks, 0.0, 0.0]), "phi_A": np.array([1.0, 0.0, 0.0]),
         "omega_A": np.array([0.0, 1.0, 0.0])}
    return A, B, C


def _expm(M: np.ndarray) -> np.ndarray:
    """``e^M`` by scaling and squaring of a 15-term Taylor series (``|M / 2^k| <= 1/2``).

    For the 4 x 4 matrices here this is about fifty times faster than
    ``scipy.linalg.expm`` and agrees with it to rounding (the series' remainder is below
    ``0.5^15 / 15!``, 2e-17).
    """
    norm = float(np.abs(M).sum(axis=1).max())
    k = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = M / 2.0 ** k
    E = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for j in range(1, 15):
        term = term @ X / j
        E = E + term
    for _ in range(k):
        E = E @ E
    return E


def _charpoly3(M: np.ndarray) -> np.ndarray:
    """``det(zI - M)`` of a 3 x 3 matrix, highest power first (closed form)."""
    minors = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0] + M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]
              + M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
    return np.array([1.0, -np.trace(M), minors, -np.linalg.det(M)])


def _phi_gamma(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    M = np.zeros((4, 4))
    M[:3, :3] = A * t
    M[:3, 3] = B * t
    E = _expm(M)
    return E[:3, :3], E[:3, 3]


@dataclass(frozen=True)
class Sampled:
    """Transfer functions in ``z^-1`` from the recorded command to each output.

    ``y = lfilter(num[name], den, u delayed by shift samples)``.
    """

    num: dict[str, np.ndarray]
    den: np.ndarray
    shift: int


def sampled(p: dict[str, float], T_d: float, h: float) -> Sampled:
    """The exact sampled model for the step ``h`` [s] and the input delay ``T_d`` [s].

    Parameters
    ----------
    p : dict
        Physical parameters (see :func:`state_space`).
    T_d : float
        Pure input delay [s], >= 0.
    h : float
        Sample time of the record [s].
    """
    A, B, C = state_space(p)
    q = max(float(T_d), 0.0) / h
    m = int(np.floor(q))
    f = q - m
    Phi_r, Gam_r = _phi_gamma(A, B, (1.0 - f) * h)
    Phi_f, Gam_f = _phi_gamma(A, B, f * h)
    Phi = Phi_r @ Phi_f
    B1 = Phi_r @ Gam_f          # multiplies u[n-m-1]
    B2 = Gam_r                  # multiplies u[n-m]
    # H_i(z) = C (zI - Phi)^-1 B_i = (n1 z^-1 + n2 z^-2 + n3 z^-3) / (1 + a1 z^-1 + ...)
    # with the Markov parameters C Phi^k B_i: n1 = C B, n2 = C Phi B + a1 C B,
    # n3 = C Phi^2 B + a1 C Phi B + a2 C B (den = det(zI - Phi), highest power first).
    den = _charpoly3(Phi)
    a1, a2 = den[1], den[2]
    K1 = np.column_stack([B1, Phi @ B1, Phi @ (Phi @ B1)])
    K2 = np.column_stack([B2, Phi @ B2, Phi @ (Phi @ B2)])
    nums = {}
    for name in OUTPUTS:
        m1 = C[name] @ K1
        m2 = C[name] @ K2
        n1 = np.array([0.0, m1[0], m1[1] + a1 * m1[0], m1[2] + a1 * m1[1] + a2 * m1[0]])
        n2 = np.array([0.0, m2[0], m2[1] + a1 * m2[0], m2[2] + a1 * m2[1] + a2 * m2[0]])
        # (n2(z) + z^-1 n1(z)) / den(z): coefficients of z^0 ... z^-4
        nums[name] = np.append(n2, 0.0) + np.concatenate([[0.0], n1])
    return Sampled(nums, np.append(den, 0.0), m)


def simulate(p: dict[str, float], T_d: float, u: np.ndarray, h: float,
             outputs: tuple[str, ...] = OUTPUTS) -> dict[str, np.ndarray]:
    """Responses of the plant at rest at ``t_0`` (command 0 before it) to the command ``u``.

    Parameters
    ----------
    p : dict
        Physical parameters (see :func:`state_space`).
    T_d : float
        Input delay [s].
    u : numpy.ndarray
        Command held over ``[t_n, t_n + h)`` [rad/s].
    h : float
        Sample time [s].
    outputs : tuple of str
        Names of :data:`OUTPUTS` to compute.

    Returns
    -------
    dict of str to numpy.ndarray
        Each output at ``t_n`` (``y[0] = 0``).
    """
    s = sampled(p, T_d, h)
    u = np.asarray(u, dtype=float)
    return {name: response(s, name, u, np.empty(u.size)) for name in outputs}


def response(s: Sampled, name: str, u: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The output ``name`` of the sampled model ``s`` to the command ``u``, into ``out``.

    The whole-sample part of the delay shifts the filtered sequence (no shifted copy of
    the command is made); ``out`` (``u.size`` floats, may be a view) is returned.
    """
    n, m = u.size, min(s.shift, u.size)
    y = lfilter(s.num[name], s.den, u[:n - m] if m else u)
    out[:m] = 0.0
    out[m:] = y
    return out


def coefficients(p: dict[str, float]) -> dict[str, float]:
    """The four coefficients of ``P(s) = (b1 s + b0) / (s^3 + a2 s^2 + a1 s)`` (monic).

    ``b1 = K_s K_pv / J_A`` [N.m/rad/s2 per rad/s... i.e. N.m/(rad.s) / kg.m2],
    ``b0 = K_s K_iv / J_A``, ``a2 = (b_f + K_pv)/J_A`` [1/s], ``a1 = (K_s + K_iv)/J_A``
    [1/s2].
    """
    J, bf, kpv, kiv, ks = (float(p[n]) for n in PHYSICAL)
    return {"b1": ks * kpv / J, "b0": ks * kiv / J, "a2": (bf + kpv) / J, "a1": (ks + kiv) / J}


def from_coefficients(c: dict[str, float], K_s: float) -> dict[str, float]:
    """The physical parameters with the coefficients ``c`` of :func:`coefficients` and ``K_s``.

    ``K_iv/J_A = b0/K_s`` and ``K_s/J_A = a1 - b0/K_s``, so ``J_A = K_s/(a1 - b0/K_s)``,
    ``K_pv = b1 J_A/K_s``, ``K_iv = b0 J_A/K_s``, ``b_f = a2 J_A - K_pv``.
    """
    J = K_s / (c["a1"] - c["b0"] / K_s)
    kpv = c["b1"] * J / K_s
    return {"J_A": J, "b_f": c["a2"] * J - kpv, "K_pv": kpv, "K_iv": c["b0"] * J / K_s,
            "K_s": K_s}
