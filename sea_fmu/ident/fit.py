"""Output-error fit of the sampled plant model to a record, with confidence intervals.

The model (:mod:`.model`) is simulated from the recorded command and compared with each
recorded output; a Levenberg-Marquardt search (:func:`levenberg_marquardt`) adjusts the
free parameters:

* the physical ones as ``log(theta / theta_0)`` (they span five decades; relative steps
  condition the problem) within :data:`SEARCH_SPAN`, the delay as ``T_d / h`` in
  ``[0, max_delay_samples(h)]``, starting from :data:`DELAY_STARTS`;
* a constant offset per output (the sensor's zero, the rest torque) is removed from the
  residual in closed form (variable projection: the residual minus its mean);
* each output's residual is divided by its noise level ``sigma_c``, estimated from the
  residuals of the previous pass (iteratively reweighted: the maximum-likelihood weights of
  Gaussian noise of unknown variance per output). A noise-free output (a model's winch
  angle) would get an infinite weight; ``sigma_c`` is floored at :data:`PRECISION` times
  the output's RMS (why that value: see there).

The covariance of the estimate is ``s^2 (J^T J)^-1`` with the weighted Jacobian ``J`` at
the solution and ``s^2`` the weighted residual variance, at least 1 (``dof = samples -
parameters - offsets``); 95 % intervals use Student's t. Physical parameters get ``theta
exp(+-t se)`` (the interval of the log), the delay ``T_d +- t se`` (clipped at 0).

The output error is consistent in closed loop too: the residual at the true parameters is
the sensor noise, and the simulated outputs depend only on past commands (the sampled
plant has no feedthrough), which the present noise sample has not yet influenced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

from sea_fmu.core.params import T_D_MAX

from .data import MODEL_ASSUMES, MOTOR_OUTPUTS, IdentificationError, Record
from .model import PHYSICAL, coefficients, response, sampled, simulate

__all__ = ["Fit", "output_error_fit", "check_residuals", "PRECISION", "MAX_DELAY_SAMPLES",
           "CONFIDENCE", "RESIDUAL_LAGS"]

#: Relative floor of each output's noise level. The sampled model reproduces the plant's
#: RK4 integration to about 1e-9 of the signal, but a noise-free output weighted by its
#: own rounding would let the rounding of the finite-difference Jacobian pose as
#: information (measured: at 1e-4 the interval of K_s from the noisy torque came out half
#: the width of the plain regression tau_L_meas ~ K_s phi_A; at 1e-3 and 1e-2 both agree).
PRECISION = 1e-3
#: Largest input delay searched, in samples of the record.
MAX_DELAY_SAMPLES = 50
#: Starting delays of the search [samples] (the best start is refined).
DELAY_STARTS = (0.0,)
#: Search range of each physical parameter around its starting value, as ``|log|``
#: (a factor of 1000 either way); an estimate at the edge is reported as not determined.
SEARCH_SPAN = float(np.log(1e3))
#: Level of the confidence intervals.
CONFIDENCE = 0.95
#: Lags of the command (samples) against which the residual of a motor-side output is
#: tested (:func:`check_residuals`): 20 ms at 1 kHz, beyond the largest servo time
#: constant's share of a step response that a sampling error distorts.
RESIDUAL_LAGS = 20
#: A residual is "explained by the command" if the share of its variance that the lagged
#: commands explain exceeds this many times the share chance gives (lags / samples)...
RESIDUAL_SIGNIFICANCE = 10.0


def max_delay_samples(h: float) -> float:
    """Largest delay searched [samples]: :data:`MAX_DELAY_SAMPLES`, at most ``T_D_MAX``
    (the largest delay a plant or controller accepts)."""
    return float(min(MAX_DELAY_SAMPLES, T_D_MAX / h))


@dataclass(frozen=True)
class Fit:
    """The outcome of :func:`output_error_fit` (all values SI)."""

    parameters: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    free: tuple[str, ...]
    fixed: dict[str, float]
    sigma: dict[str, float]
    nrmse: dict[str, float]
    offsets: dict[str, float]
    covariance: np.ndarray
    correlation: np.ndarray
    coefficients: dict[str, float]
    coefficient_intervals: dict[str, tuple[float, float]]
    simulated: dict[str, np.ndarray]
    dof: int
    cost: float
    nfev: int
    start: dict[str, float]
    h: float


def identifiable_free(channels: set[str], free: list[str]) -> None:
    """Refuse a set of free parameters the outputs cannot separate.

    From the torque alone, and from the winch angle or speed alone, only four
    combinations of the five physical parameters are identifiable; with both the fifth
    (``K_s``, the gain from the winch angle to the torque) separates.
    """
    phys = [n for n in free if n in PHYSICAL]
    both = "tau_L" in channels and any(c in channels for c in MOTOR_OUTPUTS)
    if len(phys) == len(PHYSICAL) and not both:
        have = "the torque" if "tau_L" in channels else "the winch angle/speed"
        raise IdentificationError(
            "K_s", f"from {have} alone only four combinations of J_A, b_f, K_pv, K_iv, K_s "
            "are identifiable (the coefficients of P(s)); fix one of them, K_s from the "
            "spring's datasheet by default (--fix K_s=VALUE), or record the torque and "
            "phi_A/omega_A together")


def output_error_fit(rec: Record, initial: dict[str, float], fixed: dict[str, float],
        delay: float | None = None) -> Fit:
    """Fit the model to ``rec``.

    Parameters
    ----------
    rec : Record
        The checked record.
    initial : dict
        Starting values of the five physical parameters (SI).
    fixed : dict
        Parameters held at the given value (any of :data:`~.model.PHYSICAL` and ``T_d``).
    delay : float, optional
        Starting delay [s]; by default a few starts from 0 to 4 samples are tried.

    Raises
    ------
    IdentificationError
        If the outputs cannot separate the free parameters, or the data leave a
        combination undetermined (singular information matrix).
    """
    free = [n for n in PHYSICAL if n not in fixed] + ([] if "T_d" in fixed else ["T_d"])
    if not free:
        raise IdentificationError("fixed", "every parameter is fixed; nothing to identify")
    identifiable_free(set(rec.outputs), free)
    base = {n: float(fixed.get(n, initial[n])) for n in PHYSICAL}
    h = rec.h
    channels = list(rec.outputs)
    rms = {c: float(np.std(rec.outputs[c])) for c in channels}
    n = rec.n
    sigma = dict(rms)
    k_d = free.index("T_d") if "T_d" in free else None

    def unpack(x):
        p = dict(base)
        for i, n in enumerate(free):
            if n != "T_d":
                p[n] = base[n] * np.exp(x[i])
        T_d = float(fixed.get("T_d", 0.0)) if k_d is None else float(x[k_d]) * h
        return p, T_d

    def residual(x, sig, out=None):
        # in place, one output at a time: the record and the Jacobian are the memory
        p, T_d = unpack(x)
        s = sampled(p, T_d, h)
        out = np.empty(len(channels) * n) if out is None else out
        for i, c in enumerate(channels):
            seg = response(s, c, rec.u, out[i * n:(i + 1) * n])
            np.subtract(rec.outputs[c], seg, out=seg)
            seg -= seg.mean()
            seg /= sig[c]
        return out

    lo = np.full(len(free), -SEARCH_SPAN)
    hi = np.full(len(free), SEARCH_SPAN)
    if k_d is not None:
        lo[k_d], hi[k_d] = 0.0, max_delay_samples(h)

    def solve(x0, sig, tight):
        return levenberg_marquardt(lambda z, out=None: residual(z, sig, out), x0, lo, hi,
                                   max_iter=50 if tight else 15,
                                   rtol=1e-9 if tight else 1e-6)

    starts = [float(delay) / h] if delay is not None else list(DELAY_STARTS)
    best = None
    for d0 in starts if k_d is not None else [0.0]:
        x0 = np.zeros(len(free))
        if k_d is not None:
            x0[k_d] = min(d0, 0.5 * max_delay_samples(h))
        sol = solve(x0, sigma, tight=False)
        if best is None or sol.cost < best.cost:
            best = sol
    x = best.x
    nfev = best.nfev
    for _ in range(6):                      # reweight: sigma_c from the residuals, refit
        r = residual(x, {c: 1.0 for c in channels})
        new = {c: max(float(np.sqrt(np.mean(r[i * rec.n:(i + 1) * rec.n] ** 2))),
                      PRECISION * rms[c]) for i, c in enumerate(channels)}
        del r
        settled = all(abs(np.log(new[c] / sigma[c])) < 1e-3 for c in channels)
        sigma = new
        sol = solve(x, sigma, tight=True)
        nfev += sol.nfev
        x = sol.x
        if settled:
            break
    return _summary(rec, x, free, fixed, base, sigma, rms, residual, unpack, channels,
                    nfev)


def _sumsq(r: np.ndarray) -> float:
    """``sum(r**2)`` without BLAS (a threaded ``ddot`` can be 100 times slower on a busy
    machine than this loop) and without a temporary copy of ``r``."""
    return float(np.einsum("i,i->", r, r))


@dataclass(frozen=True)
class _Solution:
    x: np.ndarray
    cost: float
    nfev: int


def levenberg_marquardt(fun, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                        max_iter: int = 100, rtol: float = 1e-14) -> _Solution:
    """Minimise ``|fun(x)|^2`` in the box ``lo <= x <= hi`` (Levenberg-Marquardt).

    Marquardt's diagonal scaling, steps clipped to the box, central-difference Jacobian.
    Written here instead of :func:`scipy.optimize.least_squares` because that one's
    trust-region solver spends most of its time on the SVD of the full (samples x
    parameters) Jacobian; the normal equations are a 6 x 6 system.
    """
    x = np.clip(np.asarray(x0, dtype=float), lo, hi)
    cost = _sumsq(fun(x))       # no residual is kept past its use: they are 2 columns each
    nfev = 1
    mu = 1e-3
    for _ in range(max_iter):
        r, J = _jacobian(fun, x, lo, hi)
        nfev += 2 * x.size
        g = J @ r
        H = J @ J.T
        del J, r
        d = np.maximum(np.diag(H), 1e-300)
        while True:
            try:
                dx = np.linalg.solve(H + mu * np.diag(d), -g)
            except np.linalg.LinAlgError:
                dx = np.zeros_like(x)
            xn = np.clip(x + dx, lo, hi)
            cn = _sumsq(fun(xn))
            nfev += 1
            if cn <= cost:
                break
            mu *= 4.0
            if mu > 1e12:
                return _Solution(x, cost / 2, nfev)
        mu = max(mu / 3.0, 1e-12)
        step = float(np.max(np.abs(xn - x)))
        gain = cost - cn
        x, cost = xn, cn
        if gain <= rtol * cost or step < 1e-10:
            break
    return _Solution(x, cost / 2, nfev)


def _jacobian(fun, x, lo, hi):
    """``(fun(x), J^T)``: central differences of ``fun`` at ``x`` (one-sided at a bound).

    The Jacobian is returned transposed, one row per parameter, each row written in
    place by ``fun(z, out=row)``: besides ``J`` itself one residual of scratch.
    """
    f0 = fun(x)
    J = np.empty((x.size, f0.size))
    scratch = np.empty(f0.size)
    for i in range(x.size):
        step = 1e-5 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += step
        xm[i] -= step
        row = J[i]
        if xm[i] < lo[i]:
            fun(xp, out=row)
            row -= f0
            row /= step
        elif xp[i] > hi[i]:
            fun(xm, out=row)
            np.subtract(f0, row, out=row)
            row /= step
        else:
            fun(xp, out=row)
            row -= fun(xm, out=scratch)
            row /= 2 * step
    return f0, J


def _summary(*args) -> Fit:
    """:func:`_summarise`, where an undetermined estimate's interval may overflow to inf
    (reported as not determined, not as a warning)."""
    with np.errstate(over="ignore"):
        return _summarise(*args)


def _summarise(rec, x, free, fixed, base, sigma, rms, residual, unpack, channels,
               nfev) -> Fit:
    lo = np.array([0.0 if n == "T_d" else -SEARCH_SPAN for n in free])
    hi = np.array([max_delay_samples(rec.h) if n == "T_d" else SEARCH_SPAN for n in free])
    r, J = _jacobian(lambda z, out=None: residual(z, sigma, out), x, lo, hi)
    dof = r.size - len(free) - len(channels)
    # the weights are the noise levels, floored at PRECISION: below the floor the residual
    # is the model's own rounding, not noise, and does not narrow the intervals further
    s2 = max(_sumsq(r) / max(dof, 1), 1.0)
    info = J @ J.T
    del J, r
    w, V = np.linalg.eigh(info)
    if not w[0] > 1e-12 * w[-1]:
        comb = " + ".join(f"{v:+.2f} {n}" for v, n in zip(V[:, 0], free, strict=True)
                          if abs(v) > 0.1)
        raise IdentificationError("data", f"do not determine the parameters: the combination "
                                  f"{comb} (log scale) is not excited (information matrix "
                                  f"singular, eigenvalue ratio {w[0] / w[-1]:.2g}); excite "
                                  "more frequencies, or fix a parameter")
    cov = s2 * np.linalg.inv(info)
    se = np.sqrt(np.diag(cov))
    tq = float(student_t.ppf(0.5 + CONFIDENCE / 2, max(dof, 1)))
    p, T_d = unpack(x)
    params = {n: float(p[n]) for n in PHYSICAL}
    params["T_d"] = T_d
    intervals = {}
    for i, n in enumerate(free):
        if n == "T_d":
            intervals[n] = (max(T_d - tq * se[i] * rec.h, 0.0), T_d + tq * se[i] * rec.h)
        else:
            intervals[n] = (params[n] * float(np.exp(-tq * se[i])),
                            params[n] * float(np.exp(tq * se[i])))
    for n, v in fixed.items():
        params[n] = float(v)
        intervals[n] = (float(v), float(v))
    coef = coefficients(params)
    # delta method on log(coefficient) with respect to the free (log) parameters
    G = np.empty((len(coef), len(free)))
    for i in range(len(free)):
        step = 1e-6
        xp = x.copy()
        xp[i] += step
        cp = coefficients(unpack(xp)[0])
        G[:, i] = [(np.log(cp[k]) - np.log(coef[k])) / step for k in coef]
    cse = np.sqrt(np.einsum("ij,jk,ik->i", G, cov, G))
    cint = {k: (coef[k] * float(np.exp(-tq * s)), coef[k] * float(np.exp(tq * s)))
            for k, s in zip(coef, cse, strict=True)}
    sim = simulate(params, T_d, rec.u, rec.h, tuple(channels))
    nrmse, offsets, full = {}, {}, {}
    for c in channels:
        res = rec.outputs[c] - sim[c]
        offsets[c] = float(res.mean())
        full[c] = sim[c] + offsets[c]
        e = rec.outputs[c] - full[c]
        nrmse[c] = float(np.sqrt(np.mean(e ** 2)) / rms[c])
    d = np.sqrt(np.diag(cov))
    corr = cov / np.outer(d, d)
    return Fit(params, intervals, tuple(free), dict(fixed), dict(sigma), nrmse, offsets, cov,
               corr, coef, cint, full, dof, s2, nfev, dict(base), rec.h)


def check_residuals(rec: Record, fit: Fit) -> None:
    """Refuse a fit whose motor-side residual is explained by the command: the record is
    not what the model assumes (typically steps missing from it).

    The winch angle and speed are not fed back (the controller reads the torque), so at
    the true model their residual is sensor noise independent of the command, closed
    loop or not; a residual that the commands of the last :data:`RESIDUAL_LAGS` samples
    predict is model error. Refused when the share of the residual's variance they
    explain is :data:`RESIDUAL_SIGNIFICANCE` times what chance gives *and* that part's
    RMS exceeds :data:`PRECISION` of the output's RMS (the fit's own floor; a record
    made by the model itself leaves 1e-5 of it, the plant's integration error).
    Measured: a run recorded every second step leaves 1.1e-2 in phi_A (share 0.8); every
    step, 1e-9 (noisy torque loop) and 6e-6 (noise-free). The torque is not tested:
    its noise is fed back into the command, so its residual correlates with it anyway.

    Raises
    ------
    IdentificationError
        Naming the output's column, the share and the level.
    """
    u = rec.u
    n, K = u.size, min(RESIDUAL_LAGS, max(u.size // 10, 1))
    # normal equations of e ~ sum_k c_k u[n - k], from correlations (no n x K matrix)
    acf = np.array([float(u[k:] @ u[:n - k]) for k in range(K)])
    R = acf[np.abs(np.subtract.outer(np.arange(K), np.arange(K)))]
    for c in rec.outputs:
        if c not in MOTOR_OUTPUTS:
            continue
        e = rec.outputs[c] - fit.simulated[c]
        ee = float(e @ e)
        if not ee > 0:
            continue
        r = np.array([float(e[k:] @ u[:n - k]) for k in range(K)])
        try:
            explained = float(r @ np.linalg.solve(R, r))
        except np.linalg.LinAlgError:
            continue
        share = explained / ee
        level = np.sqrt(max(explained, 0.0) / n) / max(float(np.std(rec.outputs[c])), 1e-300)
        if share > RESIDUAL_SIGNIFICANCE * K / n and level > PRECISION:
            held = ", ".join(f"{k} = {v:.6g}" for k, v in fit.fixed.items())
            raise IdentificationError(rec.columns[c], f"the fitted model leaves a residual "
                                      f"that the command explains ({100 * share:.0f} % of "
                                      f"its variance, {level:.2g} of the output's RMS; at "
                                      f"most {PRECISION:g} allowed): the model does not "
                                      f"describe the record, so its estimates would be "
                                      f"biased. Either the record is not what the model "
                                      f"assumes ({MODEL_ASSUMES}; was it recorded every "
                                      f"step, not decimated or resampled?) or a value held "
                                      f"fixed is off ({held or 'none fixed'}; free it)")
