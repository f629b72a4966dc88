"""Metric ``frf``: a frequency response estimate, its -3 dB bandwidth, and the design's G1.

The estimate is the empirical transfer function (ratio of FFTs) or the H1
estimator ``Pxy/Pxx`` (Welch-averaged cross spectra) of an excitation (a chirp)
and the response.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from sea_fmu.analysis.metrics.base import (
    Context,
    Finite,
    Grid,
    MetricError,
    MetricSpec,
    VarRef,
    WindowedStream,
    _arrays,
    _sample_time,
    fmt,
)

__all__ = ["Spec", "FrfEstimate", "frf_estimate", "frf_bandwidth", "theory_design",
           "compute", "summary", "Stream", "NOT_REACHED", "bandwidth_text"]

KIND = "frf"
#: The unit of each figure (:func:`.base.unit_of`; frequencies and phases by their names).
UNITS = {"reference_gain": "output/input"}


class Spec(MetricSpec):
    """FRF estimate ``output/input`` in ``[f_min, f_max]`` Hz, its -3 dB bandwidth and phase.

    ``theory`` names a SeaController instance whose parameters give the design
    whose ``G1`` is drawn and reported beside the estimate.
    """

    kind: Literal["frf"]
    input: VarRef
    output: VarRef
    f_min: Annotated[Finite, Field(ge=0)]
    f_max: Annotated[Finite, Field(gt=0)]
    method: Literal["etfe", "h1"] = "etfe"
    nperseg: Annotated[int, Field(ge=16)] | None = None
    reference_gain: Annotated[Finite, Field(gt=0)] | None = None
    theory: str | None = None
    SIGNALS = ("input", "output")

    @model_validator(mode="after")
    def _band(self):
        if not self.f_max > self.f_min:
            raise ValueError(f"f_max ({self.f_max:g}) must exceed f_min ({self.f_min:g})")
        return self

    def instance_refs(self) -> dict[str, str]:
        return {"theory": self.theory} if self.theory is not None else {}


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
        from scipy import signal as _signal  # here: ~1 s of CPU to import, for H1 only

        f, Pxy = _signal.csd(u, y, fs=1.0 / h, nperseg=nperseg)
        _, Pxx = _signal.welch(u, fs=1.0 / h, nperseg=nperseg)
        _, Pyy = _signal.welch(y, fs=1.0 / h, nperseg=nperseg)
        U, Y = Pxx, Pxy
        level = Pxx
        with np.errstate(divide="ignore", invalid="ignore"):
            coh = np.abs(Pxy) ** 2 / (Pxx * Pyy)
    else:
        raise MetricError(f"method: must be 'etfe' or 'h1', got {method!r}")
    return _select_band(f, U, Y, level, coh, f_min, f_max, method, min_excitation)


def _select_band(f, U, Y, level, coh, f_min: float, f_max: float, method: str,
                 min_excitation: float = 0.01) -> FrfEstimate:
    """The estimate in the band, at the bins whose input ``level`` is excited."""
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


def theory_design(params: dict[str, Any]):
    """The torque design a SeaController with these parameters synthesises."""
    from sea_fmu.core.controller import ControllerConfig
    from sea_fmu.core.synthesis import design

    cfg = ControllerConfig.from_values(params)
    return design(cfg.structure, cfg.sea, cfg.weights, cfg.gains)


def compute(spec: Spec, data: np.ndarray, w: np.ndarray, context: Context
            ) -> tuple[dict[str, Any], Any]:
    """Figures of ``spec`` on the window ``w`` of a run's ``data``."""
    t = data["time"][w]
    est = frf_estimate(t, data[spec.input][w], data[spec.output][w], spec.f_min, spec.f_max,
                       spec.method, spec.nperseg)
    return _figures(spec, est, context)


def _figures(spec: Spec, est: FrfEstimate, context: Context) -> tuple[dict[str, Any], Any]:
    """Figures and plot data of an estimate."""
    f_b, ph_b, ref = frf_bandwidth(est.f, est.H, spec.reference_gain)
    out = {"kind": "frf", "input": spec.input, "output": spec.output, "method": est.method,
           "band_hz": [float(est.f[0]), float(est.f[-1])], "n_bins": int(est.f.size),
           "reference_gain": ref, "bandwidth_hz": f_b, "phase_at_bandwidth_deg": ph_b}
    if math.isnan(f_b):
        out["note"] = (f"|H| stays above -3 dB up to {est.f[-1]:.3g} Hz: the bandwidth "
                       f"lies beyond the excited band and is not extrapolated")
    extra = {"estimate": est, "theory": None}
    if spec.theory:
        from sea_fmu.analysis.loop import bandwidth

        des = theory_design(context.parameters(spec.theory))
        wb, phb = bandwidth(des.G1)
        Hth = des.G1(2j * np.pi * est.f)
        err_db = 20 * np.log10(np.abs(est.H) / np.abs(Hth))
        err_ph = np.degrees(np.angle(est.H / Hth))
        out["theory"] = {"transfer": "G1", "bandwidth_hz": wb / (2 * np.pi),
                         "phase_at_bandwidth_deg": phb,
                         "max_gain_error_db": float(np.max(np.abs(err_db))),
                         "max_phase_error_deg": float(np.max(np.abs(err_ph)))}
        extra["theory"] = des.G1
    return out, extra


