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

    start: Finite = Field(0.0, description="Start time [s].")
    stop: Finite = Field(description="Stop time [s]; reached exactly by the grid.")
    step: Annotated[Finite, Field(gt=0)] = Field(description="Communication step size [s].")
    output_interval: Annotated[Finite, Field(gt=0)] | None = Field(
        None, description="Time between recorded rows [s], a whole number of steps "
                          "(default: every step).")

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

    fmu: Annotated[str, Field(min_length=1)] = Field(
        description="A built-in model name (SeaPlant, SeaController, HumanArm, SeaPlantBridge, "
                    "SignalSource, SeaPlantME) or a path to an FMU (.fmu file or extracted "
                    "folder), relative to the scenario's folder; ${VAR} and {builtin_dir} "
                    "are expanded.")
    params: Annotated[str, Field(min_length=1)] | None = Field(
        None, description="Parameter file (sea-fmu-params JSON) whose values are set as "
                          "parameters of the same names; relative to the scenario's folder.")
    parameters: dict[str, ParamValue] = Field(
        {}, description="Parameter and start values by variable name (number, boolean or "
                        "string); they override the params file.")
    description: str = Field("", description="Free text, for the reader.")
    #: Use the native C build of a built-in FMU (``sea-fmu build --native``).
    native: bool = Field(False, description="Use the native C build of a built-in FMU "
                                            "(sea-fmu build --native).")
    #: How the master integrates a Model Exchange FMU (only for one).
    solver: SolverSpec | None = Field(
        None, description="How the master integrates a Model Exchange FMU (only for one; "
                          "default cvode, rtol 1e-10).")


class SolverSpec(_Model):
    """The integrator of a Model Exchange instance (:class:`sea_fmu.cosim.me.MeSettings`).

    ``method`` ``cvode`` (SUNDIALS CVODE, BDF, relative tolerance ``rtol``), ``rk4``
    or ``euler`` (``substeps`` fixed substeps per communication step); the inputs are
    held over each communication step, as a co-simulation FMU holds them.
    """

    method: str = Field("cvode", description="Integrator: cvode, rk4 or euler.")
    rtol: Finite = Field(1e-10, description="Relative tolerance of cvode [1].")
    substeps: int = Field(10, description="Fixed substeps per communication step of rk4 "
                                          "and euler [1].")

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

    from_: VarRef = Field(alias="from", description="Source output, instance.variable.")
    to: VarRef = Field(description="Destination input, instance.variable.")
    factor: Finite = Field(1.0, description="Gain applied to the value [1].")
    offset: Finite = Field(0.0, description="Added after the gain, in the input's unit.")


class _SourceBase(_Model):
    def build(self, base_dir: Path) -> Source:  # pragma: no cover - overridden
        raise NotImplementedError


class ConstantSpec(_SourceBase):
    kind: Literal["constant"] = Field(description="Source kind.")
    value: Finite = Field(description="The value, in the input's unit.")

    def build(self, base_dir):
        return Constant(self.value)


class StepSpec(_SourceBase):
    kind: Literal["step"] = Field(description="Source kind.")
    height: Finite = Field(description="Change at start, in the input's unit.")
    offset: Finite = Field(0.0, description="Value before start, in the input's unit.")
    start: Finite = Field(0.0, description="Time of the step [s].")

    def build(self, base_dir):
        return Step(self.height, self.offset, self.start)


class RampSpec(_SourceBase):
    kind: Literal["ramp"] = Field(description="Source kind.")
    height: Finite = Field(description="Change over the ramp, in the input's unit.")
    duration: Annotated[Finite, Field(gt=0)] = Field(description="Ramp duration [s].")
    offset: Finite = Field(0.0, description="Value before start, in the input's unit.")
    start: Finite = Field(0.0, description="Time the ramp begins [s].")

    def build(self, base_dir):
        return Ramp(self.height, self.duration, self.offset, self.start)


