"""Figures of runs, sweeps and the report: the drawing half of the metrics.

The metric kinds (:mod:`sea_fmu.analysis.metrics`) compute figures and hand on the
arrays a plot needs; this package draws them, one module per kind that draws
(:mod:`.tracking`, :mod:`.frf`, :mod:`.stiffness`, :mod:`.damping`), the sweep's
figures (:mod:`.sweep`), the report's (:mod:`.report`) and their common styling
(:mod:`.style`). Only those modules import matplotlib, and this one does not import
them: ``import sea_fmu``, a run with ``--no-plots`` and computing metrics never load
matplotlib.

One figure per metric and scenario overlays every variant (the layout of the paper's
Fig. 9: the reference and each variant's output on the same axes, each variant's command
below on one shared scale). Every axis carries its unit (from the FMUs' interfaces),
each variant's summary line is its legend entry, and the metric window and markers are
explained in the legend.

Formats: :data:`FORMATS` (``png`` at :data:`style.DPI`, or vector ``svg`` / ``pdf``).
"""

from __future__ import annotations

from typing import Any

from sea_fmu.core.errors import SeaFmuError

__all__ = ["FORMATS", "DEFAULT_FORMAT", "PlotFormatError", "check_format", "metric_figure",
           "DRAWN_KINDS", "warm_up"]

#: File formats a figure can be written in (matplotlib's names).
FORMATS = ("png", "svg", "pdf")
DEFAULT_FORMAT = "png"
#: Metric kinds that draw a figure (the others, e.g. ``noise``, are numbers only).
DRAWN_KINDS = ("tracking", "frf", "stiffness", "damping")


class PlotFormatError(SeaFmuError, ValueError):
    """A figure format that is not one of :data:`FORMATS`."""


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`.

    Raises
    ------
    PlotFormatError
        Naming the value and the formats allowed.
    """
    if fmt not in FORMATS:
        raise PlotFormatError(f"plot format: expected one of {', '.join(FORMATS)}, "
                              f"got {fmt!r}")
    return fmt


def metric_figure(kind: str, spec: Any, name: str, runs: list, units: dict[str, str],
                  scenario: str):
    """The figure of metric ``name`` (of ``kind``) over the variants ``runs``, or ``None``
    for a kind that draws nothing (matplotlib is imported here, on the first figure)."""
    if kind not in DRAWN_KINDS or not runs:
        return None
    from importlib import import_module

    from sea_fmu.plots import style

    with style.context():
        return import_module(f"sea_fmu.plots.{kind}").draw(spec, name, runs, units, scenario)


def warm_up(fmt: str = DEFAULT_FORMAT) -> None:
    """Import what drawing figures needs (matplotlib, the kinds' modules) and write one
    tiny figure as ``fmt`` to memory (fonts, the backend, the image writer), so that the
    first real figure costs only its own drawing (:mod:`sea_fmu.cosim.forked`)."""
    import io
    from importlib import import_module

    from sea_fmu.plots import style

    for kind in DRAWN_KINDS:
        import_module(f"sea_fmu.plots.{kind}")
    with style.context():
        fig, margins = style.new_figure(1.0, 1.0)
        ax = fig.add_gridspec(1, 1, **margins).subplots()
        ax.plot([0.0, 1.0], [0.0, 1.0], label="x [1]")
        ax.set_xlabel("t [s]")
        ax.legend()
        style.save(fig, io.BytesIO(), check_format(fmt))