#: The words for a -3 dB bandwidth the estimate does not reach in its band, in the
#: summary line and in the plot (``{f_max}``: the band's upper end [Hz]).
NOT_REACHED = "not reached in band (up to {f_max:.3g} Hz)"


def bandwidth_text(f: dict[str, Any]) -> str:
    """``-3 dB bandwidth 12.2 Hz, phase -85.0 deg`` or ``-3 dB bandwidth not reached in
    band (up to 5 Hz)`` from a run's ``frf`` figures."""
    bw = f.get("bandwidth_hz")
    if bw is None or math.isnan(bw):
        return "-3 dB bandwidth " + NOT_REACHED.format(f_max=f["band_hz"][-1])
    return (f"-3 dB bandwidth {fmt(bw)} Hz, phase "
            f"{fmt(f['phase_at_bandwidth_deg'], '.1f')} deg")


def summary(f: dict[str, Any], units: Mapping[str, str] | None = None) -> str:
    """The line ``sea-fmu run`` prints (frequencies [Hz] and phases [deg]: ``units`` not
    needed)."""
    th = f.get("theory") or {}
    text = bandwidth_text(f)
    if th:
        text += (f" (theory G1: {fmt(th['bandwidth_hz'])} Hz, "
                 f"{fmt(th['phase_at_bandwidth_deg'], '.1f')} deg)")
    return text


def _partial_dft(x: np.ndarray, start: int, n: int, k_max: int) -> np.ndarray:
    """Part of the ``n``-point DFT at bins ``1 .. k_max`` of the samples ``start ..
    start + L - 1`` (the rows of ``x``, each of length ``L``).

    ``X[k] = sum_j x[j] exp(-2 pi i k (start + j) / n)`` by Bluestein's algorithm
    (``k j = (k^2 + j^2 - (k - j)^2) / 2``: a convolution, done by FFT), every
    phase ``pi m^2 / n`` and ``2 pi k start / n`` reduced modulo ``2 pi`` in integers,
    so the result is as accurate as an FFT's however large ``k``, ``j`` and ``start``.
    """
    from scipy import fft as _fft

    L = x.shape[-1]
    k = np.arange(1, k_max + 1, dtype=np.int64)
    j = np.arange(L, dtype=np.int64)
    d = np.arange(1 - L + 1, k_max + 1, dtype=np.int64) if L > 0 else k

    def chirp(m):  # exp(-i pi m^2 / n), m^2 mod 2n exactly
        return np.exp(-1j * np.pi * ((m * m) % (2 * n)) / n)

    size = _fft.next_fast_len(L + k_max - 1)
    a = _fft.fft(x * chirp(j), size, axis=-1)
    b = _fft.fft(np.conj(chirp(d)), size)
    conv = _fft.ifft(a * b, axis=-1)[..., L - 1:L - 1 + k_max]
    shift = np.exp(-2j * np.pi * ((k * start) % n) / n)
    return conv * chirp(k) * shift


