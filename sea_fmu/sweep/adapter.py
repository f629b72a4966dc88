"""The one module of :mod:`sea_fmu.sweep` that calls :mod:`sea_fmu.cosim`.

Everything the sweep needs from the co-simulation layer goes through here, so a
change there is a change in this file only:

* reading a scenario file and its YAML with line numbers (the scenario module's
  loader and error-location helpers, re-exported under plain names);
* :func:`prepare`: a scenario checked once, completely (FMUs, every variant's
  parameters, costs), through :func:`sea_fmu.cosim.runner.prepare`;
* :func:`parameter_info`: what a swept parameter is (causality, type, nominal value);
* :func:`typed_value` and :func:`builtin_problems`: a sample's values checked as
  the scenario's own parameters are (the FMU variable's type and declared range,
  then the core's ranges of a built-in model);
* the file helpers :mod:`.inputs` needs (the readers, path resolution, limits);
* :func:`run_sample`: one (sample, variant) run through
  :func:`sea_fmu.cosim.runner.run`, its metrics flattened to ``metric.figure``
  columns, and a failed or unstable run turned into a status and a message.

A sample is run as a variant of its own: the variant's overrides with the
sample's values laid over them (a swept parameter is never also set by a
variant: :mod:`.spec` refuses that), in a copy of the prepared scenario whose
only run it is. The sample's values are not checked again by the core before
the run (that costs as much as the run): the FMUs check them at
initialisation, and a value they refuse is a failed row with their message.

Where the compiled loop runs the variant (every FMU native), a process makes the
variant's plan once (:func:`sea_fmu.cosim.compiled.compiled_plan` of its master)
and runs each sample on that plan with the sample's values
(:meth:`~sea_fmu.cosim.compiled.CompiledPlan.with_parameters`), instead of making
the master and the plan again for every run (a third of a 5000-step run); the
record and the metrics are those of :func:`sea_fmu.cosim.runner.run`, number for
number. A run that fails that way is run again through
:func:`~sea_fmu.cosim.runner.run`, so its row carries the usual message.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from sea_fmu.core.errors import ParameterError, SeaFmuError
from sea_fmu.core.params import check_variable_value
from sea_fmu.core.sources import MAX_TABLE_BYTES, read_regular_file
from sea_fmu.cosim import compiled, limits, record, runner
from sea_fmu.cosim.master import SimulationError
from sea_fmu.cosim.runner import Prepared
from sea_fmu.cosim.scenario.checks import _instance_problems, builtin_model
from sea_fmu.cosim.scenario.fmus import resolve_fmu, set_values
from sea_fmu.cosim.scenario.load import parse_scenario
from sea_fmu.cosim.scenario.location import by_line, clean_loc, fmt_loc, line_map, load_yaml, where
from sea_fmu.cosim.scenario.location import message as pydantic_message
from sea_fmu.cosim.scenario.schema import BUILTIN_FMUS, Scenario, ScenarioError, Variant, table_path
from sea_fmu.cosim.tempdirs import make_temp_dir, remove_stale

__all__ = ["Prepared", "Scenario", "ScenarioError", "SeaFmuError", "MAX_SCENARIO_BYTES",
           "read_text", "load_yaml", "line_map", "where", "fmt_loc", "clean_loc",
           "pydantic_message", "by_line", "parse_scenario", "prepare", "variant_names",
           "metric_names", "parameter_info", "typed_value", "builtin_problems", "run_sample",
           "STATUSES", "read_regular_file", "resolve_fmu", "table_path", "BUILTIN_FMUS",
           "MAX_FMU_BYTES", "MAX_TABLE_BYTES", "make_temp_dir", "remove_stale", "limits"]

#: Largest scenario file (the scenario loader's limit).
MAX_SCENARIO_BYTES = limits.MAX_SCENARIO_BYTES
#: Largest FMU archive (or folder).
MAX_FMU_BYTES = limits.MAX_FMU_BYTES

#: Row statuses: a run that finished with every metric finite; one that failed (the
#: FMU or master message); one with a non-finite figure; one with a metric that could
#: not be computed; one whose worker process died while running it.
STATUSES = ("ok", "failed", "nonfinite", "metric-error", "crashed")


def read_text(path: Path) -> str:
    """The text of a scenario file, read as the scenario loader reads it.

    Raises
    ------
    ScenarioError
        If it cannot be read, is larger than ``MAX_SCENARIO_BYTES`` or is not UTF-8.
    """
    try:
        return read_regular_file(Path(path), MAX_SCENARIO_BYTES).decode("utf-8")
    except OSError as exc:
        raise ScenarioError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{path}: not UTF-8 text ({exc.reason})"]) from None


def prepare(scenario: Scenario, native: bool = False, stop_time: float | None = None) -> Prepared:
    """Check ``scenario`` once for runs that write nothing (every variant, FMUs built).

    Raises
    ------
    ScenarioError
        Listing every problem.
    """
    return runner.prepare(scenario, None, stop_time, None, write=False, native=native)


def variant_names(prepared: Prepared) -> list[str]:
    """The names of the scenario's runs (its variants times its ``grid:``), in order."""
    return [v.name for v in prepared.runs]


