"""The scenario schema: the pydantic models of a scenario file (see :mod:`.` for the format)."""

from __future__ import annotations

import itertools
import math
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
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
from sea_fmu.core.params import INT32_MAX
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
)
from sea_fmu.cosim.limits import LimitError, time_grid

#: Built-in Model Exchange FMUs: native C builds only (:mod:`sea_fmu.fmu.native3`; the
#: FMI 2.0 one), integrated by the master with the instance's ``solver``.
ME_FMUS = ("SeaPlantME",)
#: Names of the built-in FMUs (``fmu:`` values that are not paths).
BUILTIN_FMUS = ("SeaPlant", "SeaController", "HumanArm", "SeaPlantBridge", "SignalSource",
                *ME_FMUS)
#: Built-in FMUs that also have a native C build (sea_fmu.fmu.native, native3).
NATIVE_FMUS = ("SeaPlant", "SeaController", "HumanArm", "SeaPlantBridge", *ME_FMUS)

IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+-]*$")
REF_PATTERN = REF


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
    m = REF_PATTERN.match(ref)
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
    """One FMU instance: a built-in model name or a path, and parameter/start values.

    ``params`` names a parameter file (``sea-fmu-params`` JSON, e.g. from ``sea-fmu
    identify``; a path relative to the scenario's folder, or absolute): its values are
    set on the instance as parameters of the same names, and ``parameters`` given
    here override them. A file describes a plant: on a SeaPlant it sets the plant, on
    a SeaController the plant the controller is designed for (the same names).
    """

    fmu: Annotated[str, Field(min_length=1)]
    params: Annotated[str, Field(min_length=1)] | None = None
    parameters: dict[str, ParamValue] = {}
    description: str = ""
    #: Use the native C build of a built-in FMU (``sea-fmu build --native``).
    native: bool = False
    #: How the master integrates a Model Exchange FMU (only for one).
    solver: SolverSpec | None = None


class SolverSpec(_Model):
    """The integrator of a Model Exchange instance (:class:`sea_fmu.cosim.me.MeSettings`).

    ``method`` ``cvode`` (SUNDIALS CVODE, BDF, relative tolerance ``rtol``), ``rk4``
    or ``euler`` (``substeps`` fixed substeps per communication step); the inputs are
    held over each communication step, as a co-simulation FMU holds them.
    """

    method: str = "cvode"
    rtol: Finite = 1e-10
    substeps: int = 10

    @model_validator(mode="after")
    def _settings(self):
        self.settings()  # MeSettings' ValueError names the field
        return self

    def settings(self):
        """The :class:`~sea_fmu.cosim.me.MeSettings` of this spec.

        Raises
        ------
        ValueError
            Naming the bad field (``solver`` is the method).
        """
        from sea_fmu.cosim.me import MeSettings

        try:
            return MeSettings(self.method, self.rtol, self.substeps)
        except ValueError as exc:
            msg = str(exc)
            if msg.startswith("solver: "):
                msg = "method: " + msg[len("solver: "):]
            raise ValueError(msg) from None


InstanceSpec.model_rebuild()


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
    seed: Annotated[int, Field(ge=0, le=INT32_MAX)] = 0  # SignalSource's seed is an Integer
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
        from .location import where  # location reads the schema: imported when used

        return where(self._file, self._lines, loc)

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
        from .checks import semantic_problems  # the checks read the schema: imported when used
        from .location import by_line, message

        try:
            new = Scenario.model_validate(data)
        except ValidationError as exc:
            name = str(self._file) if self._file is not None else "<scenario>"
            raise ScenarioError([f"{name}: {change}: {message(e)}"
                                 for e in exc.errors()]) from None
        new._file, new._lines = self._file, self._lines
        same_sources = data.get("sources") == self._data().get("sources")
        new._built = self._built if same_sources else None
        new._skipped = dict(self._skipped)
        problems = semantic_problems(new, change if skip_windows else None)
        if problems:
            raise ScenarioError(by_line(problems))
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
