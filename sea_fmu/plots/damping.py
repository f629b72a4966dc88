"""Figure of a ``damping`` metric: every variant's signal and the extrema the decay is
measured from (circles), the part before the metric's window greyed out."""

from __future__ import annotations

from typing import Any

from sea_fmu.plots import style

__all__ = ["draw"]


def draw(spec: Any, name: str, runs: list, units: dict[str, str], scenario: str):
    """The figure of damping metric ``name`` over ``runs``."""
    fig, ax, below = style.one_axes(len(runs) + 2, 3.8, 6)
    cols = style.colours(len(runs))
    t_first = min(float(v.data["time"][0]) for v in runs)
    t_last = max(float(v.data["time"][-1]) for v in runs)
    marked = False
    for v, c in zip(runs, cols, strict=True):
        text = style.summary_line("damping", v, name, units)
        t, x = style.decimate(v.data["time"], v.data[spec.signal])
        ax.plot(t, x, lw=0.9, color=c, label=text)
        e = v.extras.get(name)
        if e is not None and e.get("decay") is not None and e["decay"].extrema_t:
            d = e["decay"]
            ax.plot(d.extrema_t, d.extrema_x, "o", ms=4, mfc="none", color=c)
            marked = True
    if marked:
        ax.plot([], [], "o", ms=4, mfc="none", color="0.3",
                label="extrema the decay is measured from")
    style.shade_window(ax, t_first, t_last, spec.after, spec.until)
    ax.set_xlim(t_first, t_last)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(style.signal_label(spec.signal, units))
    ax.set_title(f"{scenario}: {name} (damping of {spec.signal})")
    ax.grid(True, alpha=0.3)
    style.legend(ax, loc="upper right", ncols=2 if below else 1, below=below)
    return fig
