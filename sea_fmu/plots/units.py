"""Units of a metric's figures, for axis labels (``tracking.rms_error [N.m]``).

A figure's unit follows from its metric's kind and the signals it reads: an error is in
the unit of the output, a stiffness in torque per angle, a ``*_hz`` figure in Hz. The
units of the signals are those of the FMUs' interfaces (``units``: ``instance.variable``
-> unit, as :attr:`sea_fmu.cosim.runner.RunResult.units` holds them). No matplotlib here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["figure_unit", "column_unit", "sweep_units"]

_BY_SUFFIX = (("_hz", "Hz"), ("_deg", "deg"), ("_db", "dB"), ("_s", "s"))
_COUNTS = {"n_samples", "n_saturated", "n_bins", "n_extrema", "episodes"}


def _ratio(num: str, den: str) -> str:
    if not num and not den:
        return ""
    return "1" if num == den else f"{num or '1'}/{den or '1'}"


def figure_unit(spec: Any, key: str, units: Mapping[str, str]) -> str:
    """The unit of figure ``key`` (``a.b`` for a nested one, e.g. ``theory.K``) of the
    metric ``spec`` (``""`` if not known)."""
    leaf = key.rsplit(".", 1)[-1]
    for suffix, unit in _BY_SUFFIX:
        if leaf.endswith(suffix):
            return unit
    if leaf in _COUNTS:
        return "1"
    kind = getattr(spec, "kind", "")

    def of(field: str) -> str:
        ref = getattr(spec, field, None)
        return units.get(ref, "") if isinstance(ref, str) else ""

    rules: dict[str, dict[str, str]] = {
        "tracking": {"rms_error": of("output"), "max_error": of("output"),
                     "rms_reference": of("reference"), "relative_rms": "1",
                     "command_rms": of("command"), "command_max_abs": of("command")},
        "noise": {"std": of("signal")},
        "saturation": {"limit": of("signal"), "fraction": "1"},
        "stiffness": {"K": _ratio(of("torque"), of("angle")),
                      "target": _ratio(of("torque"), of("angle")),
                      "intercept": of("torque"), "r2": "1", "ratio": "1"},
        "frf": {"reference_gain": _ratio(of("output"), of("input"))},
        "damping": {"first_amplitude": of("signal"), "log_decrement": "1",
                    "decay_ratio": "1", "damping_ratio": "1", "damping_ratio_min": "1"},
    }
    return rules.get(kind, {}).get(leaf, "")


def column_unit(column: str, metrics: Mapping[str, Any], units: Mapping[str, str]) -> str:
    """The unit of a table column: ``instance.variable`` (a parameter or signal, from
    ``units``) or ``metric.figure`` (``metrics``: metric name -> spec)."""
    if column in units:
        return units[column]
    name, _, key = column.partition(".")
    if name in metrics and key:
        return figure_unit(metrics[name], key, units)
    return ""


def sweep_units(sweep: Any) -> tuple[dict[str, Any], dict[str, str]]:
    """Metric name -> spec, and ``instance.variable`` -> unit of every parameter and
    signal of the sweep's FMUs (a :class:`sea_fmu.sweep.spec.Sweep`): what
    :func:`column_unit` takes for the sweep's table."""
    prep = sweep.prepared
    units: dict[str, str] = {}
    for inst, info in prep.infos.items():
        for var in info.variables:
            units[f"{inst}.{var}"] = info.unit(var)
    return dict(prep.scenario.active_metrics()), units
