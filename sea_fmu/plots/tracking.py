"""Figure of a ``tracking`` metric: the paper's Fig. 9 layout over every variant.

* top, full width: the reference and each variant's output on the same axes;
* below: each variant's command in a panel of its own, all on one shared scale (the
  paper's Fig. 9b/c), or, beyond :data:`MAX_COMMAND_PANELS` variants, overlaid in one;
* without a command: each variant's error ``reference - output`` below instead.

Each variant's legend entry is its summary line (units included); the part of the
record outside the metric's window is greyed out and says so in the legend.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sea_fmu.plots import style

__all__ = ["draw", "MAX_COMMAND_PANELS"]

#: Variants up to which each command gets a panel of its own (beyond: one overlaid panel).
MAX_COMMAND_PANELS = 4


def draw(spec: Any, name: str, runs: list, units: dict[str, str], scenario: str):
    """The figure of tracking metric ``name`` over ``runs`` (every run, also one whose
    figures failed: its record is drawn)."""
    n = len(runs)
    cols = style.colours(n)
    split = spec.command is not None and n <= MAX_COMMAND_PANELS
    ncmd = n if split else 1
    heights = [2.6, 1.8]
    gap = 0.62  # inches between rows: a row's time label and the next one's title
    below = n > 3
    entries = n + 2 if below else 0
    bottom = 0.5 + (style.legend_height(entries) if below else 0.0)
    width = 9.0
    height = sum(heights) + gap * (len(heights) - 1) + 0.4 + bottom
    fig, margins = style.new_figure(width, height, bottom=bottom)
    gs = fig.add_gridspec(len(heights), ncmd, height_ratios=heights,
                          hspace=gap / (sum(heights) / len(heights)), wspace=0.08, **margins)
    top = fig.add_subplot(gs[0, :])
    err = None if spec.command else fig.add_subplot(gs[-1, :], sharex=top)
    cmd_axes = []
    if spec.command:
        for k in range(ncmd):
            share = {"sharey": cmd_axes[0]} if cmd_axes else {}
            cmd_axes.append(fig.add_subplot(gs[1, k], sharex=top, **share))
    t_first = min(float(v.data["time"][0]) for v in runs)
    t_last = max(float(v.data["time"][-1]) for v in runs)

    first = runs[0].data
    shared = all(v.data.shape == first.shape and np.array_equal(v.data[spec.reference],
                                                                 first[spec.reference])
                 for v in runs)
    for k, (v, c) in enumerate(zip(runs, cols, strict=True)):
        d = v.data
        t, r, y = style.decimate(d["time"], d[spec.reference], d[spec.output])
        if shared and k == 0:  # one reference for every variant
            top.plot(t, r, color="k", lw=1.6, ls="--", label=f"reference {spec.reference}",
                     zorder=3)
        elif not shared:       # each variant's own (e.g. tau_d = I_d phi_L)
            top.plot(t, r, color=c, lw=1.0, ls="--", zorder=3, label=(
                f"reference {spec.reference} of each variant (dashed)" if k == 0 else None))
        top.plot(t, y, color=c, lw=0.9, label=style.summary_line("tracking", v, name, units))
        if err is not None:
            te, e = style.decimate(d["time"], d[spec.reference] - d[spec.output])
            err.plot(te, e, color=c, lw=0.7, label=v.name)
        else:
            a = cmd_axes[runs.index(v)] if split else cmd_axes[0]
            tc, u = style.decimate(d["time"], d[spec.command])
            a.plot(tc, u, color=c, lw=0.6, label=v.name)
            if split:
                a.set_title(f"{v.name}: {spec.command}", fontsize=8)
    for k, a in enumerate([top, *cmd_axes, *([err] if err is not None else [])]):
        style.shade_window(a, t_first, t_last, spec.after, spec.until, label=k == 0)
        a.grid(True, alpha=0.3)
        a.set_xlim(t_first, t_last)
    top.set_ylabel(style.unit_label("torque" if units.get(spec.output) == "N.m" else
                                    spec.output, units.get(spec.output, "")))
    top.set_title(f"{scenario}: {name} ({spec.output} following {spec.reference}), "
                  f"{n} variant{'s' if n != 1 else ''}")
    if below:
        style.legend(top, ncols=2, below=True)
    else:  # room above the curves for the legend's lines
        lo, hi = top.get_ylim()
        top.set_ylim(lo, hi + (hi - lo) * 0.11 * (n + 2))
        style.legend(top, loc="upper right")
    for k, a in enumerate(cmd_axes):
        if k == 0:
            a.set_ylabel(style.signal_label(spec.command, units))
        else:
            a.tick_params(labelleft=False)
        a.set_xlabel("time [s]")
    if cmd_axes and not split:
        style.legend(cmd_axes[0], loc="upper right", ncols=min(4, n))
        cmd_axes[0].set_title(f"{spec.command}, every variant on one scale", fontsize=8)
    if err is not None:
        err.set_ylabel(style.unit_label("error", units.get(spec.output, "")))
        err.set_xlabel("time [s]")
        err.set_title(f"error {spec.reference} - {spec.output}", fontsize=8)
    top.tick_params(labelbottom=False)
    return fig