def metric_names(prepared: Prepared) -> list[str]:
    """The names of the scenario's metrics (the first part of a ``metric.figure`` column)."""
    return prepared.scenario.metric_names()


def parameter_info(prepared: Prepared, ref: str) -> tuple[str, str, Any] | None:
    """``(causality, type, nominal value)`` of ``instance.variable``, or ``None`` if unknown.

    The nominal value is the instance's ``parameters`` entry, else the FMU's start
    value (``None`` if it has none).
    """
    inst, _, name = ref.partition(".")
    info = prepared.infos.get(inst)
    var = info.variables.get(name) if info is not None else None
    if var is None:
        return None
    given = prepared.scenario.instances[inst].parameters
    nominal = given[name] if name in given else info.parameter_starts().get(name)
    return var.causality, var.type, nominal


def typed_value(prepared: Prepared, ref: str, value: Any) -> Any:
    """``value`` as ``instance.variable`` takes it, checked as every setting is.

    :func:`sea_fmu.core.params.check_variable_value`: the variable's declared type
    decides (a Real takes a finite number, not a Boolean; an Integer a whole number
    within 32 bits, ``2.0`` given as 2, ``2.5`` refused; a Boolean only true or
    false; a String a string), then its declared ``min`` and ``max``.

    Raises
    ------
    ParameterError
        ``instance.variable: expected ..., got ...`` (a ``ValueError``).
    """
    inst, _, name = ref.partition(".")
    info = prepared.infos.get(inst)
    var = info.variables.get(name) if info is not None else None
    if var is None:
        raise ParameterError(ref, "unknown variable")
    return check_variable_value(var, value, ref, text=False)


def builtin_problems(prepared: Prepared, variant: str, overrides: dict[str, Any],
                     cache: dict | None = None) -> list[tuple[str, str]]:
    """``(instance, message)`` of what the core refuses in ``variant`` with ``overrides``.

    The rule :func:`sea_fmu.cosim.scenario.checks.builtin_problems` applies to the
    scenario's own runs (the ranges of :mod:`sea_fmu.core.params` and the models'
    constructors, a controller's ``Ts`` against the step), applied to the instances
    of a sea-fmu model that the overrides touch. ``cache`` (a dict the caller keeps)
    checks equal parameter sets once.
    """
    cache = {} if cache is None else cache
    sc = prepared.scenario
    base = next(v for v in prepared.runs if v.name == variant)
    touched = {ref.partition(".")[0] for ref in overrides}
    out = []
    for inst in sc.instances:
        info = prepared.infos.get(inst)
        model = builtin_model(info) if inst in touched and info is not None else None
        if model is None:
            continue
        values = info.parameter_starts()
        values.update(set_values(sc, base, inst))
        values.update({ref.partition(".")[2]: v for ref, v in overrides.items()
                       if ref.partition(".")[0] == inst})
        key = (inst, tuple(sorted((k, repr(v)) for k, v in values.items())))
        if key not in cache:
            cache[key] = _instance_problems(model, values, info.parameter_starts(),
                                            sc.time.step)
        out += [(inst, msg) for _, msg in cache[key]]
    return out


def _flatten(prefix: str, figures: dict[str, Any], out: dict[str, float | int]) -> None:
    """Numeric figures of a metric as ``prefix.key`` columns (nested dicts as ``a.b.c``)."""
    for key, value in figures.items():
        if isinstance(value, bool):
            out[f"{prefix}.{key}"] = int(value)
        elif isinstance(value, int):
            out[f"{prefix}.{key}"] = value
        elif isinstance(value, float):
            out[f"{prefix}.{key}"] = value
        elif isinstance(value, dict):
            _flatten(f"{prefix}.{key}", value, out)


