"""The sweep's figures (matplotlib, Agg), computed from the table they are drawn from.

* ``hist_<metric>.png`` — a histogram of each metric figure that varies, the
  variants side by side on shared bins (runs that are not ``ok`` left out and
  counted in the title);
* ``vs_<metric>.png`` — the figure against each swept parameter, one panel per
  parameter, a colour per variant;
* ``pass_rate.png`` — where the ``sweep:`` section has ``spec:`` limits: the
  share of runs of each variant that meets each limit.

Figures that are the same in every run (a sample count, a target) are not drawn.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu.sweep.results import Table, write_atomic

__all__ = ["write_plots", "varying_metrics"]


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=+-]", "_", name)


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


def _save(fig, path: Path) -> None:
    write_atomic(path, lambda p: fig.savefig(p, dpi=100, format="png"))


def write_plots(table: Table, sweep, rates: list[dict[str, Any]], folder: Path) -> list[str]:
    """Write the figures into ``folder``; return their file names."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    folder = Path(folder)
    variants = sweep.variants
    colours = [f"C{i}" for i in range(len(variants))]
    names: list[str] = []
    numeric_params = [p for p in table.parameters
                      if _numbers(table.column(p)).size == len(table.rows) and table.rows]
    title = sweep.prepared.scenario.name
    for m in varying_metrics(table):
        groups = [_numbers(table.column(m, v, ok_only=True)) for v in variants]
        not_ok = sum(1 for r in table.rows if r["status"] != "ok")
        allx = np.concatenate([g for g in groups if g.size]) if any(g.size for g in groups) \
            else np.zeros(0)
        fig = Figure(figsize=(7.5, 3.6), layout="constrained")
        ax = fig.subplots()
        bins = np.histogram_bin_edges(allx, bins=min(40, max(5, int(np.sqrt(allx.size)))))
        present = [(g, v, c) for g, v, c in zip(groups, variants, colours, strict=True)
                   if g.size]
        ax.hist([g for g, _, _ in present], bins=bins, color=[c for _, _, c in present],
                label=[f"{v} (median {np.median(g):.4g})" for g, v, _ in present])
        ax.set_xlabel(m)
        ax.set_ylabel("runs")
        ax.set_title(f"{title}: {m}, {table.rows[-1]['sample'] + 1} samples"
                     + (f" ({not_ok} runs not ok, left out)" if not_ok else ""), fontsize=9)
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        fname = f"hist_{_safe(m)}.png"
        _save(fig, folder / fname)
        names.append(fname)
        if not numeric_params:
            continue
        n = len(numeric_params)
        ncols = min(n, 3)
        nrows = math.ceil(n / ncols)
        fig = Figure(figsize=(3.6 * ncols, 3.0 * nrows), layout="constrained")
        axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False, sharey=True)).ravel()
        for k, p in enumerate(numeric_params):
            a = axes[k]
            for v, c in zip(variants, colours, strict=True):
                rows = [r for r in table.rows if r["variant"] == v and r["status"] == "ok"
                        and isinstance(r.get(m), int | float)]
                a.plot([r[p] for r in rows], [r[m] for r in rows], ".", ms=3, color=c,
                       alpha=0.6, label=v)
            a.set_xlabel(p, fontsize=8)
            a.grid(True, alpha=0.3)
            if k % ncols == 0:
                a.set_ylabel(m, fontsize=8)
        for k in range(n, nrows * ncols):
            axes[k].set_visible(False)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{title}: {m} against the swept parameters", fontsize=9)
        fname = f"vs_{_safe(m)}.png"
        _save(fig, folder / fname)
        names.append(fname)
    if rates:
        fig = Figure(figsize=(max(5.0, 1.9 * len(rates)), 3.6), layout="constrained")
        ax = fig.subplots()
        # the limit over two lines (metric, bound) and the variant: the labels fit their bar
        labels = [re.sub(r" ([<>]=) ", r"\n\1 ", r["limit"]) + f"\n{r['variant']}"
                  for r in rates]
        values = [100 * r["rate"] if r["runs"] else 0.0 for r in rates]
        cols = [colours[variants.index(r["variant"])] for r in rates]
        bars = ax.bar(range(len(rates)), values, color=cols)
        for b, r in zip(bars, rates, strict=True):
            ax.annotate(f"{r['passed']}/{r['runs']}", (b.get_x() + b.get_width() / 2,
                                                       b.get_height()),
                        ha="center", va="bottom", fontsize=8)
        ax.set_xticks(range(len(rates)), labels, fontsize=7)
        ax.set_ylim(0, 110)
        ax.set_ylabel("runs that pass [%]")
        ax.set_title(f"{title}: pass rate per variant", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        _save(fig, folder / "pass_rate.png")
        names.append("pass_rate.png")
    return names
