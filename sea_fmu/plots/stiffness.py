"""Figure of a ``stiffness`` metric: torque against angle of every variant on one axes.

Each variant's loop inside the metric's window (its raw record where the fit failed),
its least-squares line in the same colour (the legend entry is the variant's summary
line), and each distinct target stiffness as a dashed black line through the origin.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sea_fmu.plots import style

__all__ = ["draw"]


def draw(spec: Any, name: str, runs: list, units: dict[str, str], scenario: str):
    """The figure of stiffness metric ``name`` over ``runs``."""
    fig, ax, below = style.one_axes(len(runs) + 2, 4.6, 5)
    cols = style.colours(len(runs))
    targets: list[float] = []
    lo, hi = np.inf, -np.inf
    for v, c in zip(runs, cols, strict=True):
        e = v.extras.get(name)
        if e is None or e.get("phi") is None or len(e["phi"]) == 0:
            phi, tau, fit = v.data[spec.angle], v.data[spec.torque], None
        else:
            phi, tau, fit = e["phi"], e["tau"], e["fit"]
        ph, ta = style.decimate(phi, tau)
        text = style.summary_line("stiffness", v, name, units)
        ax.plot(ph, ta, lw=0.6, color=c, alpha=0.75, label=text)
        if len(phi):
            lo, hi = min(lo, float(np.min(phi))), max(hi, float(np.max(phi)))
        if fit is not None:
            xs = np.array([np.min(phi), np.max(phi)])
            ax.plot(xs, -fit.K * xs + fit.intercept, color=c, lw=1.3)
        target = e.get("target") if e is not None else None
        if target is not None and not any(abs(target - t) <= 1e-12 * abs(t) for t in targets):
            targets.append(float(target))
    if targets and np.isfinite(lo):
        xs = np.array([lo, hi])
        for k, t in enumerate(targets):
            ax.plot(xs, -t * xs, color="k", ls="--", lw=0.8,
                    label="target stiffness -K phi (each I_d)" if k == 0 else None)
    ax.plot([], [], color="0.3", lw=1.3, label="least-squares line of each variant")
    ax.set_xlabel(style.signal_label(spec.angle, units))
    ax.set_ylabel(style.signal_label(spec.torque, units))
    window = f", t >= {spec.after:g} s" if spec.after is not None else ""
    ax.set_title(f"{scenario}: {name}, rendered stiffness -d {spec.torque} / d {spec.angle}"
                 f"{window}")
    ax.grid(True, alpha=0.3)
    style.legend(ax, loc="upper right", ncols=2 if below else 1, below=below)
    return fig
