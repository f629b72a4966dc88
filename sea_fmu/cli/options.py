"""Options several commands share, declared once."""

from __future__ import annotations

from enum import Enum
from typing import Annotated

import typer

from sea_fmu.plots import DEFAULT_FORMAT, FORMATS

__all__ = ["PlotFormat", "PlotFormatChoice", "DEFAULT_PLOT_FORMAT"]

#: The figure formats as a choice (:data:`sea_fmu.plots.FORMATS`).
PlotFormatChoice = Enum("PlotFormatChoice", {f: f for f in FORMATS}, type=str)
DEFAULT_PLOT_FORMAT = PlotFormatChoice(DEFAULT_FORMAT)

#: ``--plot-format png|svg|pdf``: the file format of the figures (a bad value is refused
#: by click before the command runs: exit 2 naming the option and the choices). The
#: command passes ``plot_format.value`` on.
PlotFormat = Annotated[PlotFormatChoice, typer.Option(
    "--plot-format", help="File format of the figures: png (150 dpi), svg or pdf.")]
