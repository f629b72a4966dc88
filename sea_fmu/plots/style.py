"""What every figure shares: the figure itself (no pyplot state), colours, labels with
units, decimated lines, the metric window, log-frequency ticks and the file written.

Figures are :class:`matplotlib.figure.Figure` objects saved by their own canvas
(Agg for PNG, the vector backends for SVG and PDF): nothing global is selected or
kept, so figures can be drawn from any thread and are freed with their last reference.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator

from sea_fmu.plots import DEFAULT_FORMAT, check_format

__all__ = ["DPI", "MAX_POINTS", "WINDOW_COLOUR", "context", "new_figure", "figure", "subplots",
           "one_axes", "save", "colours", "summary_line", "unit_label", "signal_label", "decimate",
           "shade_window", "log_frequency_axis", "legend", "legend_height"]

#: Resolution of PNG figures [dots per inch] (vector formats have none).
DPI = 150
#: Points per drawn line at most: longer records are reduced to the minimum and maximum of
#: each of ``MAX_POINTS / 2`` stretches, which keeps a noisy signal's envelope.
MAX_POINTS = 2000
#: Fill of the part of the record outside a metric's window.
WINDOW_COLOUR = "0.92"
_FONT = {"font.size": 8.0, "axes.titlesize": 9.0, "axes.labelsize": 8.0,
         "legend.fontsize": 7.0, "xtick.labelsize": 7.0, "ytick.labelsize": 7.0}


def context():
    """The font sizes of every figure (wrap the drawing in it: text takes its size when
    it is made)."""
    import matplotlib

    return matplotlib.rc_context(_FONT)


def new_figure(width: float, height: float, left: float = 0.85, right: float = 0.25,
               top: float = 0.4, bottom: float = 0.55):
    """An empty figure of ``width`` x ``height`` inches and the :class:`GridSpec` keyword
    arguments that leave margins of ``left``, ``right``, ``top``, ``bottom`` inches (a
    fixed layout: matplotlib's constrained layout measures every label first, which
    takes longer than the drawing).

    Returns
    -------
    fig : Figure
    margins : dict
        ``left``, ``right``, ``top``, ``bottom`` as fractions, for ``add_gridspec``.
    """
    fig = Figure(figsize=(width, height))
    margins = {"left": left / width, "right": 1 - right / width,
               "top": 1 - top / height, "bottom": bottom / height}
    return fig, margins


def one_axes(entries: int, height: float, below_from: int):
    """A figure of one axes ``height`` inches high, with room under it for a legend of
    ``entries`` lines when ``entries > below_from``; returns ``(fig, ax, below)``."""
    below = entries > below_from
    bottom = 0.55 + (legend_height(entries) if below else 0.0)
    fig, margins = new_figure(9.0, height + bottom, bottom=bottom)
    return fig, fig.add_gridspec(1, 1, **margins).subplots(), below


def figure(nrows: int = 1, ncols: int = 1, height: float = 2.6, width: float = 8.0,
           sharex: bool = True):
    """A figure of ``nrows`` x ``ncols`` axes (each ``height`` inches high) in
    matplotlib's constrained layout, and its axes array (always 2-D); for figures drawn
    once in a while (identification), where the layout's cost does not matter."""
    fig = Figure(figsize=(width, height * nrows), layout="constrained")
    return fig, fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)


def subplots(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (8.0, 4.0),
             **kw):
    """``pyplot.subplots`` without pyplot: a figure in constrained layout and its axes
    (squeezed as pyplot squeezes them), for the report's figures, drawn once each."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **kw)


def save(fig: Figure, path: Path, fmt: str = DEFAULT_FORMAT) -> None:
    """Write ``fig`` to ``path`` as ``fmt`` (PNG at :data:`DPI`), without the date or
    software stamps that would make two runs' files differ."""
    check_format(fmt)
    metadata = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None},
                "pdf": {"CreationDate": None, "Creator": None, "Producer": None}}[fmt]
    extra = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}  # zlib's fastest
    import matplotlib

    with matplotlib.rc_context({"svg.hashsalt": "sea-fmu"}):
        fig.savefig(path, format=fmt, dpi=DPI, metadata=metadata, **extra)


def colours(n: int) -> list[str]:
    """``n`` distinguishable colours (matplotlib's cycle, then tab20)."""
    if n <= 10:
        return [f"C{i}" for i in range(n)]
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    return [matplotlib.colors.to_hex(cmap(i % 20)) for i in range(n)]


