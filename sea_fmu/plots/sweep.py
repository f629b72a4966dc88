"""The sweep's figures, drawn from the table (:mod:`sea_fmu.sweep.plots` says which).

* ``hist_<metric>.<fmt>`` — a histogram of a metric figure that varies, the variants
  side by side on shared bins (runs that are not ``ok`` left out and counted in the
  title);
* ``vs_<metric>.<fmt>`` — the figure against each swept parameter, one panel per
  parameter, a colour per variant;
* ``pass_rate.<fmt>`` — where the ``sweep:`` section has ``spec:`` limits: the share
  of runs of each variant that meets each limit.

Every axis is labelled with its column and unit: a parameter's from its FMU's interface,
a metric figure's from its metric (:mod:`.units`).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu.plots import style

__all__ = ["write_figures"]


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=+-]", "_", name)


def _numbers(values: list) -> np.ndarray:
    return np.array([v for v in values if isinstance(v, int | float) and math.isfinite(v)],
                    dtype=float)


def write_figures(table, sweep, rates: list[dict[str, Any]], folder: Path, varying: list[str],
                  fmt: str, save) -> list[str]:
    """Write the figures into ``folder`` through ``save(fig, path)``; return their names."""
    with style.context():
        return _write(table, sweep, rates, Path(folder), varying, fmt, save)


def _label(column: str, sweep) -> str:
    return style.unit_label(column, sweep.column_unit(column))


def _write(table, sweep, rates, folder, varying, fmt, save) -> list[str]:
    variants = sweep.variants
    colours = style.colours(len(variants))
    names: list[str] = []
    numeric_params = [p for p in table.parameters
                      if table.rows and _numbers(table.column(p)).size == len(table.rows)]
    title = sweep.prepared.scenario.name
    not_ok = sum(1 for r in table.rows if r["status"] != "ok")
    for m in varying:
        names.append(_histogram(table, m, variants, colours, not_ok, title, sweep,
                                folder, fmt, save))
        if numeric_params:
            names.append(_against(table, m, numeric_params, variants, colours, title,
                                  sweep, folder, fmt, save))
    if rates:
        names.append(_pass_rates(rates, variants, colours, title, folder, fmt, save))
    return names


def _histogram(table, m, variants, colours, not_ok, title, sweep, folder, fmt,
               save) -> str:
    groups = [_numbers(table.column(m, v, ok_only=True)) for v in variants]
    allx = np.concatenate([g for g in groups if g.size]) if any(g.size for g in groups) \
        else np.zeros(0)
    fig, margins = style.new_figure(7.5, 3.8)
    ax = fig.add_gridspec(1, 1, **margins).subplots()
    bins = np.histogram_bin_edges(allx, bins=min(40, max(5, int(np.sqrt(allx.size)))))
    present = [(g, v, c) for g, v, c in zip(groups, variants, colours, strict=True) if g.size]
    unit = sweep.column_unit(m)
    ax.hist([g for g, _, _ in present], bins=bins, color=[c for _, _, c in present],
            label=[f"{v} (median {np.median(g):.4g}{' ' + unit if unit not in ('', '1') else ''})"
                   for g, v, _ in present])
    ax.set_xlabel(_label(m, sweep))
    ax.set_ylabel("runs [1]")
    ax.set_title(f"{title}: {m}, {table.rows[-1]['sample'] + 1} samples"
                 + (f" ({not_ok} runs not ok, left out)" if not_ok else ""))
    style.legend(ax)
    ax.grid(True, alpha=0.3)
    fname = f"hist_{_safe(m)}.{fmt}"
    save(fig, folder / fname)
    return fname


def _against(table, m, params, variants, colours, title, sweep, folder, fmt,
             save) -> str:
    n = len(params)
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    fig, margins = style.new_figure(3.7 * ncols + 0.6, 2.9 * nrows + 0.5, left=0.95,
                                    top=0.45)
    axes = fig.add_gridspec(nrows, ncols, hspace=0.45, wspace=0.12, **margins).subplots(
        squeeze=False, sharey=True).ravel()
    for k, p in enumerate(params):
        a = axes[k]
        for v, c in zip(variants, colours, strict=True):
            rows = [r for r in table.rows if r["variant"] == v and r["status"] == "ok"
                    and isinstance(r.get(m), int | float)]
            a.plot([r[p] for r in rows], [r[m] for r in rows], ".", ms=3, color=c,
                   alpha=0.6, label=v)
        a.set_xlabel(_label(p, sweep))
        a.xaxis.get_major_locator().set_params(nbins=4)   # parameter values: few, no overlap
        a.grid(True, alpha=0.3)
        if k % ncols == 0:
            a.set_ylabel(_label(m, sweep))
    for k in range(n, nrows * ncols):
        axes[k].set_visible(False)
    style.legend(axes[0])
    fig.suptitle(f"{title}: {m} against the swept parameters", fontsize=9)
    fname = f"vs_{_safe(m)}.{fmt}"
    save(fig, folder / fname)
    return fname


def _pass_rates(rates, variants, colours, title, folder, fmt, save) -> str:
    fig, margins = style.new_figure(max(5.0, 1.9 * len(rates)), 4.0, bottom=0.95)
    ax = fig.add_gridspec(1, 1, **margins).subplots()
    # the limit over two lines (metric, bound) and the variant: the labels fit their bar
    labels = [re.sub(r" ([<>]=) ", r"\n\1 ", r["limit"]) + f"\n{r['variant']}" for r in rates]
    values = [100 * r["rate"] if r["runs"] else 0.0 for r in rates]
    cols = [colours[variants.index(r["variant"])] for r in rates]
    bars = ax.bar(range(len(rates)), values, color=cols)
    for b, r in zip(bars, rates, strict=True):
        ax.annotate(f"{r['passed']}/{r['runs']}", (b.get_x() + b.get_width() / 2,
                                                   b.get_height()),
                    ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(rates)), labels, fontsize=7)
    ax.set_ylim(0, 110)
    ax.set_ylabel("runs that pass [%]")
    ax.set_title(f"{title}: pass rate per variant")
    ax.grid(True, axis="y", alpha=0.3)
    fname = f"pass_rate.{fmt}"
    save(fig, folder / fname)
    return fname
