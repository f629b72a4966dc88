"""Scenario files: what to co-simulate, with which parameters, and what to measure.

A scenario is a YAML file (read with ``yaml.safe_load`` semantics) validated by
the pydantic models below, every model with ``extra="forbid"`` and strict types
(an integer is accepted where a float is expected, nothing else is coerced)::

    name: load_fixed_sine            # results go to results/<name>/
    description: ...
    time: {start: 0.0, stop: 5.0, step: 0.001, output_interval: 0.001}
    instances:                       # Gauss-Seidel loops break at the sampled controller
      controller: {fmu: SeaController, parameters: {mode: 0, structure: 0}}
      plant: {fmu: SeaPlant, parameters: {load_mode: 0}}
    connections:
      - {from: controller.omega_d, to: plant.omega_d}
      - {from: plant.tau_L_meas, to: controller.tau_meas, factor: 1.0, offset: 0.0}
    sources:                         # on inputs; added to a connection on the same input
      controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}
    coupling: gauss-seidel           # or jacobi, or {method: gauss-seidel, order: [...]}
    record: [plant.tau_L, controller.omega_d]   # default: every output
    variants:                        # named parameter overrides
      two_dof: {controller.structure: 0}
      pi: {controller.structure: 1, controller.Kp: 204.0, controller.Ki: 111.0}
    sweeps:                          # each multiplies the variants
      - {param: controller.I_d, values: [0.00968, 0.0484], labels: [soft, stiff]}
    metrics:
      - {kind: tracking, reference: controller.tau_ref, output: plant.tau_L, after: 1.0}

``fmu`` is a built-in model name (``SeaPlant``, ``SeaController``, ``HumanArm``,
built on demand into the per-version cache) or a path to any FMI 2.0
co-simulation FMU (a ``.fmu`` file or an extracted folder). A relative path is
resolved against the scenario file's folder; ``${VAR}`` expands an environment
variable and ``{builtin_dir}`` the folder of the built-in FMUs.

Sources (``kind``: fields; each also takes ``offset``, the value before ``start``):
``constant``: value; ``step``: height, start; ``ramp``: height, duration, start;
``sine``: amplitude, frequency [Hz], phase [rad], start; ``chirp``: amplitude,
f0, f1 [Hz], duration, method (linear | logarithmic), phase, start; ``table``:
file (CSV, relative to the scenario) with time_column/value_column, or points
``[[t, y], ...]``, and scale; ``noise``: variance or std, seed; ``sum``: terms.

Metrics (``kind``: fields; each also takes ``name`` and a window ``after``/``until``
[s]): ``tracking``: reference, output, command; ``noise``: signal, reference,
frequency (a sinusoid removed first); ``frf``: input, output, f_min, f_max,
method (etfe | h1), nperseg, reference_gain, theory (a controller instance whose
G1 is drawn beside); ``stiffness``: torque, angle, target (number or
``instance.parameter``), theory; ``damping``: signal, threshold.
Variables a metric reads are recorded automatically.

:func:`load_scenario` reports *every* problem it finds, each as
``file:line: path.to.field: message``, in one :class:`ScenarioError`;
:func:`validate_against_fmus` then checks each variable against the FMUs'
``modelDescription.xml`` and, for sea-fmu's own FMUs, the parameters of every
run with the core's own checks and the controller's step rule
(:func:`builtin_problems`), so that ``validate`` refuses what ``run`` would.
:func:`check_costs` bounds what the runs may cost and :func:`scenario_warnings`
lists what is valid but probably not meant (sources above the Nyquist
frequency of the step). Files, YAML, tables and grids are bounded by the
limits of :mod:`sea_fmu.cosim.limits`, checked before anything is run.
"""

from __future__ import annotations

import difflib
import errno
import itertools
import math
import os
import re
import typing
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from sea_fmu.analysis.metrics import MetricSpecUnion
from sea_fmu.analysis.metrics.base import REF, Finite, StrictModel, VarRef
from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.sources import (
    Chirp,
    Constant,
    Noise,
    Ramp,
    Sine,
    Source,
    SourceError,
    Step,
    Sum,
    Table,
    read_regular_file,
)
from sea_fmu.cosim import limits
from sea_fmu.cosim.fmi import FmuReadError, ModelInfo
from sea_fmu.cosim.fmi import model_info as _read_model
from sea_fmu.cosim.limits import LimitError, check_fmu_file, time_grid
from sea_fmu.cosim.plan import (
    Connection,
    PlannedInstance,
    RunPlan,
    make_plan,
    order_problems,
    recordable_problem,
    settable_problem,
    variable_problem,
)

__all__ = ["ScenarioError", "Scenario", "Variant", "ModelInfo", "BUILTIN_FMUS",
           "load_scenario", "parse_scenario", "validate_against_fmus", "split_ref",
           "resolve_fmu", "model_info", "table_path", "recorded_refs", "check_costs",
           "effective_parameters", "builtin_problems", "check_builtin_parameters",
           "scenario_warnings"]

#: Names of the built-in FMUs (``fmu:`` values that are not paths).
BUILTIN_FMUS = ("SeaPlant", "SeaController", "HumanArm", "SeaPlantBridge", "SignalSource")
#: Built-in FMUs that also have a native C build (sea_fmu.fmu.native).
NATIVE_FMUS = ("SeaPlant", "SeaController", "HumanArm")

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+-]*$")
_REF = REF


class ScenarioError(SeaFmuError, ValueError):
    """A scenario is invalid; ``problems`` lists every problem found.

    Attributes
    ----------
    problems : list of str
        One ``file:line: path: message`` line per problem.
    """

    def __init__(self, problems: Iterable[str]):
        self.problems = list(problems)
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in the scenario"
        super().__init__(head + ":\n" + "\n".join(self.problems))


