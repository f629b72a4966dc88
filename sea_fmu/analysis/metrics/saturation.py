"""Metric ``saturation``: how long a command spends at its limit.

The limit is a number or, better, ``"instance.parameter"`` read from the run's
parameters (for the controller's velocity command: ``controller.omega_max``), so a
variant or a sweep that changes the limit is measured against its own limit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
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
    _sample_time,
    fmt,
    unit_of,
    with_unit,
)

__all__ = ["Spec", "Saturation", "saturation", "compute", "summary", "Stream"]

KIND = "saturation"
#: The unit of each figure (:func:`.base.unit_of`).
UNITS = {"limit": "signal", "fraction": "1"}


class Spec(MetricSpec):
    """Time and fraction of the window in which ``|signal| >= limit (1 - tolerance)``.

    ``limit`` [unit of the signal] is a positive number or ``"instance.parameter"``
    (the variant's value or the FMU's start value); ``tolerance`` [1] is relative,
    so that a command clipped to the limit in floating point counts as saturated.
    """

    kind: Literal["saturation"]
    signal: VarRef
    limit: Finite | VarRef
    tolerance: Annotated[Finite, Field(ge=0, lt=1)] = 1e-9
    SIGNALS = ("signal",)

    def parameter_refs(self) -> dict[str, str]:
        return {"limit": self.limit} if isinstance(self.limit, str) else {}


@dataclass(frozen=True)
class Saturation:
    """Samples of a signal at its limit.

    Attributes
    ----------
    time_s : float
        Time at the limit: saturated samples times the sample time [s].
    fraction : float
        Saturated samples over the samples in the window [1].
    n_saturated, n_samples : int
        Saturated samples; samples in the window.
    episodes : int
        Separate stretches at the limit (entries into saturation) [1].
    longest_s : float
        Longest stretch at the limit [s].
    """

    time_s: float
    fraction: float
    n_saturated: int
    n_samples: int
    episodes: int
    longest_s: float

    def as_dict(self) -> dict:
        return asdict(self)


def saturation(signal: np.ndarray, t: np.ndarray, limit: float,
               tolerance: float = 1e-9) -> Saturation:
    """Time and fraction ``signal`` spends at ``+-limit``.

    Parameters
    ----------
    signal : array_like
        The command.
    t : array_like
        Its times [s], uniformly spaced.
    limit : float
        The saturation limit, positive [unit of the signal].
    tolerance : float
        A sample with ``|signal| >= limit (1 - tolerance)`` is at the limit.

    Raises
    ------
    MetricError
        If the limit is not a positive finite number, or the samples are too few or
        not uniformly spaced.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(10) * 0.1
    >>> s = saturation(np.clip(100 * np.sin(2 * np.pi * t), -50, 50), t, 50.0)
    >>> (s.n_saturated, s.episodes, round(s.time_s, 12))
    (8, 2, 0.8)
    """
    x, tt = _arrays(signal, t)
    limit = float(limit)
    if not (np.isfinite(limit) and limit > 0):
        raise MetricError(f"the saturation limit must be a positive number, got {limit!r}")
    h = _sample_time(tt)
    at = np.abs(x) >= limit * (1.0 - tolerance)
    n_sat = int(np.count_nonzero(at))
    edges = np.diff(np.concatenate(([0], at.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    longest = int(np.max(ends - starts)) if starts.size else 0
    return Saturation(n_sat * h, n_sat / x.size, n_sat, int(x.size), int(starts.size),
                      longest * h)


def compute(spec: Spec, data: np.ndarray, w: np.ndarray, context: Context
            ) -> tuple[dict[str, Any], Any]:
    """Figures of ``spec`` on the window ``w`` of a run's ``data``."""
    limit = spec.limit
    if isinstance(limit, str):
        inst, _, par = limit.partition(".")
        limit = context.parameters(inst)[par]
    s = saturation(data[spec.signal][w], data["time"][w], float(limit), spec.tolerance)
    return {"kind": "saturation", "signal": spec.signal, "limit": float(limit),
            **s.as_dict()}, None


def summary(f: dict[str, Any], units: Mapping[str, str] | None = None) -> str:
    """The line ``sea-fmu run`` prints (``units``: column -> unit)."""
    unit = unit_of(UNITS, "limit", f, units or {})
    return (f"{fmt(f['time_s'])} s at the limit {with_unit(f['limit'], unit)} "
            f"({fmt(100 * f['fraction'], '.3g')} % of the window, {f['episodes']} episodes)")


class Stream(WindowedStream):
    """:func:`saturation` from a streaming pass: counts, and the stretch at the limit
    carried over chunk boundaries; the sample time is the record's row spacing
    (``output_interval``), which :func:`saturation` estimates as the median spacing."""

    def __init__(self, spec: Spec, grid: Grid, context: Context | None = None):
        super().__init__(spec, grid, context)
        self.n_sat = self.episodes = self.longest = self.run = 0
        self.error: Exception | None = None
        limit = spec.limit
        try:
            if isinstance(limit, str):
                inst, _, par = limit.partition(".")
                limit = context.parameters(inst)[par]
            self.limit = float(limit)
        except (KeyError, ValueError, TypeError) as exc:  # raised by figures(), as compute
            self.error, self.limit = exc, 1.0

    def take(self, block: np.ndarray) -> None:
        x = np.asarray(block[self.spec.signal], dtype=float)
        at = np.abs(x) >= self.limit * (1.0 - self.spec.tolerance)
        self.n_sat += int(np.count_nonzero(at))
        edges = np.diff(np.concatenate(([0], at.astype(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        if starts.size == 0:
            self.run = 0
            return
        lengths = ends - starts
        if starts[0] == 0 and self.run:
            lengths[0] += self.run          # continues the stretch of the previous chunk
            self.episodes -= 1
        self.episodes += int(starts.size)
        self.longest = max(self.longest, int(np.max(lengths)))
        self.run = int(lengths[-1]) if ends[-1] == x.size else 0

    def figures(self, context: Context, decimated) -> tuple[dict[str, Any], Any]:
        if self.error is not None:
            raise self.error
        if not (np.isfinite(self.limit) and self.limit > 0):
            raise MetricError(f"the saturation limit must be a positive number, got "
                              f"{self.limit!r}")
        if self.n < 2:
            raise MetricError("need at least two samples")
        h = self.grid.h * self.grid.k
        s = Saturation(self.n_sat * h, self.n_sat / self.n, self.n_sat, self.n, self.episodes,
                       self.longest * h)
        return {"kind": "saturation", "signal": self.spec.signal, "limit": self.limit,
                **s.as_dict()}, None