class SineSpec(_SourceBase):
    kind: Literal["sine"] = Field(description="Source kind.")
    amplitude: Finite = Field(description="Amplitude, in the input's unit.")
    frequency: Annotated[Finite, Field(ge=0)] = Field(description="Frequency [Hz].")
    phase: Finite = Field(0.0, description="Phase at start [rad].")
    offset: Finite = Field(0.0, description="Added to the sine, and the value before start.")
    start: Finite = Field(0.0, description="Time the sine begins [s].")

    def build(self, base_dir):
        return Sine(self.amplitude, self.frequency, self.phase, self.offset, self.start)


class ChirpSpec(_SourceBase):
    kind: Literal["chirp"] = Field(description="Source kind.")
    amplitude: Finite = Field(description="Amplitude, in the input's unit.")
    f0: Annotated[Finite, Field(ge=0)] = Field(description="Frequency at start [Hz].")
    f1: Annotated[Finite, Field(ge=0)] = Field(description="Frequency after duration [Hz].")
    duration: Annotated[Finite, Field(gt=0)] = Field(description="Sweep duration [s].")
    method: Literal["linear", "logarithmic"] = Field(
        "linear", description="Frequency law (logarithmic needs f0 > 0 and f1 > 0).")
    phase: Finite = Field(0.0, description="Phase at start [rad].")
    offset: Finite = Field(0.0, description="Added to the chirp, and the value before start.")
    start: Finite = Field(0.0, description="Time the chirp begins [s].")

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

    kind: Literal["table"] = Field(description="Source kind.")
    file: str | None = Field(
        None, description="CSV file, inside the scenario's folder or an absolute path; "
                          "exactly one of file and points.")
    points: Annotated[list[Annotated[list[Finite], Field(min_length=2, max_length=2)]],
                      BeforeValidator(_tuples_to_lists)] | None = Field(
        None, description="Inline [[t, y], ...] pairs (t in s); exactly one of file and points.")
    time_column: str | Annotated[int, Field(ge=0)] = Field(
        0, description="The file's time column [s], by header name or 0-based index.")
    value_column: str | Annotated[int, Field(ge=0)] = Field(
        1, description="The file's value column, by header name or 0-based index.")
    offset: Finite = Field(0.0, description="Added to the value after scaling.")
    scale: Finite = Field(1.0, description="Factor on the table's values [1].")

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
    kind: Literal["noise"] = Field(description="Source kind.")
    variance: Annotated[Finite, Field(ge=0)] | None = Field(
        None, description="Variance of the white Gaussian noise (the unit squared); "
                          "exactly one of variance and std.")
    std: Annotated[Finite, Field(ge=0)] | None = Field(
        None, description="Standard deviation, in the input's unit; exactly one of variance "
                          "and std.")
    seed: Annotated[int, Field(ge=0, le=INT32_MAX)] = Field(  # SignalSource's seed is an Integer
        0, description="Seed of the noise sequence (an Integer, as SignalSource's).")
    offset: Finite = Field(0.0, description="Mean of the noise, in the input's unit.")

    @model_validator(mode="after")
    def _one(self):
        if (self.variance is None) == (self.std is None):
            raise ValueError("give exactly one of 'variance' or 'std'")
        return self

    def build(self, base_dir):
        return Noise(self.variance, self.std, self.seed, self.offset)


class SumSpec(_SourceBase):
    kind: Literal["sum"] = Field(description="Source kind.")
    terms: Annotated[list[SourceSpec], Field(min_length=1)] = Field(
        description="Sources added together.")
    offset: Finite = Field(0.0, description="Added to the sum.")

    def build(self, base_dir):
        return Sum([t.build(base_dir) for t in self.terms], self.offset)


SourceSpec = Annotated[ConstantSpec | StepSpec | RampSpec | SineSpec | ChirpSpec | TableSpec
                       | NoiseSpec | SumSpec, Field(discriminator="kind")]
SumSpec.model_rebuild()


class CouplingSpec(_Model):
    """Gauss-Seidel (ordered; ``order`` or derived from the connections) or Jacobi."""

    method: Literal["gauss-seidel", "jacobi"] = Field(
        "gauss-seidel", description="Gauss-Seidel (one instance after another) or Jacobi (all "
                                    "at once, one step more delay); a plain string is this.")
    order: list[str] | None = Field(
        None, description="Gauss-Seidel stepping order of the instances (default: derived "
                          "from the connections).")