def summary_line(kind: str, v, name: str, units: dict[str, str]) -> str:
    """``variant: <the summary line sea-fmu run prints>`` of metric ``name`` of run ``v``
    (``not computed (why)`` where it failed)."""
    from sea_fmu.analysis.metrics import KINDS

    f = v.metrics.get(name) or {}
    if "error" in f:
        return f"{v.name}: not computed ({f['error']})"
    return f"{v.name}: {KINDS[kind].summary(f, units)}" if f else v.name


def unit_label(text: str, unit: str | None) -> str:
    """``text [unit]`` (``[1]`` for a dimensionless quantity; just ``text`` if the unit
    is unknown)."""
    return f"{text} [{unit}]" if unit else text


def signal_label(ref: str, units: dict[str, str]) -> str:
    """``instance.variable [unit]`` with the unit the FMU declares."""
    return unit_label(ref, units.get(ref, ""))


def decimate(t: np.ndarray, *ys: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, ...]:
    """``t`` and each of ``ys`` reduced to at most ``max_points`` points for drawing.

    A longer record is cut into ``max_points // 2`` stretches and each stretch drawn as
    its first sample's time with the stretch's minimum and maximum (in the order they
    occur), so peaks and a noise band keep their height; the first ``y`` chooses the
    samples, the others are taken at the same indices.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    if n <= max_points or not ys:
        return (t, *(np.asarray(y, dtype=float) for y in ys))
    buckets = max(1, max_points // 2)
    size = -(-n // buckets)                      # samples per stretch (the last may be short)
    y0 = np.asarray(ys[0], dtype=float)
    padded = np.concatenate([y0, np.full(buckets * size - n, y0[-1])]).reshape(buckets, size)
    base = np.arange(buckets) * size
    idx = np.unique(np.minimum(np.concatenate([base + np.argmin(padded, axis=1),
                                               base + np.argmax(padded, axis=1)]), n - 1))
    return (t[idx], *(np.asarray(y, dtype=float)[idx] for y in ys))


def shade_window(ax, t_first: float, t_last: float, after: float | None,
                 until: float | None, label: bool = True) -> None:
    """Grey out the part of ``[t_first, t_last]`` outside ``[after, until]`` (a metric's
    window), with one legend entry that says what the figures are taken from."""
    parts = []
    if after is not None and after > t_first:
        parts.append((t_first, after))
    if until is not None and until < t_last:
        parts.append((until, t_last))
    if not parts:
        return
    span = ("t >= " + f"{after:g} s" if until is None or until >= t_last else
            f"{after if after is not None else t_first:g} s <= t <= {until:g} s")
    for k, (a, b) in enumerate(parts):
        ax.axvspan(a, b, color=WINDOW_COLOUR, lw=0, zorder=0,
                   label=f"outside the metric window (figures from {span})"
                   if label and k == 0 else None)


def _nice_ticks(lo: float, hi: float) -> list[float]:
    """1-2-5 ticks per decade in ``[lo, hi]`` (fewer if the range spans many decades)."""
    decades = math.log10(hi / lo)
    mantissas = (1, 2, 5) if decades <= 3 else (1,)
    out = []
    for e in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1):
        for m in mantissas:
            v = m * 10.0 ** e
            if lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9):
                out.append(v)
    return out


def log_frequency_axis(ax, f_min: float, f_max: float, label: bool = True) -> None:
    """A logarithmic frequency axis over ``[f_min, f_max]`` [Hz] with 1-2-5 ticks labelled
    ``%g`` and no minor labels (matplotlib's defaults label minor ticks on short ranges,
    where they overlap)."""
    ax.set_xscale("log")
    ax.set_xlim(f_min, f_max)
    ticks = _nice_ticks(f_min, f_max)
    if len(ticks) < 2:
        ticks = [f_min, f_max]
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    if label:
        ax.set_xlabel("frequency [Hz]")


def legend_height(entries: int, ncols: int = 1) -> float:
    """Inches a legend of ``entries`` lines in ``ncols`` columns takes below a figure."""
    return 0.2 + 0.145 * math.ceil(entries / ncols)


def legend(ax, loc: str = "best", ncols: int = 1, handles: Sequence | None = None,
           below: bool = False) -> None:
    """A small legend (entries may be summary lines); ``below``: under the figure's axes,
    outside them, in one column (for many entries, so that none hides the data; summary
    lines are too long for two)."""
    kw = {"ncols": ncols, "frameon": True, "framealpha": 0.85,
          "fontsize": _FONT["legend.fontsize"]}
    if handles is not None:
        kw["handles"] = list(handles)
    if below:  # in the bottom margin the figure left for it (legend_height)
        hs, labels = ax.get_legend_handles_labels()
        kw["ncols"] = 1
        ax.figure.legend(hs, labels, loc="lower center", bbox_to_anchor=(0.5, 0.005), **kw)
    else:
        ax.legend(loc=loc, **kw)
