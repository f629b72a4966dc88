"""Figures of merit computed from recorded signals (pure numpy/scipy).

* :func:`tracking` — RMS and maximum tracking error;
* :func:`noise` — standard deviation of a residual (output noise);
* :func:`frf_estimate` — frequency response from an excitation (chirp) and the
  response, by the empirical transfer function (ratio of FFTs) or by the H1
  estimator ``Pxy/Pxx`` (Welch-averaged cross spectra);
* :func:`frf_bandwidth` — the -3 dB point of an estimated FRF and its phase there;
* :func:`rendered_stiffness` — least-squares slope of torque against angle;
* :func:`decay` — log decrement, decay ratio and damping ratio from successive
  extrema of a decaying oscillation.

All functions take plain arrays sampled on a uniform grid and return floats or
small frozen dataclasses with an ``as_dict`` for ``metrics.json``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import signal as _signal

from sea_fmu.core.errors import SeaFmuError

__all__ = ["MetricError", "TrackingFigures", "FrfEstimate", "Stiffness", "Decay",
           "tracking", "noise", "frf_estimate", "frf_bandwidth", "rendered_stiffness",
           "decay", "overshoot_zeta", "select"]


class MetricError(SeaFmuError, ValueError):
    """A metric cannot be computed from the data given (too short, no excitation...)."""


def _arrays(*arrays: np.ndarray) -> list[np.ndarray]:
    out = [np.asarray(a, dtype=float).ravel() for a in arrays]
    n = out[0].size
    for a in out[1:]:
        if a.size != n:
            raise MetricError(f"signals have different lengths ({n} and {a.size})")
    return out


def select(t: np.ndarray, after: float | None = None, until: float | None = None) -> np.ndarray:
    """Boolean mask of the samples with ``after <= t <= until`` (either bound optional)."""
    t = np.asarray(t, dtype=float)
    mask = np.ones(t.shape, dtype=bool)
    if after is not None:
        mask &= t >= after - 1e-12
    if until is not None:
        mask &= t <= until + 1e-12
    return mask


def _sample_time(t: np.ndarray) -> float:
    if t.size < 2:
        raise MetricError("need at least two samples")
    dt = np.diff(t)
    h = float(np.median(dt))
    if not h > 0 or np.max(np.abs(dt - h)) > 1e-6 * h:
        raise MetricError("samples are not uniformly spaced in time")
    return h


@dataclass(frozen=True)
class TrackingFigures:
    """Tracking error ``e = reference - output`` over the selected window.

    Attributes
    ----------
    rms_error, max_error : float
        RMS and maximum absolute error [unit of the signal].
    rms_reference : float
        RMS of the reference [unit].
    relative_rms : float
        ``rms_error / rms_reference`` [1] (``nan`` if the reference is zero).
    n_samples : int
        Samples in the window.
    """

    rms_error: float
    max_error: float
    rms_reference: float
    relative_rms: float
    n_samples: int

    def as_dict(self) -> dict:
        return asdict(self)


def tracking(reference: np.ndarray, output: np.ndarray) -> TrackingFigures:
    """RMS and maximum of ``reference - output``.

    Examples
    --------
    >>> import numpy as np
    >>> f = tracking(np.ones(4), np.array([1.0, 1.0, 0.0, 1.0]))
    >>> (f.rms_error, f.max_error)
    (0.5, 1.0)
    """
    r, y = _arrays(reference, output)
    if r.size == 0:
        raise MetricError("no samples in the window")
    e = r - y
    rms_e = float(np.sqrt(np.mean(e * e)))
    rms_r = float(np.sqrt(np.mean(r * r)))
    return TrackingFigures(rms_e, float(np.max(np.abs(e))), rms_r,
                           rms_e / rms_r if rms_r > 0 else math.nan, int(r.size))


def noise(signal: np.ndarray, reference: np.ndarray | None = None, t: np.ndarray | None = None,
          frequency: float | None = None) -> float:
    """Standard deviation of the residual of ``signal``.

    Parameters
    ----------
    signal : array_like
        The noisy signal.
    reference : array_like, optional
        Subtracted first.
    t : array_like, optional
        Times [s] (needed with ``frequency``).
    frequency : float, optional
        If given, the least-squares fit ``c + a sin(2 pi f t) + b cos(2 pi f t)``
        is removed (the deterministic response to a sinusoidal reference);
        otherwise the least-squares line (mean and drift).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(1000) * 1e-3
    >>> x = 0.5 * np.sin(2 * np.pi * 2 * t) + 0.01 * np.where(np.arange(1000) % 2, 1.0, -1.0)
    >>> round(noise(x, t=t, frequency=2.0), 6)
    0.01
    """
    (x,) = _arrays(signal)
    if x.size < 4:
        raise MetricError("need at least four samples")
    if reference is not None:
        x, r = _arrays(x, reference)
        x = x - r
    if frequency is not None:
        if t is None:
            raise MetricError("removing a sinusoid needs the times t")
        (tt,) = _arrays(t)
        w = 2.0 * np.pi * frequency * tt
        A = np.column_stack([np.ones_like(tt), np.sin(w), np.cos(w)])
    else:
        k = np.arange(x.size, dtype=float)
        A = np.column_stack([np.ones_like(k), k])
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    return float(np.std(x - A @ coef))


@dataclass(frozen=True)
class FrfEstimate:
    """An estimated frequency response ``H(j 2 pi f)``.

    Attributes
    ----------
    f : numpy.ndarray
        Frequencies [Hz].
    H : numpy.ndarray
        Complex response (output unit per input unit).
    coherence : numpy.ndarray or None
        Magnitude-squared coherence (H1 estimator only).
    method : str
        ``"etfe"`` or ``"h1"``.
    """

    f: np.ndarray
    H: np.ndarray
    coherence: np.ndarray | None
    method: str

    @property
    def magnitude_db(self) -> np.ndarray:
        return 20.0 * np.log10(np.abs(self.H))

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase [deg], anchored so the first point is in (-180, 180]."""
        return np.degrees(np.unwrap(np.angle(self.H)))


