"""The checks of a scenario beyond its schema: cross-references, then against the FMUs
(variables, the built-in FMUs' parameter ranges, the controller's step rule, costs)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.sources import (
    Source,
    SourceError,
)
from sea_fmu.cosim import limits
from sea_fmu.cosim.fmi import ModelInfo, is_model_exchange
from sea_fmu.cosim.plan import (
    order_problems,
    recordable_problem,
    settable_problem,
    variable_problem,
)

from .fmus import effective_parameters, model_info, recorded_refs, resolve_fmu
from .location import by_line, fmt_loc, where
from .schema import (
    BUILTIN_FMUS,
    IDENT,
    REF_PATTERN,
    SAFE_NAME,
    ChirpSpec,
    Scenario,
    ScenarioError,
    SineSpec,
    SumSpec,
    TableSpec,
    Variant,
    split_ref,
    table_path,
)

# ----------------------------------------------------------------------------- semantics


def _ref_problem(ref: Any, instances: set[str]) -> str | None:
    if not isinstance(ref, str):
        return None
    m = REF_PATTERN.match(ref)
    if not m:
        return None  # reported by pydantic
    if m.group(1) not in instances:
        known = ", ".join(sorted(instances)) or "none"
        return f"unknown instance {m.group(1)!r} (instances: {known})"
    return None


def _raw_refs(data: dict) -> list[tuple[tuple, Any]]:
    """``(location, value)`` of every ``instance.variable`` in the raw data's connections,
    sources and record."""
    refs: list[tuple[tuple, Any]] = []
    for i, c in enumerate(data.get("connections") or []):
        if isinstance(c, dict):
            refs += [(("connections", i, key), c.get(key)) for key in ("from", "to")]
    if isinstance(data.get("sources"), dict):
        refs += [(("sources", k), k) for k in data["sources"]]
    if isinstance(data.get("record"), list):
        refs += [(("record", i), r) for i, r in enumerate(data["record"])]
    return refs


def semantic_problems_raw(data: dict, file: Path | None, lines: dict) -> list[str]:
    """Cross-reference checks on raw data (run when the structure has errors too)."""
    out: list[str] = []

    def add(loc, msg):
        out.append(f"{where(file, lines, loc)}: {fmt_loc(loc)}: {msg}")

    inst = data.get("instances")
    if not isinstance(inst, dict):
        return out
    names = {k for k in inst if isinstance(k, str)}
    base = file.parent if file is not None else Path.cwd()
    for n, spec in inst.items():
        fmu = spec.get("fmu") if isinstance(spec, dict) else None
        if isinstance(fmu, str) and fmu and fmu not in BUILTIN_FMUS:
            try:
                resolve_fmu(fmu, base, build=False)
            except ScenarioError as exc:
                add(("instances", n, "fmu"), exc.problems[0])
    for loc, ref in _raw_refs(data):
        p = _ref_problem(ref, names)
        if p:
            add(loc, p)
    return out


def _check_instances(sc: Scenario, add, names: set[str]) -> None:
    if not SAFE_NAME.match(sc.name):
        add(("name",), f"must be a file-name-safe word (letters, digits, _ . = + -), "
                       f"got {sc.name!r}")
    for n, spec in sc.instances.items():
        if not IDENT.match(n):
            add(("instances", n), f"instance name must be an identifier (letters, digits, _; "
                                  f"no dots), got {n!r}")
        if spec.fmu not in BUILTIN_FMUS:
            try:
                resolve_fmu(spec.fmu, sc.base_dir, build=False)
            except ScenarioError as exc:
                add(("instances", n, "fmu"), exc.problems[0])


def _check_connections(sc: Scenario, add, names: set[str]) -> None:
    inputs_fed: dict[tuple[str, str], int] = {}
    for i, c in enumerate(sc.connections):
        for key, ref in (("from", c.from_), ("to", c.to)):
            p = _ref_problem(ref, names)
            if p:
                add(("connections", i, key), p)
        dst = split_ref(c.to)
        if dst in inputs_fed:
            add(("connections", i, "to"), f"{c.to} is already driven by connections"
                                          f"[{inputs_fed[dst]}]; an input takes one connection")
        else:
            inputs_fed[dst] = i


def _check_sources(sc: Scenario, add, names: set[str]) -> None:
    """Refs of the sources, and the sources built (once: kept for the runs)."""
    built: dict[tuple[str, str], Source] = {}
    for k, spec in sc.sources.items():
        p = _ref_problem(k, names)
        if p:
            add(("sources", k), p)
        if sc._built is not None:
            continue
        try:
            built[split_ref(k)] = spec.build(sc.base_dir)
        except SourceError as exc:
            msg = str(exc)
            fld, _, rest = msg.partition(": ")
            loc = ("sources", k, fld) if fld in type(spec).model_fields else ("sources", k)
            add(loc, rest if loc[-1] == fld else msg)
    if sc._built is None and len(built) == len(sc.sources):
        sc._built = built


def _check_coupling_and_record(sc: Scenario, add, names: set[str]) -> None:
    if sc.coupling.order is not None:
        for i, msg in order_problems(sc.coupling.order, list(sc.instances)):
            add(("coupling", "order") + (() if i is None else (i,)), msg)
    if sc.record is not None:
        seen = set()
        for i, r in enumerate(sc.record):
            p = _ref_problem(r, names)
            if p:
                add(("record", i), p)
            if r in seen:
                add(("record", i), f"{r} is recorded twice")
            seen.add(r)


def _check_variants(sc: Scenario, add, names: set[str]) -> None:
    for vn, over in sc.variants.items():
        if not SAFE_NAME.match(vn):
            add(("variants", vn), f"variant name must be file-name safe, got {vn!r}")
        for k in over:
            p = _ref_problem(k, names) if REF_PATTERN.match(k) else \
                f"expected 'instance.parameter', got {k!r}"
            if p:
                add(("variants", vn, k), p)


def _check_grid(sc: Scenario, add, names: set[str]) -> None:
    for i, sw in enumerate(sc.grid):
        p = _ref_problem(sw.param, names)
        if p:
            add(("grid", i, "param"), p)
        if sw.labels is None:
            continue
        if len(sw.labels) != len(sw.values):
            add(("grid", i, "labels"), f"has {len(sw.labels)} labels for "
                                         f"{len(sw.values)} values")
        for j, lab in enumerate(sw.labels):
            if not SAFE_NAME.match(lab):
                add(("grid", i, "labels", j), f"label must be file-name safe, got {lab!r}")
        if len(set(sw.labels)) != len(sw.labels):
            add(("grid", i, "labels"), "labels must be unique")
    if sc.n_runs > limits.MAX_RUNS:
        add(("grid",) if sc.grid else ("variants",),
            f"the variants and the grid make {sc.n_runs} runs; a scenario is limited to "
            f"MAX_RUNS = {limits.MAX_RUNS}")


def _check_run_names(sc: Scenario, add) -> None:
    runs = [v.name for v in sc.expand_variants()]
    dup = sorted({n for n in runs if runs.count(n) > 1})
    if dup:
        add(("variants",), f"several runs are named {', '.join(dup)}")
    if "units" in runs or "metrics" in runs:
        add(("variants",), "'units' and 'metrics' are reserved file names")


def _check_metrics(sc: Scenario, add, names: set[str], skip_change: str | None) -> None:
    t0, t1 = sc.time.start, sc.time.stop
    for i, m in enumerate(sc.metrics):
        for key, ref in {**m.signals(), **m.parameter_refs()}.items():
            p = _ref_problem(ref, names)
            if p:
                add(("metrics", i, key), p)
        for key, val in m.instance_refs().items():
            if val not in names:
                add(("metrics", i, key), f"unknown instance {val!r}")
        if m.after is not None and m.until is not None and not m.until > m.after:
            add(("metrics", i, "until"), f"must be after 'after' ({m.after:g})")
        if m.after is None or t0 <= m.after < t1 or i in sc._skipped:
            continue
        if skip_change is not None and m.after >= t1:
            sc._skipped[i] = (f"{skip_change} ends the run before its window starts "
                              f"(after = {m.after:g} s)")
        else:
            add(("metrics", i, "after"), f"must lie in [start, stop) = [{t0:g}, {t1:g})")
    mnames = sc.metric_names()
    for i, m in enumerate(sc.metrics):
        if m.name is not None and mnames.count(m.name) > 1:
            add(("metrics", i, "name"), f"metric name {m.name!r} is used twice")


def semantic_problems(sc: Scenario, skip_change: str | None = None) -> list[str]:
    """Cross-reference checks on a structurally valid scenario.

    The sources are built here, once (:meth:`Scenario.sources_built` returns them).
    With ``skip_change`` (a command-line change such as ``--stop-time 0.5``), a metric
    whose ``after`` lies at or past the stop is marked skipped instead of refused.
    """
    out: list[str] = []

    def add(loc, msg):
        out.append(f"{sc.where(loc)}: {fmt_loc(loc)}: {msg}")

    names = set(sc.instances)
    for check in (_check_instances, _check_connections, _check_sources,
                  _check_coupling_and_record, _check_variants, _check_grid):
        check(sc, add, names)
    if not out:
        _check_run_names(sc, add)
    _check_metrics(sc, add, names, skip_change)
    return out


def apply_param_files(sc: Scenario) -> list[str]:
    """Set each instance's ``params:`` file as parameters (those written in ``parameters``
    win); return a ``file:line: instances.X.params: message`` per unreadable file.

    The file is read once, here (:func:`sea_fmu.core.params.load_param_file`: format,
    version, names and ranges); the merged parameters are then checked with the rest.
    """
    from sea_fmu.core.params import ParameterFileError, load_param_file

    out: list[str] = []
    for name, spec in sc.instances.items():
        if spec.params is None:
            continue
        loc = ("instances", name, "params")
        try:
            path = table_path(spec.params, sc.base_dir)
            values = load_param_file(path)
        except (SourceError, ParameterFileError) as exc:
            out.append(f"{sc.where(loc)}: {fmt_loc(loc)}: {exc}")
            continue
        spec.parameters = {**values, **spec.parameters}
    return out


#: Built-in models whose parameters :func:`builtin_problems` checks with the core
#: (SeaPlantME, the Model Exchange plant, as SeaPlant, and without an input delay).
CHECKED_MODELS = ("SeaPlant", "SeaController", "HumanArm", "SeaPlantME", "SeaPlantBridge")
#: The SeaController FMUs' step rule (``fmu_src/seafmu_controller.py`` and
#: ``sea_fmu/fmu/native_src/fmi2_cs.c``): a step is a whole number ``m`` of samples
#: Ts, ``|h/Ts - m| <= CONTROLLER_STEP_RTOL m``, ``1 <= m <= CONTROLLER_MAX_SAMPLES``.
CONTROLLER_STEP_RTOL = 1e-9
CONTROLLER_MAX_SAMPLES = 100_000


def builtin_model(info: ModelInfo) -> str | None:
    """``SeaPlant``, ``SeaController``, ``HumanArm`` or ``SeaPlantME`` if the FMU is a
    build of sea-fmu's."""
    name = getattr(info.description, "modelName", None)
    if name in CHECKED_MODELS and "sea_fmu_version" in info.variables:
        return name
    return None


