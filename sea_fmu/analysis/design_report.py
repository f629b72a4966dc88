"""The design figures of ``sea-fmu design``: both designs, as a dict or a table.

Kept apart from the CLI so the library (and the report) can use it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sea_fmu.analysis.loop import summarise
from sea_fmu.core.controller import check_sample_time
from sea_fmu.core.discrete import check_sampled_loop
from sea_fmu.core.errors import DesignError, ParameterError, SeaFmuError
from sea_fmu.core.params import DesignWeights, PIGains, SeaParams, check_value
from sea_fmu.core.synthesis import (
    PADE_ORDER,
    TorqueDesign,
    check_pade_order,
    design_pi,
    design_two_dof,
)

#: Names ``--set`` accepts, with the group each belongs to.
SETTABLE = {
    **{n: "sea" for n in ("J_A", "b_f", "K_s", "K_pv", "K_iv", "T_d")},
    **{n: "weights" for n in ("rho", "lam", "k")},
    **{n: "gains" for n in ("Kp", "Ki")},
    "Ts": "Ts",
    "pade_order": "pade_order",
}


def parse_settings(items: list[str]) -> dict[str, float]:
    """Parse ``NAME=VALUE`` strings.

    Raises
    ------
    ParameterError
        On a malformed item, an unknown name or a non-numeric value.
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise ParameterError(item, "expected NAME=VALUE")
        if name not in SETTABLE:
            raise ParameterError(name, f"unknown name; use one of {', '.join(SETTABLE)}")
        out[name] = check_value(name, value, minimum=None)
    return out


def design_figures(settings: dict[str, float] | None = None) -> dict[str, Any]:
    """Synthesise the 2-DOF and PI designs and return the figures as plain data.

    Parameters
    ----------
    settings : dict
        Overrides of the names in :data:`SETTABLE`.

    Returns
    -------
    dict
        Keys ``plant``, ``C1``, ``C2``, ``G1``, ``CL`` (``{"num", "den"}``,
        highest power first, unnormalised), ``plant_monic`` (the plant with its
        denominator divided by its leading coefficient, as the paper prints ``P(s)``),
        ``bandwidth_hz``,
        ``phase_at_bandwidth_deg``, ``closed_loop_poles``, ``margins``,
        ``noise_gain``, ``Ts`` and the same figures for the PI under ``pi``.

    Raises
    ------
    ParameterError
        If a value is out of its range (``Ts`` out of :data:`sea_fmu.core.controller.TS_RANGE`).
    DesignError
        If a design cannot be synthesised or analysed for these values.
    """
    settings = dict(settings or {})
    given = ", ".join(f"{k}={v:g}" for k, v in settings.items()) or "the defaults"
    groups: dict[str, dict[str, float]] = {"sea": {}, "weights": {}, "gains": {}}
    Ts = settings.pop("Ts", 1e-3)
    Ts = check_sample_time(Ts)
    order = check_pade_order(settings.pop("pade_order", PADE_ORDER))
    for name, value in settings.items():
        groups[SETTABLE[name]][name] = value
    try:
        sea = SeaParams(**groups["sea"])
        two = design_two_dof(sea, DesignWeights(**groups["weights"]), pade_order=order)
        pi = design_pi(sea, PIGains(**groups["gains"]), pade_order=order)
        for d in (two, pi):  # the controllers' rule, at the sample time this reports
            check_sampled_loop(d, Ts)
        out = _figures(two, Ts)
        out["pi"] = _figures(pi, Ts)
    except SeaFmuError:
        raise
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        # the synthesis or the analysis overflowed for extreme values (e.g. rho=1e300)
        raise DesignError(f"the design cannot be computed for {given}: "
                          f"{type(exc).__name__}: {exc}") from None
    out["Ts"] = Ts
    out["parameters"] = {**sea.as_dict(), **DesignWeights(**groups["weights"]).as_dict(),
                         **PIGains(**groups["gains"]).as_dict(), "pade_order": order}
    return out


def _figures(d: TorqueDesign, Ts: float) -> dict[str, Any]:
    s = summarise(d, Ts)
    return {
        "structure": d.structure.name.lower().replace("two_dof", "2-dof"),
        "plant": d.plant.as_dict(),
        "plant_monic": monic(d.plant.num, d.plant.den),
        "C1": d.C1.as_dict(),
        "C2": d.C2.as_dict(),
        "G1": d.G1.as_dict(),
        "CL": d.CL.as_dict(),
        "bandwidth_hz": s.bandwidth_hz,
        "phase_at_bandwidth_deg": s.phase_at_bandwidth_deg,
        "closed_loop_poles": [[float(p.real), float(p.imag)] for p in s.closed_loop_poles],
        "margins": s.margins.as_dict(),
        "noise_gain": s.noise.as_dict(),
        "internally_stable": d.is_internally_stable(),
        "sampled_loop_stable": bool(np.isfinite(s.noise.torque)),
    }


def monic(num, den) -> dict[str, list[float]]:
    """``num/den`` with both divided by ``den``'s leading coefficient (highest power
    first): ``P(s) = (3.2056 s + 94.38) / (s^3 + 74.78 s^2 + 2020.1 s)`` for Table 1."""
    lead = float(den[0])
    return {"num": [float(c) / lead for c in num], "den": [float(c) / lead for c in den]}


def _poly(c: list[float]) -> str:
    n = len(c) - 1
    terms = []
    for i, v in enumerate(c):
        power = n - i
        if v == 0:
            continue
        s = {0: "", 1: " s"}.get(power, f" s^{power}")
        terms.append(("+" if v > 0 else "-") + s.lstrip() if abs(v) == 1 and power
                     else f"{v:+.6g}{s}")
    return " ".join(terms).lstrip("+") or "0"


def format_table(fig: dict[str, Any]) -> str:
    """A readable text table of :func:`design_figures`."""
    lines = []
    for key, title in (("", "2-DOF H2 design"), ("pi", "PI baseline")):
        f = fig[key] if key else fig
        lines.append(f"== {title} ==")
        names = ["plant", "C1", "C2", "G1"] + (["CL"] if not key else [])
        for name in names:
            lines.append(f"  {name:<5} num: {_poly(f[name]['num'])}")
            lines.append(f"  {'':<5} den: {_poly(f[name]['den'])}")
            if name == "plant":
                p = f["plant_monic"]
                lines.append(f"  {'':<5} normalised (monic denominator): P(s) = "
                             f"({_poly(p['num'])}) / ({_poly(p['den'])})")
        m = f["margins"]
        poles = ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in
                          f["closed_loop_poles"])
        rows = [
            ("-3 dB bandwidth of G1", f"{f['bandwidth_hz']:.3f} Hz"),
            ("phase at bandwidth", f"{f['phase_at_bandwidth_deg']:.1f} deg"),
            ("gain margin (P C2)", f"{m['gain_margin_db']:.1f} dB"),
            ("phase margin (P C2)", f"{m['phase_margin_deg']:.1f} deg"),
            ("sensitivity peak Ms", f"{m['Ms']:.4f}"),
            (f"noise -> torque (Ts={fig['Ts']:g} s)", f"{f['noise_gain']['torque']:.4g} N.m/N.m"),
            ("noise -> command", f"{f['noise_gain']['command']:.4g} rad/s/N.m"),
            ("closed-loop poles", poles),
            ("internally stable", str(f["internally_stable"])),
            (f"sampled loop stable at Ts={fig['Ts']:g} s", str(f["sampled_loop_stable"])),
        ]
        width = max(len(r[0]) for r in rows)
        lines += [f"  {a:<{width}}  {b}" for a, b in rows]
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
