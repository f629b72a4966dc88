"""Metric ``damping``: log decrement, decay ratio and damping ratio of a decaying oscillation.

From successive extrema of the signal after ``after`` (e.g. the impulse of paper
Fig. 12).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from sea_fmu.analysis.metrics.base import (
    Context,
    Finite,
    Grid,
    MetricError,
    MetricSpec,
    VarRef,
    WindowedStream,
    _arrays,
    fmt,
)

__all__ = ["Spec", "Decay", "decay", "overshoot_zeta", "compute", "summary", "Stream"]

KIND = "damping"
#: The unit of each figure (:func:`.base.unit_of`; the frequency by its name).
UNITS = {"first_amplitude": "signal", "log_decrement": "1", "decay_ratio": "1",
         "damping_ratio": "1", "damping_ratio_min": "1"}


class Spec(MetricSpec):
    """Log decrement, decay ratio and damping ratio of ``signal`` after ``after``."""

    kind: Literal["damping"]
    signal: VarRef
    threshold: Annotated[Finite, Field(gt=0, lt=1)] = 0.02
    SIGNALS = ("signal",)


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
    return _decay_from_extrema(ext, float(x[-1]), threshold, max_extrema, len(ext))


def _decay_from_extrema(ext: list[tuple[float, float]], x_last: float, threshold: float,
                        max_extrema: int, n_ext: int) -> Decay:
    """:func:`decay` from the (first) refined extrema, the last sample and their count."""
    te = np.array([e[0] for e in ext])
    xe = np.array([e[1] for e in ext])
    swings = np.abs(np.diff(xe))
    if swings.size:
        keep = swings >= threshold * swings[0]
        stop = int(np.argmin(keep)) if not np.all(keep) else swings.size
        swings = swings[:min(stop, max_extrema - 1)]
    if swings.size < 2:
        # the swing after the first one is below the floor: overshoot < threshold
        first = float(swings[0]) if swings.size else float(abs(xe[0] - x_last))
        return Decay(math.nan, math.nan, math.nan, overshoot_zeta(threshold), math.nan,
                     int(min(n_ext, 2)), first, tuple(te[:2]), tuple(xe[:2]))
    k = np.arange(swings.size, dtype=float)
    slope = float(np.polyfit(k, np.log(swings), 1)[0])
    delta = -2.0 * slope
    used = swings.size + 1
    period = 2.0 * float(np.mean(np.diff(te[:used])))
    zeta = delta / math.sqrt(4.0 * math.pi ** 2 + delta ** 2)
    return Decay(delta, math.exp(-delta), zeta, zeta, 1.0 / period, used, float(swings[0]),
                 tuple(te[:used]), tuple(xe[:used]))


def compute(spec: Spec, data: np.ndarray, w: np.ndarray, context: Context
            ) -> tuple[dict[str, Any], Any]:
    """Figures of ``spec`` on the window ``w`` of a run's ``data``."""
    t = data["time"][w]
    x = data[spec.signal][w]
    d = decay(t, x, threshold=spec.threshold)
    out = {"kind": "damping", "signal": spec.signal, **d.as_dict()}
    if math.isnan(d.damping_ratio):
        out["note"] = (f"no second swing above {spec.threshold:g} of the first: no decaying "
                       f"oscillation (damping ratio at least {d.damping_ratio_min:.2f})")
    return out, {"t": t, "x": x, "decay": d}


def summary(f: dict[str, Any], units: Mapping[str, str] | None = None) -> str:
    """The line ``sea-fmu run`` prints (every figure is dimensionless but the frequency,
    so ``units`` is not needed)."""
    if f.get("damping_ratio") is None or math.isnan(f["damping_ratio"]):
        return f"no oscillation (zeta >= {fmt(f['damping_ratio_min'], '.2f')})"
    return (f"zeta {fmt(f['damping_ratio'], '.3f')}, decay ratio "
            f"{fmt(f['decay_ratio'], '.3f')}/period at "
            f"{fmt(f['frequency_hz'], '.3g')} Hz")


class Stream(WindowedStream):
    """:func:`decay` from a streaming pass: the extrema are found chunk by chunk (the
    slope carried over flat stretches and chunk boundaries, each refined with its two
    neighbours exactly as :func:`decay` does), the first ``keep`` of them kept; then
    the same fit on the same extrema."""

    keep = 32

    def __init__(self, spec: Spec, grid: Grid, context: Context | None = None):
        super().__init__(spec, grid, context)
        self.tail_t = np.zeros(0)
        self.tail_x = np.zeros(0)
        self.last_sign = 0.0     # last non-zero slope sign seen (0: none yet)
        self.ext: list[tuple[float, float]] = []
        self.n_ext = 0

    def take(self, block: np.ndarray) -> None:
        t = np.concatenate([self.tail_t, np.asarray(block["time"], dtype=float)])
        x = np.concatenate([self.tail_x, np.asarray(block[self.spec.signal], dtype=float)])
        # diffs 0 .. len-2 of this piece; diff j is x[j+1] - x[j]; the piece repeats the
        # last two samples of the previous one, whose diff was already seen
        start = 1 if self.tail_x.size == 2 else 0
        sign = np.sign(np.diff(x))[start:]
        nzi = np.nonzero(sign)[0]
        if nzi.size:
            s = sign[nzi]
            prev = np.concatenate([[self.last_sign], s[:-1]])
            turns = nzi[(s != prev) & (prev != 0)] + start
            for i in turns:
                self.n_ext += 1
                if len(self.ext) < self.keep:
                    self.ext.append(_refine(t, x, int(i)))
            self.last_sign = float(s[-1])
        self.tail_t, self.tail_x = t[-2:], x[-2:]
        self.x_last = float(x[-1])

    def figures(self, context: Context, decimated) -> tuple[dict[str, Any], Any]:
        spec = self.spec
        if self.n < 5:
            raise MetricError("need at least five samples")
        if self.last_sign == 0:
            raise MetricError("the signal does not move")
        if not self.ext:
            raise MetricError("the signal has no extremum: no oscillation to measure")
        d = _decay_from_extrema(self.ext, self.x_last, spec.threshold, 12, self.n_ext)
        out = {"kind": "damping", "signal": spec.signal, **d.as_dict()}
        if math.isnan(d.damping_ratio):
            out["note"] = (f"no second swing above {spec.threshold:g} of the first: no "
                           f"decaying oscillation (damping ratio at least "
                           f"{d.damping_ratio_min:.2f})")
        part = self.decimated_window(decimated) if decimated is not None else None
        return out, {"t": None if part is None else part["time"],
                     "x": None if part is None else part[spec.signal], "decay": d}
