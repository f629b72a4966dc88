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
           "stream", "Grid", "WindowedStream",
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