def run_sample(prepared: Prepared, overrides: dict[str, Any], variant: str) -> dict[str, Any]:
    """Run ``variant`` of the prepared scenario with ``overrides`` laid over it.

    Parameters
    ----------
    prepared : Prepared
        From :func:`prepare`.
    overrides : dict
        ``"instance.parameter" -> value`` of the sample (noise seeds included).
    variant : str
        One of :func:`variant_names`.

    Returns
    -------
    dict
        ``status`` (one of :data:`STATUSES`), ``error`` (``""`` when ok),
        ``metrics`` (``"metric.figure" -> float``, figures of every metric that
        could be computed; a missing figure is ``None`` in the table) and
        ``engine`` (``compiled`` or ``python``).

    Raises
    ------
    KeyError
        If ``variant`` is not a run of the scenario.
    KeyboardInterrupt
        On Ctrl-C or SIGTERM (the run is not a row then).
    """
    base = next((v for v in prepared.runs if v.name == variant), None)
    if base is None:
        raise KeyError(f"unknown variant {variant!r}; known: {variant_names(prepared)}")
    over = dict(base.overrides)
    for ref, value in overrides.items():
        inst, _, name = ref.partition(".")
        over[(inst, name)] = value
    sample = Variant(base.name, over)
    metrics, engine = _run_on_plan(prepared, sample), "compiled"
    if metrics is None:
        one = dataclasses.replace(prepared, runs=[sample], write=False)
        try:
            result = runner.run(one, plots=False, progress=False)[base.name]
        except SimulationError as exc:
            return {"status": "failed", "error": " ".join(str(exc).split()), "metrics": {},
                    "engine": ""}
        except (SeaFmuError, ArithmeticError, ValueError, OSError) as exc:
            # the FMUs or the core refused the sample's values (e.g. a negative inertia)
            text = " ".join(str(exc).split()) or type(exc).__name__
            return {"status": "failed", "error": f"{type(exc).__name__}: {text}",
                    "metrics": {}, "engine": ""}
        metrics, engine = result.metrics, getattr(result, "engine", "")
    flat: dict[str, float] = {}
    errors: list[str] = []
    bad: list[str] = []
    for name, figures in metrics.items():
        if "error" in figures:
            errors.append(f"{name}: {figures['error']}")
        mine: dict[str, float] = {}
        _flatten(name, figures, mine)
        if "note" not in figures:  # a note explains a NaN (e.g. no oscillation to measure)
            bad += [k for k, v in mine.items() if not math.isfinite(v)]
        flat.update(mine)
    status, error = "ok", ""
    if errors:
        status, error = "metric-error", "; ".join(errors)
    elif bad:
        status = "nonfinite"
        error = "not finite: " + ", ".join(f"{k} = {flat[k]!r}" for k in bad)
    return {"status": status, "error": error, "metrics": flat, "engine": engine}


#: This process's compiled plans of the variants it ran: ``[prepared, {(variant, the
#: overridden parameters): plan or None}]`` (``None``: the compiled loop does not run it).
_PLANS: list[Any] = [None, {}]


def _variant_plan(prepared: Prepared, sample: Variant) -> compiled.CompiledPlan | None:
    """The compiled plan of ``sample``'s variant, made once per process (from the first
    sample's master: :meth:`~sea_fmu.cosim.compiled.CompiledPlan.with_parameters`
    replaces every value)."""
    if _PLANS[0] is not prepared:
        _PLANS[:] = [prepared, {}]
    plans = _PLANS[1]
    key = (sample.name, tuple(sample.overrides))
    if key not in plans:
        try:
            plans[key] = compiled.compiled_plan(
                runner.build_master(prepared.scenario, prepared.infos, sample))
        except Exception:  # not native, or a failure: runner.run runs it and says why
            plans[key] = None
    return plans[key]


def _run_on_plan(prepared: Prepared, sample: Variant) -> dict[str, Any] | None:
    """The metrics of ``sample`` run on its variant's compiled plan, or ``None`` if it
    cannot be run that way or failed (:func:`run_sample` runs it the usual way then)."""
    plan = _variant_plan(prepared, sample)
    if plan is None:
        return None
    sc = prepared.scenario
    mine = plan.with_parameters({inst: set_values(sc, sample, inst) for inst in sc.instances})
    if mine is None:
        return None
    try:
        data = compiled.run_compiled(mine, sink=record.ArraySink(
            record.record_dtype(mine.columns), mine.n_rows))
        figures, _ = runner.compute_metrics(sc, prepared.infos, sample, data)
    except Exception:  # the usual run fails alike, in its words (Ctrl-C is no Exception)
        return None
    return figures