def split_ref(ref: str) -> tuple[str, str]:
    """``"inst.var"`` -> ``("inst", "var")`` (the variable name may contain dots)."""
    m = _REF.match(ref)
    if not m:
        raise ValueError(f"expected 'instance.variable', got {ref!r}")
    return m.group(1), m.group(2)


# ----------------------------------------------------------------------------- models


def _check_param_value(value: Any) -> Any:
    if isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"must be finite, got {value!r}")
        return value
    raise ValueError(f"must be a number, a boolean or a string, got {type(value).__name__}")


#: A parameter value: a number, a boolean or a string.
ParamValue = Annotated[Any, AfterValidator(_check_param_value)]


_Model = StrictModel


class TimeSpec(_Model):
    """Time grid: ``t_n = start + n step`` up to ``stop``; records every ``output_interval``."""

    start: Finite = 0.0
    stop: Finite
    step: Annotated[Finite, Field(gt=0)]
    output_interval: Annotated[Finite, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _grid(self):
        try:
            self.grid()
        except LimitError as exc:
            raise ValueError(str(exc)) from None
        return self

    def grid(self) -> tuple[int, int]:
        """``(n_steps, record_every)``; see :func:`sea_fmu.cosim.limits.time_grid`."""
        return time_grid(self.start, self.stop, self.step, self.output_interval)

    @property
    def n_steps(self) -> int:
        """Number of communication steps from start to stop."""
        return self.grid()[0]

    @property
    def record_every(self) -> int:
        """Steps between two recorded rows."""
        return self.grid()[1]

    @property
    def n_rows(self) -> int:
        """Rows a run records: every ``record_every`` steps from the start, and the stop."""
        n, k = self.grid()
        return n // k + 1


class InstanceSpec(_Model):
    """One FMU instance: a built-in model name or a path, and parameter/start values."""

    fmu: Annotated[str, Field(min_length=1)]
    parameters: dict[str, ParamValue] = {}
    description: str = ""
    #: Use the native C build of a built-in FMU (``sea-fmu build --native``).
    native: bool = False


class ConnectionSpec(_Model):
    """``to = factor * from + offset`` (the SSP linear transformation)."""

    from_: VarRef = Field(alias="from")
    to: VarRef
    factor: Finite = 1.0
    offset: Finite = 0.0


class _SourceBase(_Model):
    def build(self, base_dir: Path) -> Source:  # pragma: no cover - overridden
        raise NotImplementedError


class ConstantSpec(_SourceBase):
    kind: Literal["constant"]
    value: Finite

    def build(self, base_dir):
        return Constant(self.value)


class StepSpec(_SourceBase):
    kind: Literal["step"]
    height: Finite
    offset: Finite = 0.0
    start: Finite = 0.0

    def build(self, base_dir):
        return Step(self.height, self.offset, self.start)


class RampSpec(_SourceBase):
    kind: Literal["ramp"]
    height: Finite
    duration: Annotated[Finite, Field(gt=0)]
    offset: Finite = 0.0
    start: Finite = 0.0

    def build(self, base_dir):
        return Ramp(self.height, self.duration, self.offset, self.start)


class SineSpec(_SourceBase):
    kind: Literal["sine"]
    amplitude: Finite
    frequency: Annotated[Finite, Field(ge=0)]
    phase: Finite = 0.0
    offset: Finite = 0.0
    start: Finite = 0.0

    def build(self, base_dir):
        return Sine(self.amplitude, self.frequency, self.phase, self.offset, self.start)


class ChirpSpec(_SourceBase):
    kind: Literal["chirp"]
    amplitude: Finite
    f0: Annotated[Finite, Field(ge=0)]
    f1: Annotated[Finite, Field(ge=0)]
    duration: Annotated[Finite, Field(gt=0)]
    method: Literal["linear", "logarithmic"] = "linear"
    phase: Finite = 0.0
    offset: Finite = 0.0
    start: Finite = 0.0

    @model_validator(mode="after")
    def _log(self):
        if self.method == "logarithmic" and not (self.f0 > 0 and self.f1 > 0):
            raise ValueError("a logarithmic chirp needs f0 > 0 and f1 > 0")
        return self

    def build(self, base_dir):
        return Chirp(self.amplitude, self.f0, self.f1, self.duration, self.method,
                     self.phase, self.offset, self.start)


def _tuples_to_lists(v: Any) -> Any:
    """Accept ``(t, y)`` tuples as well as YAML's ``[t, y]`` lists (strict mode takes one)."""
    if isinstance(v, list | tuple):
        return [list(x) if isinstance(x, tuple) else x for x in v]
    return v


def table_path(file: str, base_dir: Path) -> Path:
    """The table file a scenario names: inside its folder, or an absolute path as written.

    ``${VAR}`` is expanded first. A relative path is resolved (symbolic links
    followed) against ``base_dir`` and must stay inside it, so a scenario from
    elsewhere cannot read ``../../etc/passwd``; a file outside is named by an
    absolute path, which the user then wrote.

    Raises
    ------
    SourceError
        If a relative path leaves ``base_dir``.
    """
    path = Path(os.path.expandvars(file))
    if path.is_absolute():
        return path
    base = Path(base_dir).resolve()
    full = (base / path).resolve()
    if not full.is_relative_to(base):
        raise SourceError(f"file: {file!r} leads out of the scenario's folder {base} (to "
                          f"{full}); a relative table path must stay inside it, give an "
                          f"absolute path to read a table from elsewhere")
    return full


class TableSpec(_SourceBase):
    """A table from a CSV ``file`` (relative to the scenario) or inline ``points``."""

    kind: Literal["table"]
    file: str | None = None
    points: Annotated[list[Annotated[list[Finite], Field(min_length=2, max_length=2)]],
                      BeforeValidator(_tuples_to_lists)] | None = None
    time_column: str | Annotated[int, Field(ge=0)] = 0
    value_column: str | Annotated[int, Field(ge=0)] = 1
    offset: Finite = 0.0
    scale: Finite = 1.0

    @model_validator(mode="after")
    def _one(self):
        if (self.file is None) == (self.points is None):
            raise ValueError("give exactly one of 'file' or 'points'")
        return self

    def build(self, base_dir):
        if self.points is not None:
            t = [p[0] for p in self.points]
            v = [p[1] for p in self.points]
            return Table(t, v, self.offset, self.scale)
        return Table.from_csv(table_path(self.file, base_dir), self.time_column,
                              self.value_column, self.offset, self.scale)


class NoiseSpec(_SourceBase):
    kind: Literal["noise"]
    variance: Annotated[Finite, Field(ge=0)] | None = None
    std: Annotated[Finite, Field(ge=0)] | None = None
    seed: Annotated[int, Field(ge=0)] = 0
    offset: Finite = 0.0

    @model_validator(mode="after")
    def _one(self):
        if (self.variance is None) == (self.std is None):
            raise ValueError("give exactly one of 'variance' or 'std'")
        return self

    def build(self, base_dir):
        return Noise(self.variance, self.std, self.seed, self.offset)


class SumSpec(_SourceBase):
    kind: Literal["sum"]
    terms: Annotated[list[SourceSpec], Field(min_length=1)]
    offset: Finite = 0.0

    def build(self, base_dir):
        return Sum([t.build(base_dir) for t in self.terms], self.offset)


SourceSpec = Annotated[ConstantSpec | StepSpec | RampSpec | SineSpec | ChirpSpec | TableSpec
                       | NoiseSpec | SumSpec, Field(discriminator="kind")]
SumSpec.model_rebuild()


class CouplingSpec(_Model):
    """Gauss-Seidel (ordered; ``order`` or derived from the connections) or Jacobi."""

    method: Literal["gauss-seidel", "jacobi"] = "gauss-seidel"
    order: list[str] | None = None


class SweepSpec(_Model):
    """Run once per value of one parameter (``labels`` name the runs)."""

    param: VarRef
    values: Annotated[list[ParamValue], Field(min_length=1)]
    labels: list[str] | None = None


#: A metric entry: one of the kinds of :mod:`sea_fmu.analysis.metrics` (its registry).
MetricSpec = MetricSpecUnion


@dataclass(frozen=True)
class Variant:
    """One run of a scenario: a name and the parameter overrides of that run.

    Attributes
    ----------
    name : str
        File-name-safe name (the CSV is ``<name>.csv``).
    overrides : dict
        ``(instance, parameter) -> value``, applied over the instances' parameters.
    """

    name: str
    overrides: dict[tuple[str, str], Any] = field(default_factory=dict)


class Scenario(_Model):
    """A validated scenario; see the module docstring for the file format."""

    name: str
    description: str = ""
    time: TimeSpec
    instances: Annotated[dict[str, InstanceSpec], Field(min_length=1)]
    connections: list[ConnectionSpec] = []
    sources: dict[str, SourceSpec] = {}
    coupling: CouplingSpec = CouplingSpec()
    record: list[VarRef] | None = None
    variants: dict[str, dict[str, ParamValue]] = {}
    sweeps: list[SweepSpec] = []
    metrics: list[MetricSpec] = []
    #: The ``sweep:`` section of ``sea-fmu sweep`` (sampled parameter variations), checked
    #: by :mod:`sea_fmu.sweep.spec`, which sits above this layer; a run ignores it.
    sweep: dict[str, Any] | None = None

    _file: Path | None = PrivateAttr(default=None)
    _lines: dict[tuple, int] = PrivateAttr(default_factory=dict)
    #: The sources, built once by the checks: (instance, input) -> Source.
    _built: dict[tuple[str, str], Source] | None = PrivateAttr(default=None)
    #: Metrics a command-line change leaves without samples: index -> why.
    _skipped: dict[int, str] = PrivateAttr(default_factory=dict)

    @field_validator("coupling", mode="before")
    @classmethod
    def _coupling_str(cls, v):
        if isinstance(v, str):
            return {"method": v}
        return v

    # -- helpers ---------------------------------------------------------------
    @property
    def file(self) -> Path | None:
        """The file the scenario was read from (``None`` if built in code)."""
        return self._file

    @property
    def base_dir(self) -> Path:
        """Folder relative paths are resolved against."""
        return self._file.parent if self._file is not None else Path.cwd()

    def where(self, loc: tuple) -> str:
        """``file:line`` prefix for a location in the file."""
        return _where(self._file, self._lines, loc)

    def sources_built(self) -> dict[tuple[str, str], Source]:
        """``(instance, input) -> Source``, as the checks built them (once)."""
        if self._built is None:
            self._built = {split_ref(k): v.build(self.base_dir) for k, v in self.sources.items()}
        return dict(self._built)

    def active_metrics(self) -> list[tuple[str, Any]]:
        """``(name, spec)`` of the metrics a run computes (all but :meth:`skipped_metrics`)."""
        return [(n, m) for i, (n, m) in enumerate(zip(self.metric_names(), self.metrics,
                                                      strict=True)) if i not in self._skipped]

    def skipped_metrics(self) -> list[str]:
        """``file:line: metrics[i]: name: skipped: why`` of each metric a command-line change
        (``--stop-time``) leaves without samples; a run skips them."""
        names = self.metric_names()
        return [f"{self.where(('metrics', i))}: metrics[{i}]: {names[i]}: skipped: {why}"
                for i, why in sorted(self._skipped.items())]

    def metric_names(self) -> list[str]:
        """Name of each metric: its ``name``, else its kind (numbered if repeated)."""
        bases = [m.name or m.kind for m in self.metrics]
        out, idx = [], {}
        for b in bases:
            if bases.count(b) > 1:
                idx[b] = idx.get(b, 0) + 1
                out.append(f"{b}_{idx[b]}")
            else:
                out.append(b)
        return out

    @property
    def n_runs(self) -> int:
        """Number of runs, ``max(1, variants) x values of each sweep`` (without expanding)."""
        n = max(1, len(self.variants))
        for sw in self.sweeps:
            n *= len(sw.values)
        return n

    def expand_variants(self) -> list[Variant]:
        """The runs: every named variant (or one ``default``) times every sweep value."""
        named: list[tuple[str | None, dict]] = (
            [(n, {split_ref(k): v for k, v in o.items()}) for n, o in self.variants.items()]
            or [(None, {})])
        axes = []
        for sw in self.sweeps:
            key = split_ref(sw.param)
            labels = sw.labels or [f"{key[1]}_{_fmt_value(v)}" for v in sw.values]
            axes.append([(lab, {key: v}) for lab, v in zip(labels, sw.values, strict=True)])
        runs = []
        for base_name, base in named:
            for combo in itertools.product(*axes):
                parts = ([base_name] if base_name else []) + [lab for lab, _ in combo]
                over = dict(base)
                for _, o in combo:
                    over.update(o)
                runs.append(Variant("-".join(parts) if parts else "default", over))
        return runs

    def with_native(self) -> Scenario:
        """A copy in which every built-in instance uses its native C FMU (checked again,
        as every change is)."""
        data = self._data()
        for spec in data["instances"].values():
            if spec["fmu"] in NATIVE_FMUS:
                spec["native"] = True
        return self._changed(data, "--native")

    def with_stop(self, stop: float) -> Scenario:
        """A copy with ``time.stop`` replaced, checked as a file that says the same.

        One difference: a metric whose window the new stop leaves without samples
        (``after`` at or past the stop) is not an error but skipped
        (:meth:`skipped_metrics`), so a short run is a quick look.

        Raises
        ------
        ScenarioError
            Listing every problem of the changed scenario.
        """
        data = self._data()
        data["time"]["stop"] = stop
        return self._changed(data, f"--stop-time {stop:.12g}", skip_windows=True)

    def _data(self) -> dict[str, Any]:
        return self.model_dump(by_alias=True, exclude_unset=False)

    def _changed(self, data: dict[str, Any], change: str, skip_windows: bool = False
                 ) -> Scenario:
        """``data`` (this scenario changed by ``change``) through every check again."""
        try:
            new = Scenario.model_validate(data)
        except ValidationError as exc:
            name = str(self._file) if self._file is not None else "<scenario>"
            raise ScenarioError([f"{name}: {change}: {_message(e)}"
                                 for e in exc.errors()]) from None
        new._file, new._lines = self._file, self._lines
        same_sources = data.get("sources") == self._data().get("sources")
        new._built = self._built if same_sources else None
        new._skipped = dict(self._skipped)
        problems = _semantic_problems(new, change if skip_windows else None)
        if problems:
            raise ScenarioError(_by_line(problems))
        return new

    def metric_refs(self) -> list[str]:
        out: list[str] = []
        for m in self.metrics:
            for r in m.refs():
                if r not in out:
                    out.append(r)
        return out


def _fmt_value(v: Any) -> str:
    if isinstance(v, bool):
        return "on" if v else "off"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


# ----------------------------------------------------------------------------- errors

def _models_in(annotation: Any, seen: list) -> None:
    """Every pydantic model reachable from a field annotation (unions, lists, dicts)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        if annotation not in seen:
            seen.append(annotation)
            for f in annotation.model_fields.values():
                _models_in(f.annotation, seen)
        return
    for arg in typing.get_args(annotation):
        _models_in(arg, seen)


def _all_fields() -> list[str]:
    """Every key the schema knows (for "did you mean" hints)."""
    models: list = []
    _models_in(Scenario, models)
    return sorted({a for m in models for name, f in m.model_fields.items()
                   for a in (name, f.alias) if a})


_ALL_FIELDS = _all_fields()


def _fmt_loc(loc: Iterable) -> str:
    out = ""
    for item in loc:
        if isinstance(item, int):
            out += f"[{item}]"
        elif "." in str(item) or not str(item):
            out += f"[{str(item)!r}]"
        else:
            out += ("." if out else "") + str(item)
    return out or "(top level)"


def _where(file: Path | None, lines: dict[tuple, int], loc: tuple) -> str:
    name = str(file) if file is not None else "<scenario>"
    loc = tuple(loc)
    while loc and loc not in lines:
        loc = loc[:-1]
    line = lines.get(loc)
    return f"{name}:{line}" if line else name


def _clean_loc(loc: tuple, data: Any) -> tuple:
    """Drop pydantic's union/discriminator labels from ``loc`` by walking the raw data."""
    out = []
    cur = data
    for i, item in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(cur, dict) and item in cur:
            out.append(item)
            cur = cur[item]
        elif isinstance(cur, list) and isinstance(item, int) and 0 <= item < len(cur):
            out.append(item)
            cur = cur[item]
        elif isinstance(cur, dict) and cur.get("kind") == item:
            continue  # discriminator tag
        elif item == "from" or (last and isinstance(cur, dict) and isinstance(item, str)
                                and not item.startswith(("function-", "literal[", "union["))
                                and item not in ("float", "int", "str", "bool", "list")):
            out.append(item)  # a missing field
            cur = None
        else:
            continue  # a union member label
    return tuple(out)


def _shown(value: Any) -> str:
    """A short ``repr`` for a message (long numbers and strings are cut)."""
    if isinstance(value, dict | list):
        text = repr(value)
        return text if len(text) < 60 else type(value).__name__
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10 ** 40:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= 80 else text[:60] + "..." + text[-10:]


def _message(err: dict) -> str:
    typ = err["type"]
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if typ == "extra_forbidden":
        key = str(err["loc"][-1])
        close = difflib.get_close_matches(key, _ALL_FIELDS, n=1, cutoff=0.75)
        return f"unknown key {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
    if typ == "missing":
        return "required field is missing"
    if typ == "union_tag_invalid":
        ctx = err.get("ctx", {})
        return (f"unknown kind {ctx.get('tag')!r}; expected one of "
                f"{ctx.get('expected_tags')}")
    if typ == "union_tag_not_found":
        return "missing 'kind' (the type of this entry)"
    inp = err.get("input")
    if typ in ("float_type", "int_type", "string_type", "bool_type", "dict_type", "list_type",
               "model_type", "model_attributes_type", "literal_error", "float_parsing",
               "int_from_float", "too_short", "greater_than", "greater_than_equal",
               "less_than", "less_than_equal", "tuple_type"):
        shown = _shown(inp)
        return f"{msg[0].lower()}{msg[1:]} (got {shown})"
    return msg


def _format_errors(exc: ValidationError, file: Path | None, lines: dict[tuple, int],
                   data: Any, prefix: tuple = ()) -> list[str]:
    grouped: dict[tuple, list[str]] = {}
    for err in exc.errors():
        loc = _clean_loc(tuple(err["loc"]), data)
        msg = _message(err)
        msgs = grouped.setdefault(loc, [])
        if msg not in msgs:
            msgs.append(msg)
    out = []
    for loc, msgs in grouped.items():
        path = _fmt_loc(prefix + loc)
        out.append(f"{_where(file, lines, loc)}: {path}: {'; or '.join(msgs)}")
    return out


# ----------------------------------------------------------------------------- YAML


def _line_map(node: yaml.Node, path: tuple = (), out: dict | None = None,
              dups: list | None = None) -> dict[tuple, int]:
    """Map each path in the YAML node tree to its (1-based) line."""
    if out is None:
        out = {}
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen = set()
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
            if key in seen and dups is not None:
                dups.append((path + (key,), k.start_mark.line + 1))
            seen.add(key)
            out[path + (key,)] = k.start_mark.line + 1
            _line_map(v, path + (key,), out, dups)
            out[path + (key,)] = k.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _line_map(v, path + (i,), out, dups)
    return out


#: libyaml's loader where PyYAML has it (about 6 times faster), else the Python one.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _check_node_graph(node: yaml.Node, name: str) -> None:
    """Refuse a node graph that expands to too many nodes, too deep, or into itself.

    ``yaml.compose`` shares the node of an anchor among its aliases and
    ``yaml.safe_load`` shares the constructed object, so neither costs more than
    the text; but validation and the line map walk the *expanded* tree, where
    nine aliases of nine aliases of ... make billions of nodes from 500 bytes.
    The expanded size and depth are computed here on the shared graph
    (memoised, iteratively), without expanding it.
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(node, False)]

    def children(n):
        if isinstance(n, yaml.MappingNode):
            return [x for kv in n.value for x in kv]
        if isinstance(n, yaml.SequenceNode):
            return list(n.value)
        return []

    while stack:
        n, done = stack.pop()
        key = id(n)
        if done:
            kids = children(n)
            size[key] = 1 + sum(size[id(c)] for c in kids)
            depth[key] = 1 + max((depth[id(c)] for c in kids), default=0)
            on_path.discard(key)
            if size[key] > limits.MAX_YAML_NODES:
                raise ScenarioError([
                    f"{name}:{n.start_mark.line + 1}: (yaml): the document expands to more "
                    f"than MAX_YAML_NODES = {limits.MAX_YAML_NODES} nodes (each alias "
                    f"counts as a copy of what it refers to)"])
            if depth[key] > limits.MAX_YAML_DEPTH:
                raise ScenarioError([
                    f"{name}:{n.start_mark.line + 1}: (yaml): nested deeper than "
                    f"MAX_YAML_DEPTH = {limits.MAX_YAML_DEPTH} levels (aliases included)"])
            continue
        if key in size:
            continue
        if key in on_path:
            raise ScenarioError([f"{name}:{n.start_mark.line + 1}: (yaml): an alias refers to "
                                 f"a node that contains it (a recursive structure)"])
        on_path.add(key)
        stack.append((n, True))
        stack.extend((c, False) for c in children(n) if id(c) not in size)


def _load_yaml(text: str, name: str) -> tuple[Any, yaml.Node | None]:
    """``(data, node)`` of a YAML document, within the limits of :mod:`.limits`."""
    if len(text) > limits.MAX_SCENARIO_BYTES:
        raise ScenarioError([f"{name}: larger than MAX_SCENARIO_BYTES = "
                             f"{limits.MAX_SCENARIO_BYTES} bytes"])
    loader = _LOADER(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, None
        _check_node_graph(node, name)
        return loader.construct_document(node), node
    except ScenarioError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark else ""
        problem = " ".join(str(exc.problem or exc).split())
        raise ScenarioError([f"{name}{line}: (yaml): {problem}"]) from None
    except yaml.YAMLError as exc:
        raise ScenarioError([f"{name}: (yaml): {exc}"]) from None
    except RecursionError:
        raise ScenarioError([f"{name}: (yaml): nested too deeply (the limit is "
                             f"MAX_YAML_DEPTH = {limits.MAX_YAML_DEPTH} levels)"]) from None
    except (ValueError, OverflowError) as exc:  # e.g. an integer of 5000 digits
        why = str(exc).split("; use ")[0]  # not Python's advice to raise its limit
        raise ScenarioError([f"{name}: (yaml): a value cannot be read: {why}"]) from None
    finally:
        loader.dispose()


def parse_scenario(text: str, file: Path | None = None) -> Scenario:
    """Parse and validate a scenario from YAML ``text``; see :func:`load_scenario`.

    The text is limited to :data:`~sea_fmu.cosim.limits.MAX_SCENARIO_BYTES`, and
    its alias-expanded size and depth to ``MAX_YAML_NODES`` and ``MAX_YAML_DEPTH``
    (a recursive alias is refused), before anything walks it.
    """
    name = str(file) if file is not None else "<scenario>"
    data, node = _load_yaml(text, name)
    if not isinstance(data, dict):
        raise ScenarioError([f"{name}:1: (top level): expected a mapping of scenario keys, "
                             f"got {type(data).__name__}"])
    dups: list = []
    lines = _line_map(node, (), None, dups) if node is not None else {}
    problems = [f"{name}:{line}: {_fmt_loc(path)}: duplicate key" for path, line in dups]
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        problems += _format_errors(exc, file, lines, data)
        problems += _semantic_problems_raw(data, file, lines)
        raise ScenarioError(_by_line(problems)) from None
    scenario._file = file
    scenario._lines = lines
    problems += _semantic_problems(scenario)
    if problems:
        raise ScenarioError(_by_line(problems))
    return scenario


def _by_line(problems: list[str]) -> list[str]:
    """Sort ``file:line: ...`` problems by line (stable; lines-less ones first)."""
    def key(p: str) -> int:
        m = re.match(r"^.*?:(\d+): ", p)
        return int(m.group(1)) if m else 0
    return sorted(problems, key=key)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Listing every problem as ``file:line: path.to.field: message``.
    """
    path = Path(path)
    try:
        text = read_regular_file(path, limits.MAX_SCENARIO_BYTES).decode("utf-8")
    except OSError as exc:
        why = exc.strerror or str(exc)
        if exc.errno == errno.EFBIG:
            why = f"larger than MAX_SCENARIO_BYTES = {limits.MAX_SCENARIO_BYTES} bytes"
        raise ScenarioError([f"{path}: cannot read: {why}"]) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{path}: not UTF-8 text ({exc.reason})"]) from None
    return parse_scenario(text, path)


# ----------------------------------------------------------------------------- semantics


def _ref_problem(ref: Any, instances: set[str]) -> str | None:
    if not isinstance(ref, str):
        return None
    m = _REF.match(ref)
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


def _semantic_problems_raw(data: dict, file: Path | None, lines: dict) -> list[str]:
    """Cross-reference checks on raw data (run when the structure has errors too)."""
    out: list[str] = []

    def add(loc, msg):
        out.append(f"{_where(file, lines, loc)}: {_fmt_loc(loc)}: {msg}")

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
    if not _SAFE.match(sc.name):
        add(("name",), f"must be a file-name-safe word (letters, digits, _ . = + -), "
                       f"got {sc.name!r}")
    for n, spec in sc.instances.items():
        if not _IDENT.match(n):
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
        if not _SAFE.match(vn):
            add(("variants", vn), f"variant name must be file-name safe, got {vn!r}")
        for k in over:
            p = _ref_problem(k, names) if _REF.match(k) else \
                f"expected 'instance.parameter', got {k!r}"
            if p:
                add(("variants", vn, k), p)


def _check_sweeps(sc: Scenario, add, names: set[str]) -> None:
    for i, sw in enumerate(sc.sweeps):
        p = _ref_problem(sw.param, names)
        if p:
            add(("sweeps", i, "param"), p)
        if sw.labels is None:
            continue
        if len(sw.labels) != len(sw.values):
            add(("sweeps", i, "labels"), f"has {len(sw.labels)} labels for "
                                         f"{len(sw.values)} values")
        for j, lab in enumerate(sw.labels):
            if not _SAFE.match(lab):
                add(("sweeps", i, "labels", j), f"label must be file-name safe, got {lab!r}")
        if len(set(sw.labels)) != len(sw.labels):
            add(("sweeps", i, "labels"), "labels must be unique")
    if sc.n_runs > limits.MAX_RUNS:
        add(("sweeps",) if sc.sweeps else ("variants",),
            f"the variants and sweeps make {sc.n_runs} runs; a scenario is limited to "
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


def _semantic_problems(sc: Scenario, skip_change: str | None = None) -> list[str]:
    """Cross-reference checks on a structurally valid scenario.

    The sources are built here, once (:meth:`Scenario.sources_built` returns them).
    With ``skip_change`` (a command-line change such as ``--stop-time 0.5``), a metric
    whose ``after`` lies at or past the stop is marked skipped instead of refused.
    """
    out: list[str] = []

    def add(loc, msg):
        out.append(f"{sc.where(loc)}: {_fmt_loc(loc)}: {msg}")

    names = set(sc.instances)
    for check in (_check_instances, _check_connections, _check_sources,
                  _check_coupling_and_record, _check_variants, _check_sweeps):
        check(sc, add, names)
    if not out:
        _check_run_names(sc, add)
    _check_metrics(sc, add, names, skip_change)
    return out


# ----------------------------------------------------------------------------- FMUs


def scenarios_dir() -> Path:
    """The folder of the paper's scenario files that ship with sea-fmu.

    Installed from a wheel they sit in ``sea_fmu/_scenarios``; in a source
    checkout (or an editable install) in the repository's ``scenarios/``.
    """
    package = Path(__file__).resolve().parent.parent
    candidates = (package / "_scenarios", package.parent / "scenarios")
    for candidate in candidates:
        if candidate.is_dir() and any(candidate.glob("*.yaml")):
            return candidate
    raise ScenarioError([f"the scenario files are not installed (looked in {candidates[0]}"
                         f" and {candidates[1]})"])


def resolve_fmu(spec: str, base_dir: Path, build: bool = True, native: bool = False) -> Path:
    """The FMU file (or extracted folder) an instance's ``fmu:`` value names.

    Parameters
    ----------
    spec : str
        A built-in name, or a path (``${VAR}`` and ``{builtin_dir}`` expanded,
        relative paths against ``base_dir``).
    base_dir : Path
        The scenario file's folder.
    build : bool
        Build the built-in FMUs if needed (for names and ``{builtin_dir}``);
        with ``False`` a built-in name resolves to its name only.
    native : bool
        Resolve a built-in name to its native C FMU (:mod:`sea_fmu.fmu.native`).

    Raises
    ------
    ScenarioError
        If the path does not exist or a variable is not set.
    """
    if native and spec not in NATIVE_FMUS:
        raise ScenarioError([f"native: only {', '.join(NATIVE_FMUS)} have a native build, "
                             f"not {spec!r}"])
    if spec in BUILTIN_FMUS:
        if not build:
            return Path(spec)
        if native:
            from sea_fmu.fmu.native import native_fmu_path

            return Path(native_fmu_path(spec))
        from sea_fmu.fmu.build import fmu_path

        return Path(fmu_path(spec))
    text = spec
    for m in re.finditer(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}|\$([A-Za-z_][A-Za-z0-9_]*)", spec):
        var = m.group(1) or m.group(2)
        if var not in os.environ:
            raise ScenarioError([f"environment variable {var} (in {spec!r}) is not set"])
    text = os.path.expandvars(text)
    if "{builtin_dir}" in text:
        if not build:
            return Path(text)
        from sea_fmu.fmu.build import build_fmus

        paths = build_fmus()
        text = text.replace("{builtin_dir}", str(Path(next(iter(paths.values()))).parent))
    path = Path(text).expanduser()
    if not path.is_absolute():
        path = (base_dir / path)
    if not path.exists():
        raise ScenarioError([f"FMU {spec!r} not found (looked for {path}); give a built-in "
                             f"name ({', '.join(BUILTIN_FMUS)}) or a path to an FMI 2.0 "
                             f"co-simulation FMU"])
    if path.is_dir() and not (path / "modelDescription.xml").exists():
        raise ScenarioError([f"FMU folder {path} has no modelDescription.xml"])
    try:
        check_fmu_file(path)
    except (LimitError, OSError) as exc:
        raise ScenarioError([f"FMU {spec!r}: {exc}"]) from None
    return path


def model_info(path: Path) -> ModelInfo:
    """The model description of an FMU (:func:`sea_fmu.cosim.fmi.model_info`, one cache).

    Raises
    ------
    ScenarioError
        If the FMU cannot be read or is not an FMI 2.0 co-simulation FMU.
    """
    try:
        return _read_model(path)
    except FmuReadError as exc:
        raise ScenarioError([str(exc)]) from None


def effective_parameters(scenario: Scenario, infos: dict[str, ModelInfo], variant: Variant,
                         instance: str) -> dict[str, Any]:
    """Every parameter of ``instance`` as this variant runs it.

    FMU start values, overlaid with the instance's ``parameters``, overlaid with
    the variant's overrides.
    """
    out = infos[instance].parameter_starts()
    out.update(set_values(scenario, variant, instance))
    return out


def set_values(scenario: Scenario, variant: Variant, instance: str) -> dict[str, Any]:
    """The values a run sets on ``instance``: its ``parameters``, overlaid with the
    variant's overrides (what :func:`effective_parameters` lays over the start values)."""
    out = dict(scenario.instances[instance].parameters)
    for (inst, name), value in variant.overrides.items():
        if inst == instance:
            out[name] = value
    return out


#: Built-in models whose parameters :func:`builtin_problems` checks with the core.
CHECKED_MODELS = ("SeaPlant", "SeaController", "HumanArm")
#: The SeaController FMUs' step rule (``fmu_src/seafmu_controller.py`` and
#: ``sea_fmu/fmu/native_src/fmi2_cs.c``): a step is a whole number ``m`` of samples
#: Ts, ``|h/Ts - m| <= CONTROLLER_STEP_RTOL m``, ``1 <= m <= CONTROLLER_MAX_SAMPLES``.
CONTROLLER_STEP_RTOL = 1e-9
CONTROLLER_MAX_SAMPLES = 100_000


def builtin_model(info: ModelInfo) -> str | None:
    """``SeaPlant``, ``SeaController`` or ``HumanArm`` if the FMU is a build of sea-fmu's."""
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

    if model == "SeaPlant":
        plant = SeaPlantModel(sea=SeaParams(**_pick(SeaParams, values)),
                              mech=MechanismParams(**_pick(MechanismParams, values)),
                              **_pick(SeaPlantModel.__init__, values, ("self", "sea", "mech")))
        plant.reset(**_pick(plant.reset, values))
    elif model == "SeaController":
        SeaControllerModel(ControllerConfig.from_values(values))
    elif model == "HumanArm":
        HumanArmModel(**_pick(HumanArmModel, values))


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


def _native_fixed_problems(values: dict[str, Any],
                           defaults: dict[str, Any]) -> list[tuple[str, str]]:
    """A native SeaController's design parameters must keep their built value.

    The rule of the native FMU (``build_fixed_ok`` in ``fmi2_cs.c``): equal to the
    start value within 1e-14 relative.
    """
    from sea_fmu.fmu.native import BUILD_FIXED

    out = []
    for name in BUILD_FIXED:
        if name not in values or name not in defaults:
            continue
        given, built = values[name], defaults[name]
        try:
            same = abs(float(given) - float(built)) <= 1e-14 * abs(float(built))
        except (TypeError, ValueError):
            same = given == built
        if not same:
            out.append((name, f"{name} is fixed at build time in the native FMU (built with "
                              f"{built!r}, set to {given!r}); rebuild with sea-fmu build "
                              f"--native --set {name}={given!r}"))
    return out


def _instance_problems(model: str, values: dict[str, Any], defaults: dict[str, Any],
                       h: float, native: bool = False) -> list[tuple[str, str]]:
    """``(parameter or "", message)`` of every problem the core finds in ``values``.

    The core stops at the first bad parameter; that one is then put back to its
    default and the check repeated, so each bad parameter is named once. A native
    SeaController also refuses a change of a parameter fixed at build time.
    """
    values = dict(values)
    out: list[tuple[str, str]] = []
    if native and model == "SeaController":
        out += _native_fixed_problems(values, defaults)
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
    if model == "SeaController":
        msg = _controller_step_problem(h, values.get("Ts"))
        if msg is not None:
            out.append(("Ts", msg))
    return out


def _parameter_location(sc: Scenario, inst: str, name: str, variant: Variant) -> tuple:
    """Where the value of ``inst.name`` in ``variant`` comes from in the file."""
    ref = f"{inst}.{name}"
    if name and (inst, name) in variant.overrides:
        for i, sw in enumerate(sc.sweeps):
            if sw.param == ref:
                return ("sweeps", i, "values")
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
                native = "sea_fmu.fmu.native" in str(
                    getattr(infos[inst].description, "generationTool", ""))
                checked[key] = _instance_problems(model, values, defaults, h, native)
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
        out.append(f"{sc.where(loc)}: {_fmt_loc(loc)}: {inst} ({models[inst]}): {msg}{which}")
    return _by_line(out)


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
    """What is valid but probably not meant: content above the Nyquist frequency.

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
    out: list[str] = []

    def warn(loc, msg):
        out.append(f"{sc.where(loc)}: {_fmt_loc(loc)}: {msg}")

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
    return _by_line(out)


def recorded_refs(sc: Scenario, infos: dict[str, ModelInfo]) -> list[tuple[str, str]]:
    """The ``(instance, variable)`` columns a run records: ``record`` (default: every
    output of every instance), then the variables the metrics read."""
    if sc.record is not None:
        rec = [split_ref(r) for r in sc.record]
    else:
        rec = [(n, name) for n in sc.instances for name in infos[n].outputs()]
    for r in sc.metric_refs():
        ref = split_ref(r)
        if ref not in rec:
            rec.append(ref)
    return rec


def run_plan(sc: Scenario, infos: dict[str, ModelInfo], variant: Variant) -> RunPlan:
    """The :class:`~sea_fmu.cosim.plan.RunPlan` of one run of a checked scenario.

    What the checks resolved is handed on and not checked again: the time grid,
    the model infos, the connections, the sources as built by the checks (sampled
    on the grid here) and the recorded columns (:func:`recorded_refs`).

    Raises
    ------
    SimulationError
        If a source is not finite somewhere on the grid.
    """
    t = sc.time
    n, k = t.grid()
    instances = [PlannedInstance(name, infos[name], set_values(sc, variant, name))
                 for name in sc.instances]
    connections = [Connection(split_ref(c.from_), split_ref(c.to), c.factor, c.offset)
                   for c in sc.connections]
    return make_plan(instances, connections, sc.sources_built(), recorded_refs(sc, infos),
                     t.start, t.step, n, k, sc.coupling.method, sc.coupling.order)


def check_costs(sc: Scenario, infos: dict[str, ModelInfo], n_runs: int | None = None) -> None:
    """Refuse runs that would exceed the step and memory limits of :mod:`.limits`.

    Parameters
    ----------
    sc : Scenario
        A validated scenario (its time grid is already within ``MAX_STEPS``).
    infos : dict
        From :func:`validate_against_fmus`.
    n_runs : int, optional
        Runs that will be made (default: all of the scenario's).

    Raises
    ------
    ScenarioError
        If all runs together exceed ``MAX_TOTAL_STEPS``, or the values one run keeps
        (rows x every Real output, recorded column and driven input) or all runs keep
        until the files are written (rows x recorded columns) exceed
        ``MAX_RECORDED_VALUES``.
    """
    out: list[str] = []
    runs = sc.n_runs if n_runs is None else n_runs
    n, rows = sc.time.n_steps, sc.time.n_rows
    if runs * n > limits.MAX_TOTAL_STEPS:
        out.append(f"{sc.where(('time',))}: time: {runs} run{'s' if runs != 1 else ''} of {n} "
                   f"steps make {runs * n} steps; the limit is MAX_TOTAL_STEPS = "
                   f"{limits.MAX_TOTAL_STEPS}")
    columns = recorded_refs(sc, infos)
    outputs = sum(sum(1 for v in info.variables.values()
                      if v.causality == "output" and v.type == "Real") for info in infos.values())
    width = outputs + len(columns) + len(sc.connections) + len(sc.sources)
    kept = runs * rows * (1 + len(columns))
    where = sc.where(("record",)) if sc.record is not None else sc.where(("time",))
    hint = ("record fewer variables or set a longer time.output_interval, or shorten the "
            "run")
    if rows * width > limits.MAX_RECORDED_VALUES:
        out.append(f"{where}: record: one run keeps {rows} rows of up to {width} values "
                   f"({rows * width}); the limit is MAX_RECORDED_VALUES = "
                   f"{limits.MAX_RECORDED_VALUES}: {hint}")
    elif kept > limits.MAX_RECORDED_VALUES:
        out.append(f"{where}: record: {runs} runs record {rows} rows of {1 + len(columns)} "
                   f"values ({kept}); the limit is MAX_RECORDED_VALUES = "
                   f"{limits.MAX_RECORDED_VALUES}: {hint}")
    if out:
        raise ScenarioError(out)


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
    for i, sw in enumerate(sc.sweeps):
        inst, var = split_ref(sw.param)
        if inst in infos:
            for j, value in enumerate(sw.values):
                p = settable_problem(infos[inst], inst, var, value)
                if p:
                    add(("sweeps", i, "values", j), p)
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
        out.append(f"{sc.where(loc)}: {_fmt_loc(loc)}: {msg}")

    infos = _read_models(sc, build, add)
    _check_parameters(sc, infos, add)
    _check_signals(sc, infos, add)
    _check_overrides(sc, infos, add)
    _check_metric_signals(sc, infos, add)
    if not out:
        out += builtin_problems(sc, infos)
    if out:
        raise ScenarioError(out)
    return infos
