"""The report's figures (:mod:`sea_fmu.report`): the sections compute, these draw.

Each function takes the arrays a section computed and writes one file ``path`` in
``fmt`` (:data:`sea_fmu.plots.FORMATS`), with units on every axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.ticker import SymmetricalLogLocator

from sea_fmu.plots import style

__all__ = ["passivity", "Curve", "ACTIVE_COLOUR"]

#: Fill of the active half of the passivity panels (negative equivalent damping).
ACTIVE_COLOUR = "#f4c7c3"

#: ``(label, x, y)`` of one line.
Curve = tuple[str, np.ndarray, np.ndarray]


def passivity(panels: Sequence[tuple[str, Sequence[Curve]]], path: Path, fmt: str):
    """Equivalent damping ``Im Z(jw)/w`` [N.m.s/rad] against frequency [Hz], one panel
    per compensator, each on its own symmetric-log axis.

    A shared linear axis is set by the largest damping (the uncompensated port, ~1
    N.m.s/rad), which flattens the compensators' (~1e-3, negative where they are active)
    to zero lines; here each panel is linear within ``linthresh`` of zero (a decade below
    its smallest negative excursion, so that one stands out) and logarithmic beyond, and
    the negative half, where the actuator injects energy, is shaded. Returns the figure.
    """
    with style.context():
        fig, margins = style.new_figure(4.4 * len(panels) + 0.3, 4.4, left=0.9, bottom=1.05,
                                        right=0.15)
        axes = fig.add_gridspec(1, len(panels), wspace=0.38, **margins).subplots(
            squeeze=False)[0]
        cols = style.colours(max(len(c) for _, c in panels))
        for ax, (title, curves) in zip(axes, panels, strict=True):
            values = np.concatenate([y for _, _, y in curves])
            neg = values[values < 0]
            peak = float(np.max(np.abs(values)))
            small = float(np.max(np.abs(neg))) if neg.size else peak
            linthresh = max(small / 10.0, peak * 1e-9, 1e-15)
            ax.set_yscale("symlog", linthresh=linthresh, linscale=0.6)
            for (label, f, y), c in zip(curves, cols, strict=False):
                ax.plot(f, y, color=c, lw=1.0, label=label)
            style.log_frequency_axis(ax, float(curves[0][1][0]), float(curves[0][1][-1]))
            lo, hi = ax.get_ylim()
            lo = min(lo, -10 * linthresh)
            ax.set_ylim(lo, hi)
            ax.axhspan(lo, 0.0, color=ACTIVE_COLOUR, alpha=0.5, lw=0, zorder=0,
                       label="active: Im Z/w < 0 (the port injects energy)")
            ax.axhline(0.0, color="k", lw=0.7)
            ax.yaxis.set_major_locator(SymmetricalLogLocator(base=10, linthresh=linthresh,
                                                             subs=[1.0]))
            most = (f"min {float(np.min(values)):.2g} N.m.s/rad" if neg.size
                    else "passive everywhere")
            ax.set_title(f"{title} ({most})")
            ax.set_ylabel("Im Z(jw)/w [N.m.s/rad], symmetric log")
            ax.grid(True, which="major", alpha=0.3)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncols=len(labels),
                   bbox_to_anchor=(0.5, 0.005), fontsize=7)
        style.save(fig, path, fmt)
    return fig
