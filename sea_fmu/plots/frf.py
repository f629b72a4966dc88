"""Figure of an ``frf`` metric: Bode plot of every variant's estimate and its design's G1.

The magnitude and phase of each variant's estimate (dots) and of the theoretical ``G1``
of its controller (line, same colour), the -3 dB level of the estimate's low-frequency
gain, and the bandwidth markers: a dotted line at the estimate's -3 dB frequency and a
dash-dotted one at G1's, each named in the legend with its value, or "not reached in
band" where the estimate stays above -3 dB over the excited band.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sea_fmu.plots import style

__all__ = ["draw"]


def draw(spec: Any, name: str, runs: list, units: dict[str, str], scenario: str):
    """The Bode figure of frf metric ``name`` over the runs whose estimate exists
    (``None`` if none has one)."""
    items = [(v, v.extras.get(name)) for v in runs]
    items = [(v, e) for v, e in items if e is not None]
    if not items:
        return None
    return _draw(spec, name, items, units, scenario, len(runs))


def _draw(spec, name, items, units, scenario, n_runs):
    cols = style.colours(len(items))
    entries = len(items) * 4
    bottom = 0.5 + style.legend_height(entries)
    fig, margins = style.new_figure(9.0, 5.6 + bottom, bottom=bottom)
    mag, ph = fig.add_gridspec(2, 1, hspace=0.12, **margins).subplots(sharex=True)
    f_lo = min(float(e["estimate"].f[0]) for _, e in items)
    f_hi = max(float(e["estimate"].f[-1]) for _, e in items)
    f_lo = min(f_lo, spec.f_min) if spec.f_min > 0 else f_lo   # the band asked for
    f_hi = max(f_hi, spec.f_max)
    gain_unit = _ratio_unit(units.get(spec.output, ""), units.get(spec.input, ""))
    for (v, e), c in zip(items, cols, strict=True):
        est, G1, f = e["estimate"], e["theory"], v.metrics.get(name, {})
        m_db = est.magnitude_db
        mag.plot(est.f, m_db, ".", ms=2.5, color=c,
                 label=style.summary_line("frf", v, name, units)
                 .replace(f"{v.name}: ", f"{v.name}: estimate ({est.method}): ", 1))
        ph.plot(est.f, est.phase_deg, ".", ms=2.5, color=c)
        if G1 is not None:
            ff = np.logspace(np.log10(max(est.f[0], 1e-3)), np.log10(est.f[-1]), 300)
            H = G1(2j * np.pi * ff)
            mag.plot(ff, 20 * np.log10(np.abs(H)), "-", lw=1.1, color=c, alpha=0.8,
                     label=f"{v.name}: theory G1 of its controller's design")
            ph.plot(ff, np.degrees(np.unwrap(np.angle(H))), "-", lw=1.1, color=c, alpha=0.8)
        if "reference_gain" in f:
            level = 20 * np.log10(f["reference_gain"] / math.sqrt(2))
            mag.axhline(level, color=c, ls="--", lw=0.7,
                        label=f"{v.name}: -3 dB below the lowest bin's gain "
                              f"({level:.2f} dB)")
        bw = f.get("bandwidth_hz")
        if bw is not None and not math.isnan(bw):
            for a in (mag, ph):
                a.axvline(bw, color=c, ls=":", lw=1.0,
                          label=f"{v.name}: estimate's -3 dB bandwidth" if a is mag else None)
        th_bw = (f.get("theory") or {}).get("bandwidth_hz")
        if th_bw is not None and f_lo <= th_bw <= f_hi:
            for a in (mag, ph):
                a.axvline(th_bw, color=c, ls="-.", lw=0.9,
                          label=f"{v.name}: G1's -3 dB bandwidth" if a is mag else None)
    for a in (mag, ph):
        style.log_frequency_axis(a, f_lo, f_hi, label=a is ph)
        a.grid(True, which="major", alpha=0.3)
    mag.set_ylabel(style.unit_label(f"|{spec.output} / {spec.input}|", gain_unit))
    ph.set_ylabel("phase [deg]")
    left = "" if len(items) == n_runs else f" ({n_runs - len(items)} without an estimate)"
    mag.set_title(f"{scenario}: {name}, {spec.output} / {spec.input}, "
                  f"{spec.f_min:g}-{spec.f_max:g} Hz{left}")
    style.legend(mag, ncols=2, below=True)
    return fig


def _ratio_unit(num: str, den: str) -> str:
    """The unit of a gain ``num / den``, as dB of it (``dB re 1``, ``dB re 1 N.m/rad``)."""
    if not num and not den:
        return ""
    if num == den:
        return "dB"
    return f"dB re 1 {num or '1'}/{den or '1'}"
