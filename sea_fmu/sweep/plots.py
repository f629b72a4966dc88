"""Which of the sweep's figures to draw, computed from the table (no matplotlib here).

* ``hist_<metric>.<fmt>`` — a histogram of each metric figure that varies, the
  variants side by side on shared bins (runs that are not ``ok`` left out and
  counted in the title);
* ``vs_<metric>.<fmt>`` — the figure against each swept parameter, one panel per
  parameter, a colour per variant;
* ``pass_rate.<fmt>`` — where the ``sweep:`` section has ``spec:`` limits: the
  share of runs of each variant that meets each limit.

Figures that are the same in every run (a sample count, a target) are not drawn. The
drawing is :mod:`sea_fmu.plots.sweep`'s (axes labelled with units).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu.sweep.results import Table, write_atomic

__all__ = ["write_plots", "varying_metrics"]


def _numbers(values: list) -> np.ndarray:
    return np.array([v for v in values if isinstance(v, int | float) and math.isfinite(v)],
                    dtype=float)


def varying_metrics(table: Table) -> list[str]:
    """Metric columns whose ``ok`` values are not all the same."""
    out = []
    for m in table.metrics:
        x = _numbers(table.column(m, ok_only=True))
        if x.size > 1 and np.ptp(x) > 0:
            out.append(m)
    return out


def write_plots(table: Table, sweep, rates: list[dict[str, Any]], folder: Path,
                fmt: str = "png") -> list[str]:
    """Write the figures into ``folder`` as ``fmt`` (each file atomically); return their
    names."""
    from sea_fmu.plots import check_format
    from sea_fmu.plots.style import save
    from sea_fmu.plots.sweep import write_figures

    check_format(fmt)
    return write_figures(table, sweep, rates, Path(folder), varying_metrics(table), fmt,
                         lambda fig, path: write_atomic(path, lambda p: save(fig, p, fmt)))