class Stream(WindowedStream):
    """:func:`frf_estimate` and :func:`compute`'s figures from a streaming pass.

    ``etfe``: the DFT of the whole window at its bins ``k / (n h)`` up to ``f_max``,
    summed chunk by chunk (:func:`_partial_dft`: each chunk's part by Bluestein's
    algorithm with the phases reduced exactly in integers, as accurate as an FFT); the
    mean of a record changes no bin but ``f = 0``, which is never used; the level
    below which bins are dropped is taken from the peak up to ``f_max`` (the
    whole-record estimate looks up to the Nyquist frequency). ``h1``: Welch's
    averages over the same Hann segments with 50 % overlap, one segment at a time.
    The sample time is the median spacing, as :func:`frf_estimate` takes it (from the
    counts of the few distinct spacings of the grid). Memory: the bins up to
    ``f_max`` (ETFE) or about two segments (H1: give ``nperseg`` for a long run, its
    default is a quarter of the window).
    """

    etfe_chunk = 1 << 16

    def __init__(self, spec: Spec, grid: Grid, context: Context | None = None):
        super().__init__(spec, grid, context)
        n = self.stop - self.first
        self.size = n
        self.h = grid.h * grid.k
        if spec.method == "etfe":
            self.k_max = min(n // 2, int(math.floor(spec.f_max * n * self.h + 1e-9)))
            self.U = np.zeros(max(self.k_max, 0), dtype=complex)
            self.Y = np.zeros_like(self.U)
        else:
            nperseg = spec.nperseg if spec.nperseg is not None else max(256, n // 4)
            self.nperseg = max(1, min(int(nperseg), n))
            self.hop = self.nperseg - self.nperseg // 2
            self.Pxy = self.Pxx = self.Pyy = None
            self.segments = 0
        self.bu: list[np.ndarray] = []
        self.by: list[np.ndarray] = []
        self.buffered = 0
        self.offset = 0          # window samples consumed (ETFE) / next segment start (H1)
        self.ref = None          # (u, y) of the first sample: subtracted (no bin but 0 moves)
        self.t_last = math.nan
        self.spacings: dict[float, int] = {}   # distinct row spacing -> count

    def take(self, block: np.ndarray) -> None:
        u = np.asarray(block[self.spec.input], dtype=float)
        y = np.asarray(block[self.spec.output], dtype=float)
        t = np.asarray(block["time"], dtype=float)
        if self.ref is None:
            self.ref = (float(u[0]), float(y[0]))
            dt = np.diff(t)
        else:
            dt = np.diff(np.concatenate([[self.t_last], t]))
        self.t_last = float(t[-1])
        for value, count in zip(*np.unique(dt, return_counts=True), strict=True):
            self.spacings[float(value)] = self.spacings.get(float(value), 0) + int(count)
        self.bu.append(u - self.ref[0])
        self.by.append(y - self.ref[1])
        self.buffered += u.size
        need = self.etfe_chunk if self.spec.method == "etfe" else self.nperseg
        if self.buffered >= need:
            self._drain(final=False)

    def _drain(self, final: bool) -> None:
        u, y = np.concatenate(self.bu), np.concatenate(self.by)
        if self.spec.method == "etfe":
            if self.k_max > 0:
                U, Y = _partial_dft(np.stack([u, y]), self.offset, self.size, self.k_max)
                self.U += U
                self.Y += Y
            self.offset += u.size
            self.bu, self.by, self.buffered = [], [], 0
            return
        L, start = self.nperseg, 0
        while u.size - start >= L:
            self._segment(u[start:start + L], y[start:start + L])
            start += self.hop
        self.bu, self.by = [u[start:]], [y[start:]]
        self.buffered = u.size - start

    def _segment(self, u: np.ndarray, y: np.ndarray) -> None:
        from scipy import signal as _signal  # imported by the first segment (cached after)

        fs = 1.0 / self.h   # the nominal spacing (the median's is known at the end only)
        L = self.nperseg
        self.f, pxy = _signal.csd(u, y, fs=fs, nperseg=L, noverlap=0)
        _, pxx = _signal.welch(u, fs=fs, nperseg=L, noverlap=0)
        _, pyy = _signal.welch(y, fs=fs, nperseg=L, noverlap=0)
        if self.Pxy is None:
            self.Pxy, self.Pxx, self.Pyy = pxy, pxx, pyy
        else:
            self.Pxy, self.Pxx, self.Pyy = self.Pxy + pxy, self.Pxx + pxx, self.Pyy + pyy
        self.segments += 1

    def _sample_time(self) -> float:
        """:func:`~.base._sample_time` of the window's times, from the spacings' counts."""
        values = sorted(self.spacings)
        counts = np.cumsum([self.spacings[v] for v in values])
        total = int(counts[-1])
        mid = [(total - 1) // 2, total // 2]   # the middle one or two of the sorted spacings
        h = float(np.mean([values[int(np.searchsorted(counts, m, side="right"))]
                           for m in mid]))
        if not h > 0 or max(abs(v - h) for v in values) > 1e-6 * h:
            raise MetricError("samples are not uniformly spaced in time")
        return h

    def estimate(self) -> FrfEstimate:
        """The estimate of the whole window."""
        spec = self.spec
        if self.size < 2 or self.n < 2:
            raise MetricError("need at least two samples")
        h = self._sample_time()
        if spec.method == "etfe":
            self.h = h
        self._drain(final=True)
        if spec.method == "etfe":
            f = np.arange(1, self.k_max + 1) * (1.0 / (self.size * self.h))  # as rfftfreq
            U, Y, level, coh = self.U, self.Y, np.abs(self.U), None
        else:
            if self.segments == 0:
                raise MetricError("the window is shorter than one Welch segment")
            f = np.fft.rfftfreq(self.nperseg, 1.0 / (1.0 / h))  # scipy's, at fs = 1 / h
            U = self.Pxx / self.segments
            Y = self.Pxy / self.segments
            level = U
            with np.errstate(divide="ignore", invalid="ignore"):
                coh = np.abs(Y) ** 2 / (U * (self.Pyy / self.segments))
        return _select_band(f, U, Y, level, coh, spec.f_min, spec.f_max, spec.method)

    def figures(self, context: Context, decimated) -> tuple[dict[str, Any], Any]:
        return _figures(self.spec, self.estimate(), context)