def _pick(target, values: dict[str, Any], skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """The items of ``values`` that ``target`` (a dataclass or a function) takes."""
    import dataclasses
    import inspect

    if dataclasses.is_dataclass(target):
        names = [f.name for f in dataclasses.fields(target)]
    else:
        names = list(inspect.signature(target).parameters)
    return {n: values[n] for n in names if n in values and n not in skip}


def check_builtin_parameters(model: str, values: dict[str, Any]) -> None:
    """Build the core objects a built-in FMU builds from ``values`` at initialisation.

    The ranges are the core's own (:mod:`sea_fmu.core.params` and the plant,
    controller and arm constructors), so ``validate`` refuses what the FMU would
    refuse when it leaves initialisation mode.

    Raises
    ------
    SeaFmuError, ValueError, ArithmeticError
        What the core raises (a ``ParameterError`` names the field).
    """
    from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
    from sea_fmu.core.human import HumanArmModel
    from sea_fmu.core.params import MechanismParams, SeaParams
    from sea_fmu.core.plant import SeaPlantModel

    if model in ("SeaPlant", "SeaPlantME"):
        plant = SeaPlantModel(sea=SeaParams(**_pick(SeaParams, values)),
                              mech=MechanismParams(**_pick(MechanismParams, values)),
                              **_pick(SeaPlantModel.__init__, values, ("self", "sea", "mech")))
        plant.reset(**_pick(plant.reset, values))
    elif model == "SeaController":
        SeaControllerModel(ControllerConfig.from_values(values))
    elif model == "HumanArm":
        HumanArmModel(**_pick(HumanArmModel, values))
    elif model == "SeaPlantBridge":  # its bounded waits, by the client's own rule
        from sea_fmu.hil.bridge import check_settings

        check_settings(values.get("timeout"), values.get("max_missed"))


def is_native_build(info: ModelInfo) -> bool:
    """True if the FMU is one of sea-fmu's native C builds (FMI 2.0, FMI 3.0 or ME).

    Every native build names ``sea-fmu <version> (<its builder module>)`` as its
    generation tool; the pythonfmu builds name ``PythonFMU <version>``.
    """
    tool = getattr(info.description, "generationTool", None) or ""
    return tool.startswith("sea-fmu ")


def _real(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None  # reported by the parameter check
    return float(value)


def delay_line_problem(T_d: Any, h: float) -> str | None:
    """Why the native plant refuses steps of ``h`` with the delay ``T_d``, or ``None``.

    Its delay line holds :data:`~sea_fmu.core.interface.NATIVE_DELAY_LINE` commands; a
    step ``h`` needs ``T_d / h <= NATIVE_DELAY_LINE - 2`` (``advance_delayed`` of
    ``sea_plant_model.c``: the same division, the same comparison, the same message).
    """
    from sea_fmu.core.interface import NATIVE_DELAY_LINE

    T_d = _real(T_d)
    if T_d is None or not T_d > 0 or not h > 0:
        return None
    held = NATIVE_DELAY_LINE - 2
    if T_d / h > held:
        return (f"h: the delay T_d = {T_d:g} s holds more than {held} commands of steps of "
                f"{h:g} s (the native plant's delay line); take longer steps")
    return None


def event_budget_problem(sensor_period: Any, h: float) -> str | None:
    """Why the Model Exchange plant's steps of ``h`` exceed the event budget, or ``None``.

    :class:`~sea_fmu.cosim.me.MeSlave` handles at most :data:`~sea_fmu.cosim.me.MAX_EVENTS`
    events in one communication step and refuses the step past them. SeaPlantME has a
    time event at every sensor sample, ``ceil(h / sensor_period)`` of them in a step (a
    sample within ``1e-9 sensor_period`` after the step's end is taken at its end, as
    ``sea_me_update`` does): measured, 1000 samples a step run and 1001 are refused,
    for h = 1e-4 .. 1e-2 s. State events (cable slack, an end stop) come on top and
    cannot be foreseen: a run that has too many fails (exit 1).
    """
    from sea_fmu.cosim.me import MAX_EVENTS

    period = _real(sensor_period)
    if period is None or not period > 0 or not h > 0:
        return None
    ratio = h / period
    samples = math.ceil(ratio * (1.0 - 1e-9)) if math.isfinite(ratio) else math.inf
    if samples > MAX_EVENTS:
        return (f"time.step h = {h:g} s holds {ratio:.6g} sensor samples of sensor_period = "
                f"{period:g} s, each a time event; the Model Exchange plant handles at most "
                f"MAX_EVENTS = {MAX_EVENTS} events in a step: take shorter steps or a longer "
                f"sensor_period")
    return None


def _controller_step_problem(h: float, Ts: Any) -> str | None:
    """Why a SeaController with sample time ``Ts`` refuses steps of ``h``, or ``None``.

    The FMUs' rule operation for operation: ``m = round(h / Ts)``, ``m >= 1``,
    ``|h / Ts - m| <= CONTROLLER_STEP_RTOL m`` and ``m <= CONTROLLER_MAX_SAMPLES``.
    """
    if isinstance(Ts, bool) or not isinstance(Ts, int | float) or not Ts > 0:
        return None  # reported by the parameter check
    ratio = h / Ts
    m = round(ratio) if math.isfinite(ratio) else 0
    if m < 1 or not abs(ratio - m) <= CONTROLLER_STEP_RTOL * m:
        return (f"time.step h = {h:g} s is not a whole number of samples Ts = {Ts:g} s "
                f"(h/Ts = {ratio:.12g}); the controller steps h = m Ts, m = 1, 2, ...")
    if m > CONTROLLER_MAX_SAMPLES:
        return (f"time.step h = {h:g} s is {ratio:.6g} samples of Ts = {Ts:g} s; a step may "
                f"run at most {CONTROLLER_MAX_SAMPLES}")
    return None


def _instance_problems(model: str, values: dict[str, Any], defaults: dict[str, Any],
                       h: float, native: bool = False) -> list[tuple[str, str]]:
    """``(parameter or "", message)`` of every problem the core finds in ``values``.

    The core stops at the first bad parameter; that one is then put back to its
    default and the check repeated, so each bad parameter is named once. Then the
    FMUs' own limits with the step ``h``: the controller's step rule, the native
    plant's delay line (``native``), the Model Exchange plant's event budget.
    """
    values = dict(values)
    out: list[tuple[str, str]] = []
    for _ in range(len(values) + 1):
        try:
            check_builtin_parameters(model, values)
        except (SeaFmuError, ValueError, ArithmeticError) as exc:
            name = getattr(exc, "field", "")
            out.append((name if name in values else "", str(exc) or type(exc).__name__))
            if name in values and name in defaults and values[name] != defaults[name]:
                values[name] = defaults[name]
                continue
            return out
        break
    if model == "SeaPlantME":
        T_d = values.get("T_d", 0.0)
        if isinstance(T_d, int | float) and not isinstance(T_d, bool) and T_d != 0:
            out.append(("T_d", f"the Model Exchange plant has no input delay (T_d must be "
                               f"0, got {T_d:g} s); use the co-simulation SeaPlant"))
    if model == "SeaController":
        msg = _controller_step_problem(h, values.get("Ts"))
        if msg is not None:
            out.append(("Ts", msg))
    if model == "SeaPlant" and native:
        msg = delay_line_problem(values.get("T_d"), h)
        if msg is not None:
            out.append(("T_d", msg))
    if model == "SeaPlantME":
        msg = event_budget_problem(values.get("sensor_period"), h)
        if msg is not None:
            out.append(("sensor_period", msg))
    return out


def _parameter_location(sc: Scenario, inst: str, name: str, variant: Variant) -> tuple:
    """Where the value of ``inst.name`` in ``variant`` comes from in the file."""
    ref = f"{inst}.{name}"
    if name and (inst, name) in variant.overrides:
        for i, sw in enumerate(sc.grid):
            if sw.param == ref:
                return ("grid", i, "values")
        value = variant.overrides[(inst, name)]
        for vn, over in sc.variants.items():
            if ref in over and over[ref] == value:
                return ("variants", vn, ref)
    if name and name in sc.instances[inst].parameters:
        return ("instances", inst, "parameters", name)
    return ("instances", inst)


def builtin_problems(sc: Scenario, infos: dict[str, ModelInfo]) -> list[str]:
    """Check the parameters of every built-in instance, in every run, with the core.

    For each run (variant and sweep value) and each instance of a sea-fmu model
    (:func:`builtin_model`), its effective parameters (:func:`effective_parameters`)
    go through :func:`check_builtin_parameters`, and a SeaController's ``Ts`` is
    checked against the communication step. Identical parameter sets are
    checked once; each problem is reported once, naming the runs that have it
    (unless all do).
    """
    models = {n: builtin_model(infos[n]) for n in sc.instances if n in infos}
    models = {n: m for n, m in models.items() if m is not None}
    if not models:
        return []
    h = sc.time.step
    found: dict[tuple[str, str, str], list[str]] = {}
    checked: dict[tuple, list[tuple[str, str]]] = {}
    for variant in sc.expand_variants():
        for inst, model in models.items():
            values = effective_parameters(sc, infos, variant, inst)
            key = (inst, tuple(sorted((k, repr(v)) for k, v in values.items())))
            if key not in checked:
                defaults = infos[inst].parameter_starts()
                checked[key] = _instance_problems(model, values, defaults, h,
                                                  is_native_build(infos[inst]))
            for name, msg in checked[key]:
                found.setdefault((inst, name, msg), []).append(variant)
    out = []
    n_runs = sc.n_runs
    for (inst, name, msg), variants in found.items():
        runs = [v.name for v in variants]
        loc = _parameter_location(sc, inst, name, variants[0])
        which = "" if len(runs) == n_runs else \
            f" (in run{'s' if len(runs) > 1 else ''} {', '.join(runs[:5])}" \
            f"{', ...' if len(runs) > 5 else ''})"
        out.append(f"{sc.where(loc)}: {fmt_loc(loc)}: {inst} ({models[inst]}): {msg}{which}")
    return by_line(out)


def _source_frequencies(spec, path: tuple) -> list[tuple[tuple, str, float]]:
    """``(location, what, highest frequency [Hz])`` of a source spec and its terms."""
    if isinstance(spec, SineSpec):
        return [(path + ("frequency",), "a sine", spec.frequency)]
    if isinstance(spec, ChirpSpec):
        key = "f1" if spec.f1 >= spec.f0 else "f0"
        return [(path + (key,), "a chirp", max(spec.f0, spec.f1))]
    if isinstance(spec, SumSpec):
        return [x for i, t in enumerate(spec.terms)
                for x in _source_frequencies(t, path + ("terms", i))]
    return []


def scenario_warnings(sc: Scenario, infos: dict[str, ModelInfo] | None = None) -> list[str]:
    """What is valid but probably not meant: an old key name (:attr:`Scenario.notes`),
    content above the Nyquist frequency.

    The master samples every source on the communication grid, so a sine or
    chirp above ``1 / (2 step)`` is aliased to a lower frequency; so is a
    HumanArm's intended motion (evaluated at the communication points), and a
    table with points closer than a step loses what lies between.

    Returns
    -------
    list of str
        ``file:line: path: message`` lines (empty if nothing is suspicious).
    """
    h = sc.time.step
    nyquist = 0.5 / h
    out: list[str] = sc.notes

    def warn(loc, msg):
        out.append(f"{sc.where(loc)}: {fmt_loc(loc)}: {msg}")

    for ref, spec in sc.sources.items():
        for loc, what, f in _source_frequencies(spec, ("sources", ref)):
            if f > nyquist:
                warn(loc, f"{what} up to {f:g} Hz is above the Nyquist frequency {nyquist:g} Hz "
                          f"of the step {h:g} s: it is sampled as an alias of a lower "
                          f"frequency")
        if isinstance(spec, TableSpec):
            try:
                times = sc.sources_built()[split_ref(ref)].time
            except (SourceError, OSError):
                continue  # a problem, reported by the validation
            dt = float(min(times[1:] - times[:-1])) if times.size > 1 else 0.0
            if 0 < dt < h:
                warn(("sources", ref, "points" if spec.points is not None else "file"),
                     f"table points {dt:g} s apart are closer than the step {h:g} s: the "
                     f"master samples the table every step, what lies between is lost")
    for inst in sc.instances:
        if infos is None or inst not in infos or builtin_model(infos[inst]) != "HumanArm":
            continue
        for variant in sc.expand_variants():
            f = effective_parameters(sc, infos, variant, inst).get("frequency")
            if isinstance(f, int | float) and f > nyquist:
                loc = ("instances", inst, "parameters", "frequency")
                warn(loc if "frequency" in sc.instances[inst].parameters else
                     ("instances", inst), f"the intended motion at {f:g} Hz is above the "
                     f"Nyquist frequency {nyquist:g} Hz of the step {h:g} s")
                break
    return by_line(out)


def check_costs(sc: Scenario, infos: dict[str, ModelInfo], n_runs: int | None = None,
                records_kept: bool = False) -> None:
    """Refuse runs that would exceed the step and memory limits of :mod:`.limits`.

    Parameters
    ----------
    sc : Scenario
        A validated scenario (its time grid is already within ``MAX_STEPS``).
    infos : dict
        From :func:`validate_against_fmus`.
    n_runs : int, optional
        Runs that will be made (default: all of the scenario's).
    records_kept : bool
        Whether every run's whole record is kept in memory (the Python API's
        ``write=False`` without ``memmap``); else records are streamed to their files
        in chunks and only the step count is bounded.

    Raises
    ------
    ScenarioError
        If all runs together exceed ``MAX_TOTAL_STEPS``, or, with ``records_kept``, the
        values one run keeps (rows x every Real output, recorded column and driven
        input) or all runs keep (rows x recorded columns) exceed ``MAX_RECORDED_VALUES``.
    """
    out: list[str] = []
    runs = sc.n_runs if n_runs is None else n_runs
    n = sc.time.n_steps
    if runs * n > limits.MAX_TOTAL_STEPS:
        out.append(f"{sc.where(('time',))}: time: {runs} run{'s' if runs != 1 else ''} of {n} "
                   f"steps make {runs * n} steps; the limit is MAX_TOTAL_STEPS = "
                   f"{limits.MAX_TOTAL_STEPS}")
    if records_kept:
        out += _kept_record_problems(sc, infos, runs)
    if out:
        raise ScenarioError(out)


def _kept_record_problems(sc: Scenario, infos: dict[str, ModelInfo], runs: int) -> list[str]:
    out: list[str] = []
    rows = sc.time.n_rows
    columns = recorded_refs(sc, infos)
    outputs = sum(sum(1 for v in info.variables.values()
                      if v.causality == "output" and v.type == "Real") for info in infos.values())
    width = outputs + len(columns) + len(sc.connections) + len(sc.sources)
    kept = runs * rows * (1 + len(columns))
    where = sc.where(("record",)) if sc.record is not None else sc.where(("time",))
    hint = ("record fewer variables or set a longer time.output_interval, shorten the "
            "run, or stream the record (write the files, or run(..., memmap=FOLDER))")
    if rows * width > limits.MAX_RECORDED_VALUES:
        out.append(f"{where}: record: one run keeps {rows} rows of up to {width} values "
                   f"({rows * width}); the limit is MAX_RECORDED_VALUES = "
                   f"{limits.MAX_RECORDED_VALUES}: {hint}")
    elif kept > limits.MAX_RECORDED_VALUES:
        out.append(f"{where}: record: {runs} runs record {rows} rows of {1 + len(columns)} "
                   f"values ({kept}); the limit is MAX_RECORDED_VALUES = "
                   f"{limits.MAX_RECORDED_VALUES}: {hint}")
    return out


def _read_models(sc: Scenario, build: bool, add) -> dict[str, ModelInfo]:
    """Each instance's model description (the FMU resolved, built if need be)."""
    infos: dict[str, ModelInfo] = {}
    for n, spec in sc.instances.items():
        try:
            infos[n] = model_info(resolve_fmu(spec.fmu, sc.base_dir, build=build,
                                              native=spec.native))
        except ScenarioError as exc:
            add(("instances", n, "fmu"), exc.problems[0])
        except (SeaFmuError, OSError) as exc:
            add(("instances", n, "fmu"), f"cannot provide the FMU: {exc}")
    return infos


def _var_of(infos: dict[str, ModelInfo], add, loc: tuple, ref: str, causalities=None,
            real: bool = False):
    """The ScalarVariable ``ref`` names, or ``None`` after adding why it cannot be used."""
    inst, var = split_ref(ref)
    info = infos.get(inst)
    if info is None:
        return None
    problem = variable_problem(info, (inst, var), causalities, real)
    if problem is not None:
        add(loc, problem)
        return None
    return info.variables[var]


def _check_parameters(sc: Scenario, infos: dict[str, ModelInfo], add) -> None:
    for n, spec in sc.instances.items():
        if n in infos:
            for var, value in spec.parameters.items():
                p = settable_problem(infos[n], n, var, value)
                if p:
                    add(("instances", n, "parameters", var), p)


def _check_solvers(sc: Scenario, infos: dict[str, ModelInfo], add) -> None:
    """A ``solver:`` only on a Model Exchange FMU (a co-simulation FMU integrates itself)."""
    for n, spec in sc.instances.items():
        if spec.solver is not None and n in infos and not is_model_exchange(infos[n]):
            add(("instances", n, "solver"), f"{infos[n].path.name} is a co-simulation FMU "
                                            f"(it integrates itself); a solver is for a Model "
                                            f"Exchange FMU such as SeaPlantME")


def _check_signals(sc: Scenario, infos: dict[str, ModelInfo], add) -> None:
    """Connections and sources (Real outputs to Real inputs) and the recorded variables."""
    for i, c in enumerate(sc.connections):
        _var_of(infos, add, ("connections", i, "from"), c.from_, ("output",), real=True)
        _var_of(infos, add, ("connections", i, "to"), c.to, ("input",), real=True)
    for k in sc.sources:
        _var_of(infos, add, ("sources", k), k, ("input",), real=True)
    for i, r in enumerate(sc.record or []):
        inst, var = split_ref(r)
        if inst in infos:
            problem = recordable_problem(infos[inst], (inst, var))
            if problem is not None:
                add(("record", i), problem)


def _check_overrides(sc: Scenario, infos: dict[str, ModelInfo], add) -> None:
    """Variant overrides and sweep values against the FMUs' variables."""
    for vn, over in sc.variants.items():
        for k, value in over.items():
            inst, var = split_ref(k)
            if inst in infos:
                p = settable_problem(infos[inst], inst, var, value)
                if p:
                    add(("variants", vn, k), p)
    for i, sw in enumerate(sc.grid):
        inst, var = split_ref(sw.param)
        if inst in infos:
            for j, value in enumerate(sw.values):
                p = settable_problem(infos[inst], inst, var, value)
                if p:
                    add(("grid", i, "values", j), p)
                    break


def _check_metric_signals(sc: Scenario, infos: dict[str, ModelInfo], add) -> None:
    for i, m in enumerate(sc.metrics):
        for key, ref in m.signals().items():
            v = _var_of(infos, add, ("metrics", i, key), ref)
            if v is not None and v.type != "Real":
                add(("metrics", i, key), f"{ref} is {v.type}; metrics need Real signals")
        for key, ref in m.parameter_refs().items():
            _var_of(infos, add, ("metrics", i, key), ref, ("parameter",))


def validate_against_fmus(scenario: Scenario, build: bool = True) -> dict[str, ModelInfo]:
    """Check every variable a scenario names against its FMU's model description.

    Connections need an ``output`` (``from``) and an ``input`` (``to``), both
    Real; sources drive Real inputs; parameters and variant/sweep overrides need
    a parameter or input of a matching type; recorded and metric variables must
    exist.

    Parameters
    ----------
    scenario : Scenario
        A scenario from :func:`load_scenario`.
    build : bool
        Build the built-in FMUs if they are not in the cache yet.

    Returns
    -------
    dict
        Instance name -> :class:`ModelInfo`.

    Raises
    ------
    ScenarioError
        Listing every problem found.
    """
    sc = scenario
    out: list[str] = []

    def add(loc, msg):
        out.append(f"{sc.where(loc)}: {fmt_loc(loc)}: {msg}")

    infos = _read_models(sc, build, add)
    _check_parameters(sc, infos, add)
    _check_solvers(sc, infos, add)
    _check_signals(sc, infos, add)
    _check_overrides(sc, infos, add)
    _check_metric_signals(sc, infos, add)
    if not out:
        out += builtin_problems(sc, infos)
    if out:
        raise ScenarioError(out)
    return infos
