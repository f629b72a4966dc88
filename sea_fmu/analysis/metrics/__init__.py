"""Metric kinds: figures of merit computed from a run's recorded signals.

One module per kind, each holding the kind's scenario spec, its computation,
the plot data it hands on and its summary line (see :mod:`.base`; the figures are
drawn by :mod:`sea_fmu.plots`); :data:`KINDS` is the
registry and :data:`MetricSpecUnion` the scenario schema's union of the specs,
so a new kind is a new module listed here.

* :mod:`.tracking` — RMS and maximum tracking error;
* :mod:`.noise` — standard deviation of a residual (output noise);
* :mod:`.frf` — frequency response estimate (ETFE or H1), -3 dB bandwidth, G1;
* :mod:`.stiffness` — least-squares slope of torque against angle, target, theory;
* :mod:`.damping` — log decrement, decay ratio and damping ratio;
* :mod:`.saturation` — time and fraction a command spends at its limit.

The numerical functions take plain arrays sampled on a uniform grid and return
floats or small frozen dataclasses with an ``as_dict`` for ``metrics.json``.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import ModuleType
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from sea_fmu.analysis.metrics import damping, frf, noise, saturation, stiffness, tracking
from sea_fmu.analysis.metrics.base import (
    Context,
    Grid,
    MetricError,
    MetricSpec,
    WindowedStream,
    select,
    unit_of,
    window,
)
from sea_fmu.analysis.metrics.damping import Decay, decay, overshoot_zeta
from sea_fmu.analysis.metrics.frf import FrfEstimate, frf_bandwidth, frf_estimate
from sea_fmu.analysis.metrics.noise import noise as noise_std
from sea_fmu.analysis.metrics.saturation import Saturation
from sea_fmu.analysis.metrics.saturation import saturation as saturation_time
from sea_fmu.analysis.metrics.stiffness import Stiffness, rendered_stiffness
from sea_fmu.analysis.metrics.tracking import TrackingFigures
from sea_fmu.analysis.metrics.tracking import tracking as tracking_error

__all__ = ["KINDS", "MetricSpecUnion", "MetricSpec", "MetricError", "Context", "compute",
           "stream", "figure_unit", "column_unit", "Grid", "WindowedStream",
           "select", "window", "tracking_error", "noise_std", "frf_estimate", "frf_bandwidth",
           "rendered_stiffness", "decay", "overshoot_zeta", "saturation_time",
           "TrackingFigures", "FrfEstimate", "Stiffness", "Decay", "Saturation"]

#: Kind name -> its module (``Spec``, ``compute``, ``summary``, ``Stream``).
KINDS: dict[str, ModuleType] = {m.KIND: m for m in (tracking, noise, frf, stiffness, damping,
                                                        saturation)}

#: The scenario schema's ``metrics`` entry: one of the kinds' specs, by ``kind``.
MetricSpecUnion = Annotated[tracking.Spec | noise.Spec | frf.Spec | stiffness.Spec
                            | damping.Spec | saturation.Spec, Field(discriminator="kind")]


def compute(spec: MetricSpec, data: np.ndarray, context: Context
            ) -> tuple[dict[str, Any], Any]:
    """Figures and plot data of ``spec`` on a run's recorded ``data``.

    Raises
    ------
    MetricError
        If the window is empty or the data do not allow the metric.
    """
    return KINDS[spec.kind].compute(spec, data, window(data, spec), context)


def stream(spec: MetricSpec, grid: Grid, context: Context) -> WindowedStream:
    """A streaming pass of ``spec`` over a run of ``grid``'s rows (its kind's ``Stream``):
    a sink for the run's record (:mod:`sea_fmu.cosim.record`), then ``finish(context,
    decimated)`` gives what :func:`compute` gives on the whole record, to rounding."""
    return KINDS[spec.kind].Stream(spec, grid, context)


def figure_unit(spec: Any, key: str, units: Mapping[str, str]) -> str:
    """The unit of figure ``key`` (``theory.K`` for a nested one) of the metric ``spec``
    (or of its figures' dictionary), from its kind's ``UNITS`` and the units of the
    signals it reads (``units``: ``instance.variable`` -> unit); ``""`` if not known.
    The summary lines and the figures' axes both take their units from here."""
    kind = spec.get("kind") if isinstance(spec, Mapping) else getattr(spec, "kind", None)
    module = KINDS.get(kind) if isinstance(kind, str) else None
    return unit_of(module.UNITS if module else {}, key, spec, units)


def column_unit(column: str, metrics: Mapping[str, Any], units: Mapping[str, str]) -> str:
    """The unit of a results table's column: ``instance.variable`` (a parameter or a
    signal, from ``units``) or ``metric.figure`` (``metrics``: metric name -> spec)."""
    if column in units:
        return units[column]
    name, _, key = column.partition(".")
    if name in metrics and key:
        return figure_unit(metrics[name], key, units)
    return ""
