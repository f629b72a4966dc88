"""Metric ``tracking``: RMS and maximum of ``reference - output`` (``command`` plotted too)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from sea_fmu.analysis.metrics.base import (
    Context,
    Grid,
    MetricError,
    MetricSpec,
    VarRef,
    WindowedStream,
    _arrays,
    fmt,
    unit_of,
    with_unit,
)

__all__ = ["Spec", "TrackingFigures", "tracking", "compute", "summary", "Stream"]

KIND = "tracking"
#: The unit of each figure (:func:`.base.unit_of`): the output's, the reference's, the command's.
UNITS = {"rms_error": "output", "max_error": "output", "rms_reference": "reference",
         "relative_rms": "1", "command_rms": "command", "command_max_abs": "command"}


class Spec(MetricSpec):
    """RMS and maximum of ``reference - output``; ``command`` is plotted too."""

    kind: Literal["tracking"]
    reference: VarRef
    output: VarRef
    command: VarRef | None = None
    SIGNALS = ("reference", "output", "command")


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


def compute(spec: Spec, data: np.ndarray, w: np.ndarray, context: Context
            ) -> tuple[dict[str, Any], Any]:
    """Figures of ``spec`` on the window ``w`` of a run's ``data``."""
    t = data["time"][w]
    f = tracking(data[spec.reference][w], data[spec.output][w])
    out = {"kind": "tracking", "reference": spec.reference, "output": spec.output,
           **f.as_dict()}
    if spec.command:
        cmd = data[spec.command][w]
        out["command_rms"] = float(np.sqrt(np.mean(cmd * cmd)))
        out["command_max_abs"] = float(np.max(np.abs(cmd)))
    return out, {"t": t}


def summary(f: dict[str, Any], units: Mapping[str, str] | None = None) -> str:
    """The line ``sea-fmu run`` prints (``units``: column -> unit)."""
    unit = unit_of(UNITS, "rms_error", f, units or {})
    return (f"RMS error {with_unit(f['rms_error'], unit)}, max "
            f"{with_unit(f['max_error'], unit)} "
            f"({fmt(100 * f['relative_rms'], '.3g')} % of the reference RMS)")


class Stream(WindowedStream):
    """:func:`compute`'s figures from a streaming pass (sums of squares, maxima)."""

    def __init__(self, spec: Spec, grid: Grid, context: Context | None = None):
        super().__init__(spec, grid, context)
        self.see = self.srr = self.scc = 0.0
        self.emax = self.cmax = 0.0

    def take(self, block: np.ndarray) -> None:
        s = self.spec
        r = np.asarray(block[s.reference], dtype=float)
        e = r - np.asarray(block[s.output], dtype=float)
        self.see += float(np.sum(e * e))
        self.srr += float(np.sum(r * r))
        self.emax = max(self.emax, float(np.max(np.abs(e))))
        if s.command:
            c = np.asarray(block[s.command], dtype=float)
            self.scc += float(np.sum(c * c))
            self.cmax = max(self.cmax, float(np.max(np.abs(c))))

    def figures(self, context: Context, decimated) -> tuple[dict[str, Any], Any]:
        s, n = self.spec, self.n
        rms_e, rms_r = math.sqrt(self.see / n), math.sqrt(self.srr / n)
        f = TrackingFigures(rms_e, self.emax, rms_r, rms_e / rms_r if rms_r > 0 else math.nan, n)
        out = {"kind": "tracking", "reference": s.reference, "output": s.output, **f.as_dict()}
        if s.command:
            out["command_rms"] = math.sqrt(self.scc / n)
            out["command_max_abs"] = self.cmax
        t = self.decimated_window(decimated)["time"] if decimated is not None else None
        return out, {"t": t}