def frf_estimate(t: np.ndarray, u: np.ndarray, y: np.ndarray, f_min: float, f_max: float,
                 method: str = "etfe", nperseg: int | None = None,
                 min_excitation: float = 0.01) -> FrfEstimate:
    """Estimate ``H = Y/U`` from an excitation ``u`` and a response ``y``.

    Parameters
    ----------
    t, u, y : array_like
        Uniformly sampled time [s], input and output.
    f_min, f_max : float
        Band of the excitation [Hz]; the estimate is returned inside it only.
    method : {"etfe", "h1"}
        ``"etfe"``: ratio of the FFTs of the whole (mean-free) records, the
        empirical transfer function estimate; exact for a linear system whose
        record starts and ends at rest, and the natural choice for a single
        sweep. ``"h1"``: ``Pxy/Pxx`` from :func:`scipy.signal.csd` and
        :func:`scipy.signal.welch` (Hann windows, 50 % overlap), with coherence;
        robust to output noise.
    nperseg : int, optional
        Welch segment length (H1 only; default: a quarter of the record, at
        least 256 samples).
    min_excitation : float
        Bins where the input spectrum (magnitude for ETFE, power for H1) is
        below this fraction of its peak are dropped: there is no excitation
        there and the ratio is meaningless.

    Returns
    -------
    FrfEstimate

    Raises
    ------
    MetricError
        If the record is too short or the band holds no excited bin.
    """
    t, u, y = _arrays(t, u, y)
    h = _sample_time(t)
    if not 0 <= f_min < f_max:
        raise MetricError(f"need 0 <= f_min < f_max, got {f_min:g}, {f_max:g}")
    u = u - np.mean(u)
    y = y - np.mean(y)
    coh = None
    if method == "etfe":
        U = np.fft.rfft(u)
        Y = np.fft.rfft(y)
        f = np.fft.rfftfreq(u.size, h)
        level = np.abs(U)
    elif method == "h1":
        if nperseg is None:
            nperseg = max(256, u.size // 4)
        nperseg = min(int(nperseg), u.size)
        f, Pxy = _signal.csd(u, y, fs=1.0 / h, nperseg=nperseg)
        _, Pxx = _signal.welch(u, fs=1.0 / h, nperseg=nperseg)
        _, Pyy = _signal.welch(y, fs=1.0 / h, nperseg=nperseg)
        U, Y = Pxx, Pxy
        level = Pxx
        with np.errstate(divide="ignore", invalid="ignore"):
            coh = np.abs(Pxy) ** 2 / (Pxx * Pyy)
    else:
        raise MetricError(f"method: must be 'etfe' or 'h1', got {method!r}")
    band = (f >= f_min) & (f <= f_max) & (f > 0)
    if not np.any(band):
        raise MetricError(f"no frequency bin in [{f_min:g}, {f_max:g}] Hz "
                          f"(resolution {f[1] if f.size > 1 else math.nan:g} Hz)")
    peak = np.max(level[f > 0]) if np.any(f > 0) else 0.0
    keep = band & (level >= min_excitation * peak) if peak > 0 else band & False
    if not np.any(keep):
        raise MetricError("the input has no excitation in the band")
    H = Y[keep] / U[keep]
    return FrfEstimate(f[keep], H, None if coh is None else coh[keep], method)


def frf_bandwidth(f: np.ndarray, H: np.ndarray, reference_gain: float | None = None,
                  ) -> tuple[float, float, float]:
    """The -3 dB bandwidth of an estimated FRF and the phase there.

    The first frequency where ``|H|`` falls below ``reference_gain / sqrt(2)``,
    interpolated linearly in (log f, dB) between the bracketing bins; the phase
    (unwrapped from the lowest bin) is interpolated the same way.

    Parameters
    ----------
    f, H : array_like
        Frequencies [Hz] (increasing) and complex response.
    reference_gain : float, optional
        Low-frequency gain the -3 dB level is taken from; default ``|H|`` at the
        lowest bin.

    Returns
    -------
    f_b : float
        Bandwidth [Hz] (``nan`` if ``|H|`` never falls below the level: the band
        does not reach the bandwidth, nothing is extrapolated).
    phase_deg : float
        Phase at ``f_b`` [deg] (``nan`` likewise).
    reference_gain : float
        The gain used.
    """
    f = np.asarray(f, dtype=float)
    H = np.asarray(H, dtype=complex)
    if f.size == 0:
        raise MetricError("empty frequency response")
    mag = np.abs(H)
    ref = float(mag[0]) if reference_gain is None else float(reference_gain)
    level = ref / math.sqrt(2.0)
    below = np.nonzero(mag < level)[0]
    if below.size == 0 or below[0] == 0:
        return math.nan, math.nan, ref
    i = int(below[0])
    db = 20.0 * np.log10(mag[i - 1:i + 1])
    target = 20.0 * math.log10(level)
    lf = np.log(f[i - 1:i + 1])
    w = (db[0] - target) / (db[0] - db[1])
    f_b = float(np.exp(lf[0] + w * (lf[1] - lf[0])))
    ph = np.degrees(np.unwrap(np.angle(H[:i + 1])))
    phase = float(ph[i - 1] + w * (ph[i] - ph[i - 1]))
    return f_b, phase, ref


@dataclass(frozen=True)
class Stiffness:
    """Least-squares fit ``tau = -K phi + c``.

    Attributes
    ----------
    K : float
        Rendered stiffness, minus the slope [N.m/rad].
    intercept : float
        ``c`` [N.m].
    r2 : float
        Coefficient of determination of the line [1].
    """

    K: float
    intercept: float
    r2: float

    def as_dict(self) -> dict:
        return asdict(self)


def rendered_stiffness(angle: np.ndarray, torque: np.ndarray) -> Stiffness:
    """Rendered stiffness ``K = -d tau / d phi`` by least squares.

    Examples
    --------
    >>> import numpy as np
    >>> phi = np.linspace(-1, 1, 11)
    >>> round(rendered_stiffness(phi, 0.5 - 0.03 * phi).K, 12)
    0.03
    """
    x, y = _arrays(angle, torque)
    if x.size < 2 or np.ptp(x) == 0:
        raise MetricError("the angle does not vary: no stiffness can be fitted")
    A = np.column_stack([x, np.ones_like(x)])
    (slope, c), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - (slope * x + c)
    ss = float(np.sum((y - np.mean(y)) ** 2))
    r2 = 1.0 - float(np.sum(res * res)) / ss if ss > 0 else math.nan
    return Stiffness(float(-slope), float(c), r2)


@dataclass(frozen=True)
class Decay:
    """Decay of an oscillation from its successive extrema.

    Attributes
    ----------
    log_decrement : float
        ``delta = ln(A_k / A_{k+1})`` per period [1] (``nan`` if no oscillation).
    decay_ratio : float
        ``A_{k+1} / A_k = exp(-delta)`` per period [1].
    damping_ratio : float
        ``zeta = delta / sqrt(4 pi^2 + delta^2)`` [1] (``nan`` if no oscillation).
    damping_ratio_min : float
        A lower bound on ``zeta``: ``damping_ratio`` if measured; without a
        second swing above the noise floor, the ``zeta`` whose half-cycle
        overshoot ``exp(-pi zeta / sqrt(1 - zeta^2))`` equals the threshold.
    frequency_hz : float
        Damped frequency from the spacing of the extrema [Hz].
    n_extrema : int
        Extrema used.
    first_amplitude : float
        The first half-cycle swing (peak to next extremum) [unit].
    extrema_t, extrema_x : tuple of float
        The extrema used (for plots; not in :meth:`as_dict`).
    """

    log_decrement: float
    decay_ratio: float
    damping_ratio: float
    damping_ratio_min: float
    frequency_hz: float
    n_extrema: int
    first_amplitude: float
    extrema_t: tuple[float, ...] = field(default=(), repr=False)
    extrema_x: tuple[float, ...] = field(default=(), repr=False)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("extrema_t")
        d.pop("extrema_x")
        return d


def overshoot_zeta(ratio: float) -> float:
    """Damping ratio whose half-cycle overshoot ``exp(-pi z / sqrt(1 - z^2))`` is ``ratio``."""
    if not 0 < ratio < 1:
        raise MetricError(f"overshoot ratio must be in (0, 1), got {ratio!r}")
    a = math.log(ratio) / math.pi
    return float(-a / math.sqrt(1.0 + a * a))


def _refine(t: np.ndarray, x: np.ndarray, i: int) -> tuple[float, float]:
    """Parabolic interpolation of an extremum at sample ``i``."""
    if i <= 0 or i >= x.size - 1:
        return float(t[i]), float(x[i])
    y0, y1, y2 = x[i - 1], x[i], x[i + 1]
    den = y0 - 2.0 * y1 + y2
    if den == 0:
        return float(t[i]), float(y1)
    p = 0.5 * (y0 - y2) / den
    h = t[i + 1] - t[i]
    return float(t[i] + p * h), float(y1 - 0.25 * (y0 - y2) * p)


def decay(t: np.ndarray, x: np.ndarray, threshold: float = 0.02,
          max_extrema: int = 12) -> Decay:
    """Log decrement and damping ratio of a decaying oscillation.

    The extrema (alternating maxima and minima) of ``x`` are located and
    refined by parabolic interpolation; the half-cycle swings
    ``d_i = |x(e_{i+1}) - x(e_i)|`` do not depend on the equilibrium value and,
    for ``x = c + A exp(-sigma t) sin(w t + phi)``, fall by ``exp(-delta/2)``
    per half cycle exactly. ``delta`` is twice minus the slope of the
    least-squares line of ``ln d_i`` against ``i``.

    A response with fewer than two swings above ``threshold`` times the first
    (over- or nearly critically damped) has no measurable decrement: the result
    then holds ``nan`` for ``delta`` and ``zeta`` and the lower bound on
    ``zeta`` that the threshold implies.

    Parameters
    ----------
    t, x : array_like
        Time [s] and the oscillating signal, starting at or after the excitation.
    threshold : float
        Swings below this fraction of the first one are not used (noise floor).
    max_extrema : int
        At most this many extrema are used.

    Raises
    ------
    MetricError
        If the signal has no extremum at all (it does not move or only drifts).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 3, 1e-3)
    >>> zeta, wn = 0.1, 2 * np.pi * 3
    >>> x = np.exp(-zeta * wn * t) * np.cos(wn * np.sqrt(1 - zeta**2) * t)
    >>> round(decay(t, x).damping_ratio, 6)
    0.1
    """
    t, x = _arrays(t, x)
    if x.size < 5:
        raise MetricError("need at least five samples")
    sign = np.sign(np.diff(x))
    nz = np.nonzero(sign)[0]
    if nz.size == 0:
        raise MetricError("the signal does not move")
    # carry the last non-zero slope over flat stretches (quantised signals)
    idx = np.maximum.accumulate(np.where(sign != 0, np.arange(sign.size), 0))
    filled = sign[idx]
    filled[:nz[0]] = sign[nz[0]]
    turn = np.nonzero(filled[1:] != filled[:-1])[0] + 1
    ext = [_refine(t, x, int(i)) for i in turn]
    if not ext:
        raise MetricError("the signal has no extremum: no oscillation to measure")
    te = np.array([e[0] for e in ext])
    xe = np.array([e[1] for e in ext])
    swings = np.abs(np.diff(xe))
    if swings.size:
        keep = swings >= threshold * swings[0]
        stop = int(np.argmin(keep)) if not np.all(keep) else swings.size
        swings = swings[:min(stop, max_extrema - 1)]
    if swings.size < 2:
        # the swing after the first one is below the floor: overshoot < threshold
        first = float(swings[0]) if swings.size else float(abs(xe[0] - x[-1]))
        return Decay(math.nan, math.nan, math.nan, overshoot_zeta(threshold), math.nan,
                     int(min(len(ext), 2)), first, tuple(te[:2]), tuple(xe[:2]))
    k = np.arange(swings.size, dtype=float)
    slope = float(np.polyfit(k, np.log(swings), 1)[0])
    delta = -2.0 * slope
    used = swings.size + 1
    period = 2.0 * float(np.mean(np.diff(te[:used])))
    zeta = delta / math.sqrt(4.0 * math.pi ** 2 + delta ** 2)
    return Decay(delta, math.exp(-delta), zeta, zeta, 1.0 / period, used, float(swings[0]),
                 tuple(te[:used]), tuple(xe[:used]))