class GridSpec(_Model):
    """Run once per value of one parameter (``labels`` name the runs); each entry of
    ``grid:`` multiplies the variants."""

    param: VarRef = Field(description="The parameter, instance.parameter.")
    values: Annotated[list[ParamValue], Field(min_length=1)] = Field(
        description="Its values, one run each (numbers, booleans or strings).")
    labels: list[str] | None = Field(
        None, description="A name per value, used in the variant names (default: "
                          "<parameter>_<value>).")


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


#: Top-level keys that were renamed: old name -> new name. A file with the old one is
#: read as if it said the new one, with a note; a file with both is refused.
RENAMED = {"sweeps": "grid"}
#: Why each was renamed (the note's words).
RENAMED_WHY = {"sweeps": "a list that multiplies the variants, one letter away from "
                         "sweep:, the sampling study of sea-fmu sweep"}


class Scenario(_Model):
    """A scenario file: its top-level sections (the format: :mod:`sea_fmu.cosim.scenario`)."""

    name: str = Field(description="Name of the scenario; results go to results/<name>/.")
    description: str = Field("", description="Free text, for the reader.")
    time: TimeSpec = Field(description="The time grid.")
    instances: Annotated[dict[str, InstanceSpec], Field(min_length=1)] = Field(
        description="The FMU instances by name.")
    connections: list[ConnectionSpec] = Field(
        [], description="Output-to-input connections, to = factor * from + offset.")
    sources: dict[str, SourceSpec] = Field(
        {}, description="Signals on inputs (instance.input), added to a connection on the "
                        "same input.")
    coupling: CouplingSpec = Field(
        CouplingSpec(), description="How the instances are stepped; a string is the method.")
    record: list[VarRef] | None = Field(
        None, description="Variables to record (default: every output); the metrics' "
                          "variables are added.")
    variants: dict[str, dict[str, ParamValue]] = Field(
        {}, description="Named runs, each a map of instance.parameter to value (default: "
                        "one run, default).")
    grid: list[GridSpec] = Field(
        [], description="Parameter lists, each multiplying the variants (the old name "
                        "sweeps: is still read, with a note).")
    metrics: list[MetricSpec] = Field(
        [], description="Figures computed from each run's record (by kind).")
    #: The ``sweep:`` section of ``sea-fmu sweep`` (sampled parameter variations), checked
    #: by :mod:`sea_fmu.sweep.spec`, which sits above this layer; a run ignores it.
    sweep: dict[str, Any] | None = Field(
        None, description="The sampling study of sea-fmu sweep (see the sweep: section "
                          "below); a run ignores it.")

    _file: Path | None = PrivateAttr(default=None)
    _lines: dict[tuple, int] = PrivateAttr(default_factory=dict)
    #: The sources, built once by the checks: (instance, input) -> Source.
    _built: dict[tuple[str, str], Source] | None = PrivateAttr(default=None)
    #: Metrics a command-line change leaves without samples: index -> why.
    _skipped: dict[int, str] = PrivateAttr(default_factory=dict)
    #: ``file:line: key: note`` of each old key name the file used (:data:`RENAMED`).
    _notes: list[str] = PrivateAttr(default_factory=list)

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
    def notes(self) -> list[str]:
        """``file:line: key: note`` of each old key name the file used (read under its
        new name, :data:`RENAMED`)."""
        return list(self._notes)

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
        """Number of runs, ``max(1, variants) x values of each grid entry`` (without
        expanding)."""
        n = max(1, len(self.variants))
        for sw in self.grid:
            n *= len(sw.values)
        return n

    def expand_variants(self) -> list[Variant]:
        """The runs: every named variant (or one ``default``) times every grid value."""
        named: list[tuple[str | None, dict]] = (
            [(n, {split_ref(k): v for k, v in o.items()}) for n, o in self.variants.items()]
            or [(None, {})])
        axes = []
        for sw in self.grid:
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
        new._notes = list(self._notes)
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
