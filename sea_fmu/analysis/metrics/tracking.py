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
    figure,
    fmt,
    label,
    per_run,
    with_unit,
)

__all__ = ["Spec", "TrackingFigures", "tracking", "compute", "plot", "summary", "Stream"]

KIND = "tracking"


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
    unit = (units or {}).get(f.get("output", ""))
    return (f"RMS error {with_unit(f['rms_error'], unit)}, max "
            f"{with_unit(f['max_error'], unit)} "
            f"({fmt(100 * f['relative_rms'], '.3g')} % of the reference RMS)")


def plot(spec: Spec, name: str, runs, folder, title: str, units: dict[str, str]) -> list[str]:
    """``<run>_<name>.png``: reference and output, command, error against time (also for
    a run whose figures failed)."""
    return per_run(_draw, spec, name, runs, folder, title, units, always=True)


def _draw(m: Spec, name, v, extra, path, scenario: str, units) -> None:
    d = v.data
    t = d["time"]
    rows = 3 if m.command else 2
    fig, ax = figure(rows)
    ax[0, 0].plot(t, d[m.reference], lw=1.0, label=m.reference)
    ax[0, 0].plot(t, d[m.output], lw=1.0, label=m.output)
    ax[0, 0].set_ylabel(units.get(m.output, ""))
    ax[0, 0].legend(loc="upper right", fontsize=8)
    f = v.metrics.get(name, {})
    title = f"{scenario} / {v.name}: tracking"
    if "rms_error" in f:
        title += f" (RMS error {f['rms_error']:.3g}, max {f['max_error']:.3g})"
    ax[0, 0].set_title(title, fontsize=10)
    if m.command:
        ax[1, 0].plot(t, d[m.command], lw=0.8, color="tab:green")
        ax[1, 0].set_ylabel(label(units, m.command), fontsize=8)
    e = d[m.reference] - d[m.output]
    ax[-1, 0].plot(t, e, lw=0.8, color="tab:red")
    ax[-1, 0].set_ylabel(f"error [{units.get(m.output, '')}]", fontsize=8)
    ax[-1, 0].set_xlabel("time [s]")
    for a in ax[:, 0]:
        a.grid(True, alpha=0.3)
        if m.after is not None:
            a.axvline(m.after, color="0.6", lw=0.8, ls=":")
    fig.savefig(path, dpi=110)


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
