"""Nonparametric frequency response of the record, and the fitted model's, for comparison.

The estimate is a frequency-smoothed empirical transfer function (:func:`estimate`): with
a recorded torque reference
``r`` it is the ratio of cross spectra ``S_ry / S_ru`` (the reference is the
instrument: it is uncorrelated with the sensor noise that the closed loop feeds back
into the command, so the ratio is unbiased in closed loop); without one it is the
``H1`` estimate ``S_uy / S_uu`` (biased towards ``-1/C2`` wherever the fed-back noise
dominates the command). The model's response is the sampled model's
(:func:`~.model.sampled`), so both describe the same held-input, sampled system.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .model import sampled

__all__ = ["FrfEstimate", "estimate", "model_response", "compare", "COHERENCE_MIN"]

#: Bands whose input (or reference) power is below this fraction of the largest band's are
#: not excited and left out of the estimate.
EXCITED = 1e-3
#: Frequencies where the estimate's coherence is below this are left out of the comparison.
COHERENCE_MIN = 0.9


@dataclass(frozen=True)
class FrfEstimate:
    """Welch estimate of one output per command.

    Attributes
    ----------
    f : numpy.ndarray
        Frequencies [Hz] (0 excluded).
    H : numpy.ndarray
        Complex response [output unit per rad/s].
    coherence : numpy.ndarray
        Squared coherence of the output with the instrument [1].
    method : str
        ``"reference"`` (``S_ry / S_ru``) or ``"H1"``.
    """

    f: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    method: str
    band_f: np.ndarray = field(repr=False, default=None)
    band_w: np.ndarray = field(repr=False, default=None)

    def smoothed(self, H_of_f) -> np.ndarray:
        """A model response ``H_of_f(f [Hz])`` averaged over each band as the estimate is
        (weights ``conj(X) U``), for a comparison free of the smoothing's own bias."""
        return (self.band_w * H_of_f(self.band_f)).sum(axis=1) / self.band_w.sum(axis=1)


def estimate(u: np.ndarray, y: np.ndarray, h: float, reference: np.ndarray | None = None,
             bins: int = 9) -> FrfEstimate:
    """Frequency-smoothed empirical transfer function of ``y / u`` over the whole record.

    The DFT of the whole record with no window: for a record that starts and ends at rest
    (the identification scenarios do) ``Y(k) = H(k) U(k)`` holds exactly bin by bin (no
    leakage, no circular wrap-around), where a windowed Welch estimate is biased by the
    plant's integrator. Spectra are averaged over ``bins`` adjacent bins (Daniell), which
    gives the coherence and one estimate per ``bins`` bins (independent points).
    """
    n = u.size
    U = np.fft.rfft(u - u[0])
    Y = np.fft.rfft(y - y[0])
    f = np.fft.rfftfreq(n, h)
    X = U if reference is None or not np.ptp(reference) > 0 else np.fft.rfft(
        reference - reference[0])
    method = "H1" if X is U else "reference"
    m = (f.size - 1) // bins
    sl = slice(1, 1 + m * bins)

    def band(z):
        return z[sl].reshape(m, bins).sum(axis=1)

    s_xy, s_xu = band(np.conj(X) * Y), band(np.conj(X) * U)
    s_xx, s_yy = band(np.abs(X) ** 2), band(np.abs(Y) ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        H = s_xy / s_xu
        coh = np.nan_to_num(np.abs(s_xy) ** 2 / (s_xx * s_yy))
    fc = f[sl].reshape(m, bins).mean(axis=1)
    # where the instrument carries no power the ratio is rounding, however "coherent"
    ok = np.isfinite(H) & (s_xx >= EXCITED * s_xx.max())
    w = (np.conj(X) * U)[sl].reshape(m, bins)
    return FrfEstimate(fc[ok], H[ok], coh[ok], method, f[sl].reshape(m, bins)[ok], w[ok])


def model_response(params: dict[str, float], T_d: float, h: float, output: str,
                   f: np.ndarray) -> np.ndarray:
    """The sampled model's response from the held command to ``output`` at ``f`` [Hz]."""
    s = sampled(params, T_d, h)
    q = np.exp(-2j * np.pi * np.asarray(f) * h)          # z^-1 on the unit circle
    num = np.polyval(s.num[output][::-1], q)
    den = np.polyval(s.den[::-1], q)
    return num / den * q ** s.shift


def compare(est: FrfEstimate, H_model: np.ndarray, f_max: float | None = None) -> dict:
    """RMS differences in dB and degrees where the coherence is at least COHERENCE_MIN.

    ``H_model`` is the model's response smoothed as the estimate is
    (:meth:`FrfEstimate.smoothed`).

    Returns
    -------
    dict
        ``rms_db``, ``rms_deg``, ``band_hz`` [lo, hi] and ``points`` (NaN and 0 points
        when no frequency is coherent enough).
    """
    ok = est.coherence >= COHERENCE_MIN
    if f_max is not None:
        ok &= est.f <= f_max
    if not np.any(ok):
        return {"rms_db": float("nan"), "rms_deg": float("nan"), "band_hz": None, "points": 0,
                "coherence_min": COHERENCE_MIN, "method": est.method}
    ratio = est.H[ok] / H_model[ok]
    db = 20 * np.log10(np.abs(ratio))
    deg = np.degrees(np.angle(ratio))
    return {"rms_db": float(np.sqrt(np.mean(db ** 2))),
            "rms_deg": float(np.sqrt(np.mean(deg ** 2))),
            "band_hz": [float(est.f[ok][0]), float(est.f[ok][-1])], "points": int(ok.sum()),
            "coherence_min": COHERENCE_MIN, "method": est.method}
