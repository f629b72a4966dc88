"""The ``sweep:`` section of a scenario: what to vary, how to sample it, what passes.

A sweep runs a scenario many times, every variant once per *sample*; a sample is
one value of each swept parameter. The section sits at the top level of the
scenario file, beside ``instances:`` and ``variants:``::

    sweep:
      method: lhs              # grid (full factorial) | random | lhs | sobol
      samples: 500             # not with grid (the grid has the product of its axes)
      seed: 2024               # samples and noise seeds derive from it
      noise_seeds: [plant.seed]   # Integer parameters given a seed per sample
      parameters:              # instance.parameter -> its variation
        plant.J_A: {kind: uniform, relative: 0.2}        # nominal x [0.8, 1.2]
        plant.b_f: {kind: uniform, low: 0.004, high: 0.008}
        plant.K_s: {kind: normal, relative_std: 0.05}    # mean: the nominal value
        plant.K_pv: {kind: loguniform, relative: 0.2}
        plant.K_iv: {kind: values, values: [1.2, 1.3455, 1.5]}
        controller.I_d: {kind: linspace, start: 0.00968, stop: 0.06776, num: 4}
      spec:                    # limits a run must meet to pass (pass rate per variant)
        - {metric: tracking.rms_error, variant: two_dof, max: 0.01}

Variations (``kind``: fields): ``values``: values (any type the parameter takes);
``linspace``: start, stop, num; ``uniform``: low and high, or relative ``r``
(``nominal x [1 - r, 1 + r]``); ``normal``: std or relative_std (``x |nominal|``),
mean (default: the nominal value); ``loguniform``: low and high (> 0), or
relative ``r < 1`` (``nominal x [1 - r, 1 + r]``, log-uniform between). The nominal
value of ``instance.parameter`` is the instance's ``parameters`` entry, else the
FMU's start value. Distributions need a Real parameter; ``grid`` takes only
``values`` and ``linspace``; ``sobol`` needs a power of two samples.

Sampling is reproducible: ``random`` draws from ``numpy.random.Generator(PCG64(
SeedSequence(seed)))``, ``lhs`` and ``sobol`` are ``scipy.stats.qmc``'s (scrambled)
with that generator (``lhs`` by :func:`latin_hypercube`, the same operations); each
draws points in the unit cube that the variations map by their inverse distribution
functions (a ``values`` or ``linspace`` axis by equal bins). Sample ``i`` gives the
parameter named ``k``-th in ``noise_seeds`` the value
``SeedSequence([seed, i]).generate_state(K)[k] >> 1`` (a non-negative
32-bit integer), the same for every variant of the sample (common random
numbers: the variants of a sample see the same sensor noise), so any sample can
be rerun alone (``sea-fmu sweep SCENARIO --only i``) and gives the same numbers.

The study this is made for is *model mismatch*: the plant and the controller are
separate instances, so perturbing the plant's parameters while the controller's
design parameters stay nominal asks how a design holds up when the real actuator
is not the one it was designed for.

:func:`load_sweep` reads the file, takes the ``sweep:`` section out (the rest is
an ordinary scenario, read by the scenario loader with the same line numbers),
reads the files the scenario names once (:mod:`.inputs`: hashed, copied), checks
the section, and reports every problem as ``file:line: sweep.path: message`` in
one :class:`SweepError`. Before any run, every sample is checked as the
scenario's own parameters are: each value against its FMU variable's declared
type and range (a Boolean is no Real, ``2.5`` no Integer), and the instances of a
sea-fmu model with the core's ranges in every variant (a sample with a negative
inertia is refused, naming the sample, the field and the value); and the sweep's
work against the limits (samples x variants at most ``MAX_SWEEP_RUNS``, and with
the steps of a run at most ``MAX_TOTAL_STEPS``, :mod:`sea_fmu.cosim.limits`).
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from sea_fmu import __version__
from sea_fmu.sweep import adapter, inputs
from sea_fmu.sweep.adapter import ScenarioError

__all__ = ["SweepError", "SweepSection", "Sweep", "load_sweep", "parse_sweep", "MAX_SAMPLES",
           "noise_seed_values", "unit_samples"]

#: Largest number of samples of one sweep (each runs every variant).
MAX_SAMPLES = 1_000_000
#: Unit-cube coordinates are kept this far inside (0, 1), so that an inverse
#: distribution function (the normal's) stays finite.
_UNIT_MARGIN = 2.0 ** -53


class SweepError(ScenarioError):
    """The ``sweep:`` section (or the scenario around it) is invalid; see ``problems``."""


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError(f"must be finite, got {v!r}")
    return v


Finite = Annotated[float, AfterValidator(_finite)]


def _check_ref(v: str) -> str:
    inst, dot, name = v.partition(".")
    if not (dot and inst.isidentifier() and name):
        raise ValueError(f"expected 'instance.parameter', got {v!r}")
    return v


Ref = Annotated[str, AfterValidator(_check_ref)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class _Variation(_Model):
    def discrete(self) -> list[Any] | None:
        """The values of a discrete axis (``None`` for a distribution)."""
        return None

    def resolve(self, nominal: Any) -> dict[str, float]:  # pragma: no cover - overridden
        """Absolute parameters of the distribution, given the nominal value."""
        raise NotImplementedError

    def needs_nominal(self) -> bool:
        return False


class ValuesVariation(_Variation):
    """Explicit values."""

    kind: Literal["values"]
    values: Annotated[list[bool | int | Finite | str], Field(min_length=1)]

    def discrete(self):
        return list(self.values)


class LinspaceVariation(_Variation):
    """``num`` equally spaced values from ``start`` to ``stop`` (both included)."""

    kind: Literal["linspace"]
    start: Finite
    stop: Finite
    num: Annotated[int, Field(ge=1, le=MAX_SAMPLES)]

    def discrete(self):
        return [float(x) for x in np.linspace(self.start, self.stop, self.num)]


class _Bounded(_Variation):
    low: Finite | None = None
    high: Finite | None = None
    relative: Annotated[Finite, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _one(self):
        if self.relative is None:
            if self.low is None or self.high is None:
                raise ValueError("give 'low' and 'high', or 'relative'")
            if not self.high > self.low:
                raise ValueError(f"high ({self.high:g}) must exceed low ({self.low:g})")
        elif self.low is not None or self.high is not None:
            raise ValueError("give 'low' and 'high', or 'relative', not both")
        return self

    def needs_nominal(self):
        return self.relative is not None

    def resolve(self, nominal):
        if self.relative is None:
            return {"low": self.low, "high": self.high}
        lo, hi = nominal * (1 - self.relative), nominal * (1 + self.relative)
        return {"low": min(lo, hi), "high": max(lo, hi)}


class UniformVariation(_Bounded):
    """Uniform on ``[low, high]`` or on ``nominal x [1 - relative, 1 + relative]``."""

    kind: Literal["uniform"]


class LogUniformVariation(_Bounded):
    """Log-uniform on ``[low, high]`` (both > 0) or ``nominal x [1 - r, 1 + r]``, r < 1."""

    kind: Literal["loguniform"]

    @model_validator(mode="after")
    def _positive(self):
        if self.relative is not None and not self.relative < 1:
            raise ValueError(f"relative must be below 1 (got {self.relative:g}): the "
                             f"lower bound nominal x (1 - relative) must stay positive")
        if self.low is not None and not self.low > 0:
            raise ValueError(f"low must be positive for a log-uniform (got {self.low:g})")
        return self


class NormalVariation(_Variation):
    """Gaussian with ``mean`` (default: the nominal) and ``std`` or ``relative_std``."""

    kind: Literal["normal"]
    mean: Finite | None = None
    std: Annotated[Finite, Field(gt=0)] | None = None
    relative_std: Annotated[Finite, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _one(self):
        if (self.std is None) == (self.relative_std is None):
            raise ValueError("give exactly one of 'std' or 'relative_std'")
        return self

    def needs_nominal(self):
        return self.mean is None or self.relative_std is not None

    def resolve(self, nominal):
        mean = self.mean if self.mean is not None else float(nominal)
        std = self.std if self.std is not None else self.relative_std * abs(float(nominal))
        return {"mean": mean, "std": std}


Variation = Annotated[ValuesVariation | LinspaceVariation | UniformVariation
                      | LogUniformVariation | NormalVariation, Field(discriminator="kind")]


class SpecLimit(_Model):
    """A limit a run must meet: ``min <= metric <= max`` (one or both), in one variant or all."""

    metric: Annotated[str, Field(min_length=1)]
    variant: str | None = None
    min: Finite | None = None
    max: Finite | None = None

    @model_validator(mode="after")
    def _bound(self):
        if self.min is None and self.max is None:
            raise ValueError("give 'min', 'max' or both")
        if self.min is not None and self.max is not None and not self.max >= self.min:
            raise ValueError(f"max ({self.max:g}) is below min ({self.min:g})")
        return self

    def label(self) -> str:
        """``tracking.rms_error <= 0.01`` (the variant is shown apart)."""
        if self.min is not None and self.max is not None:
            return f"{self.min:g} <= {self.metric} <= {self.max:g}"
        if self.max is not None:
            return f"{self.metric} <= {self.max:g}"
        return f"{self.metric} >= {self.min:g}"

    def passes(self, value: float | None) -> bool:
        """Whether ``value`` meets the limit (a missing or NaN value does not)."""
        if value is None or not math.isfinite(value):
            return False
        return ((self.min is None or value >= self.min)
                and (self.max is None or value <= self.max))


class SweepSection(_Model):
    """The validated ``sweep:`` section; see the module docstring."""

    parameters: Annotated[dict[Ref, Variation], Field(min_length=1)]
    method: Literal["grid", "random", "lhs", "sobol"] = "lhs"
    samples: Annotated[int, Field(ge=1, le=MAX_SAMPLES)] | None = None
    seed: Annotated[int, Field(ge=0, lt=2 ** 63)] = 0
    noise_seeds: list[Ref] = []
    spec: list[SpecLimit] = []


_FIELDS = sorted({f for m in (SweepSection, ValuesVariation, LinspaceVariation,
                              UniformVariation, LogUniformVariation, NormalVariation, SpecLimit)
                  for f in m.model_fields})


# ----------------------------------------------------------------------------- sampling


def unit_samples(method: str, n: int, d: int, seed: int) -> np.ndarray:
    """``(n, d)`` points in the open unit cube, reproducible from ``seed``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    if method == "random":
        u = rng.random((n, d))
    elif method == "lhs":
        u = latin_hypercube(rng, n, d)
    elif method == "sobol":
        from scipy.stats import qmc

        u = qmc.Sobol(d=d, scramble=True, rng=rng).random_base2(int(n).bit_length() - 1)
    else:  # pragma: no cover - the schema allows no other
        raise ValueError(f"unknown method {method!r}")
    return np.clip(u, _UNIT_MARGIN, 1.0 - _UNIT_MARGIN)


def latin_hypercube(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """``scipy.stats.qmc.LatinHypercube(d=d, rng=rng).random(n)`` (scrambled, strength 1,
    no optimisation): its operations, on numpy alone, because importing
    :mod:`scipy.stats` costs about a second of CPU before a sweep's first run
    (``tests/sweep/test_sweep_sampling.py`` checks the two agree to the last bit).

    As scipy does, the points are drawn by a child of ``rng``'s seed sequence: ``n``
    uniform offsets, then one shuffled ``1..n`` column per dimension.
    """
    bits = rng.bit_generator
    child = np.random.Generator(type(bits)(bits.seed_seq.spawn(1)[0]))
    offsets = child.uniform(size=(n, d))
    perms = np.tile(np.arange(1, n + 1), (d, 1))
    for i in range(d):
        child.shuffle(perms[i, :])
    return (perms.T - offsets) / n


def _map_axis(var: _Variation, u: np.ndarray, resolved: dict[str, float]) -> list[Any]:
    """Map unit coordinates ``u`` to values of one variation."""
    values = var.discrete()
    if values is not None:
        idx = np.minimum((u * len(values)).astype(np.int64), len(values) - 1)
        return [values[i] for i in idx]
    if isinstance(var, UniformVariation):
        x = resolved["low"] + u * (resolved["high"] - resolved["low"])
    elif isinstance(var, LogUniformVariation):
        lo, hi = math.log(resolved["low"]), math.log(resolved["high"])
        x = np.exp(lo + u * (hi - lo))
    else:
        from scipy.special import ndtri

        x = resolved["mean"] + resolved["std"] * ndtri(u)
    return [float(v) for v in x]


def noise_seed_values(seed: int, index: int, refs: list[str]) -> dict[str, int]:
    """The noise seeds of sample ``index``: ``SeedSequence([seed, index])`` words >> 1."""
    if not refs:
        return {}
    words = np.random.SeedSequence([seed, index]).generate_state(len(refs), np.uint32)
    return {ref: int(w) >> 1 for ref, w in zip(refs, words, strict=True)}


# ----------------------------------------------------------------------------- the sweep


@dataclass
class Sweep:
    """A checked sweep: the scenario, the samples, and what a worker needs to rerun them.

    Attributes
    ----------
    file : Path
        The scenario file.
    text : str
        Its text with the ``sweep:`` section blanked out (same line numbers): what
        the workers parse.
    section : SweepSection
        The ``sweep:`` section.
    prepared : adapter.Prepared
        The scenario checked once (``native`` and ``stop_time`` applied).
    native : bool
        Every built-in instance runs its native FMU.
    stop_time : float or None
        The stop time override.
    refs : list of str
        The swept parameters, in file order.
    resolved : dict
        ``ref ->`` absolute parameters of its variation (bounds, mean and std), or
        its values.
    nominal : dict
        ``ref ->`` nominal value.
    samples : list of dict
        Per sample: ``ref -> value`` (noise seeds not included).
    variants : list of str
        The scenario's runs, in order; every sample runs each.
    fingerprint : str
        SHA-256 of :attr:`inputs_record` (everything that decides the rows).
    inputs : Inputs
        The files the scenario names, read once and copied (:mod:`.inputs`).
    inputs_record : dict
        What the fingerprint covers, part by part (:func:`components`): the journal
        keeps it, so a refused ``--resume`` says what changed.
    """

    file: Path
    text: str
    section: SweepSection
    prepared: Any
    native: bool
    stop_time: float | None
    refs: list[str]
    resolved: dict[str, dict[str, Any]]
    nominal: dict[str, Any]
    samples: list[dict[str, Any]]
    variants: list[str]
    fingerprint: str = ""
    lines: dict[tuple, int] = field(default_factory=dict, repr=False)
    inputs: inputs.Inputs | None = field(default=None, repr=False)
    inputs_record: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def n_samples(self) -> int:
        return len(self.samples)

    @property
    def n_runs(self) -> int:
        """Rows of the table: samples x variants."""
        return len(self.samples) * len(self.variants)

    def seeds(self, index: int) -> dict[str, int]:
        """The noise seeds of sample ``index``."""
        return noise_seed_values(self.section.seed, index, self.section.noise_seeds)

    def overrides(self, index: int) -> dict[str, Any]:
        """Everything sample ``index`` sets: its values and its noise seeds."""
        return {**self.samples[index], **self.seeds(index)}

    def where(self, loc: tuple) -> str:
        """``file:line`` of ``("sweep", ...)``."""
        return adapter.where(self.file, self.lines, loc)

    def column_unit(self, column: str) -> str:
        """The unit of a column of the sweep's table: a parameter or signal of its FMUs,
        or ``metric.figure`` (:func:`sea_fmu.analysis.metrics.column_unit`)."""
        from sea_fmu.analysis.metrics import column_unit

        prep = self.prepared
        units = {f"{inst}.{var}": info.unit(var)
                 for inst, info in prep.infos.items() for var in info.variables}
        return column_unit(column, dict(prep.scenario.active_metrics()), units)

    def definition(self) -> dict[str, Any]:
        """What ``sweep.json`` records of the definition."""
        return {"scenario": str(self.file), "name": self.prepared.scenario.name,
                "section": self.section.model_dump(mode="json", exclude_none=True),
                "resolved": self.resolved, "nominal": self.nominal,
                "samples": self.n_samples, "variants": self.variants,
                "native": self.native, "stop_time": self.stop_time,
                "fingerprint": self.fingerprint, "inputs": self.inputs_record}


def _format(exc: ValidationError, file: Path, lines: dict, data: Any) -> list[str]:
    out: dict[tuple, list[str]] = {}
    for err in exc.errors():
        loc = adapter.clean_loc(tuple(err["loc"]), data)
        if err["type"] == "extra_forbidden":
            key = str(err["loc"][-1])
            close = difflib.get_close_matches(key, _FIELDS, n=1, cutoff=0.7)
            msg = f"unknown key {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
        else:
            msg = adapter.pydantic_message(err)
        msgs = out.setdefault(loc, [])
        if msg not in msgs:
            msgs.append(msg)
    return [f"{adapter.where(file, lines, ('sweep',) + loc)}: "
            f"{adapter.fmt_loc(('sweep',) + loc)}: {'; or '.join(msgs)}"
            for loc, msgs in out.items()]


def _blank(text: str, start: int, end: int) -> str:
    """``text`` with ``[start, end)`` replaced by spaces, its line breaks kept."""
    part = "".join(c if c in "\r\n" else " " for c in text[start:end])
    return text[:start] + part + text[end:]


def _split(text: str, file: Path) -> tuple[dict, str, dict[tuple, int], list, Any]:
    """``(sweep data, scenario text without it, line map, duplicate keys, YAML node)``."""
    name = str(file)
    data, node = adapter.load_yaml(text, name)
    if not isinstance(data, dict) or node is None:
        adapter.parse_scenario(text, file)  # says what is wrong with the top level
        raise SweepError([f"{name}:1: (top level): expected a mapping of scenario keys"])
    dups: list = []
    lines = adapter.line_map(node, (), None, dups)
    keys = [(k, v) for k, v in node.value if getattr(k, "value", None) == "sweep"]
    if not keys:
        raise SweepError([f"{name}:1: sweep: the scenario has no 'sweep:' section (its "
                          f"format: docs/scenario_format.md, \"The sweep: section\")"])
    if node.flow_style:
        raise SweepError([f"{name}:1: sweep: write the scenario's top level in block style "
                          f"(one key per line) to give it a 'sweep:' section"])
    stripped = text
    for k, v in keys:
        stripped = _blank(stripped, k.start_mark.index, v.end_mark.index)
    dup_lines = [(p, line) for p, line in dups if p[:1] == ("sweep",)]
    return data["sweep"], stripped, lines, dup_lines, node


class _Checker:
    """The checks the schema cannot make: against the scenario and its FMUs."""

    def __init__(self, sec: SweepSection, prep, file: Path, lines: dict):
        self.sec, self.prep, self.file, self.lines = sec, prep, file, lines
        self.out: list[str] = []
        self.nominal: dict[str, Any] = {}
        self.resolved: dict[str, dict[str, Any]] = {}
        sc = prep.scenario
        self.set_by: dict[str, str] = {}  # ref -> the first variant that sets it
        for name, over in sc.variants.items():
            for ref in over:
                self.set_by.setdefault(ref, repr(name))
        self.set_by.update({sw.param: "grid" for sw in sc.grid})

    def add(self, loc: tuple, msg: str) -> None:
        self.out.append(f"{adapter.where(self.file, self.lines, ('sweep',) + loc)}: "
                        f"{adapter.fmt_loc(('sweep',) + loc)}: {msg}")

    def known(self, loc: tuple, ref: str, types: tuple[str, ...]) -> tuple | None:
        """``parameter_info`` of ``ref`` if it can be swept with these types, else ``None``."""
        sc = self.prep.scenario
        inst, _, name = ref.partition(".")
        info = adapter.parameter_info(self.prep, ref) if inst in sc.instances else None
        causality, typ = (info[0], info[1]) if info else ("", "")
        if inst not in sc.instances:
            msg = f"unknown instance {inst!r} (instances: {', '.join(sorted(sc.instances))})"
        elif info is None:
            msg = f"{ref}: the FMU of {inst!r} has no variable {name!r}"
        elif causality not in ("parameter", "input"):
            msg = (f"{ref} is a{'n' if causality[0] in 'aeiou' else ''} {causality}; a sweep "
                   f"varies parameters (or inputs)")
        elif typ not in types:
            msg = f"{ref} is {typ}; this needs {' or '.join(types)}"
        elif ref in self.set_by:
            who = self.set_by[ref]
            msg = (f"{ref} is also set by {'the grid' if who == 'grid' else 'variant ' + who}"
                   f": the sample's value would replace it; vary it in one place")
        else:
            return info
        self.add(loc, msg)
        return None

    def parameter(self, ref: str, var: _Variation) -> None:
        loc = ("parameters", ref)
        types = ("Real", "Integer", "Boolean", "String", "Enumeration") \
            if isinstance(var, ValuesVariation) else ("Real",)
        info = self.known(loc, ref, types)
        if info is None:
            return
        nom = self.nominal[ref] = info[2]
        if var.discrete() is not None:
            self.resolved[ref] = {"values": var.discrete()}
            return
        if var.needs_nominal():
            relative = getattr(var, "relative", None) is not None \
                or getattr(var, "relative_std", None) is not None
            if not isinstance(nom, int | float) or isinstance(nom, bool) or \
                    not math.isfinite(nom):
                self.add(loc, f"{ref} has no numeric nominal value ({nom!r}) to be relative to")
                return
            if nom == 0 and relative:
                self.add(loc, f"a variation relative to {ref}'s nominal value 0 has no width; "
                              f"give absolute bounds")
                return
            if isinstance(var, LogUniformVariation) and nom < 0:
                self.add(loc, f"a log-uniform relative to the negative nominal value {nom:g} "
                              f"of {ref}: give absolute bounds")
                return
        self.resolved[ref] = var.resolve(nom)

    def noise_seeds(self) -> None:
        for i, ref in enumerate(self.sec.noise_seeds):
            loc = ("noise_seeds", i)
            if ref in self.sec.parameters:
                self.add(loc, f"{ref} is swept in parameters too; a noise seed is set by the "
                              f"sweep")
            elif self.sec.noise_seeds.index(ref) != i:
                self.add(loc, f"{ref} is listed twice")
            else:
                self.known(loc, ref, ("Integer",))

    def method(self) -> None:
        sec = self.sec
        if sec.method != "grid":
            if sec.samples is None:
                self.add(("samples",), f"method {sec.method} needs a number of samples")
            elif sec.method == "sobol" and sec.samples & (sec.samples - 1):
                below = 1 << (sec.samples.bit_length() - 1)
                self.add(("samples",), f"method sobol needs a power of two samples (its "
                                       f"balance properties), got {sec.samples}; e.g. {below} "
                                       f"or {2 * below}")
            return
        axes = {ref: v.discrete() for ref, v in sec.parameters.items()}
        for ref in (r for r, vals in axes.items() if vals is None):
            self.add(("parameters", ref), f"method grid takes values and linspace only (a "
                                          f"{sec.parameters[ref].kind} has no grid); use "
                                          f"method random, lhs or sobol")
        if any(v is None for v in axes.values()):
            return
        n = math.prod(len(v) for v in axes.values())
        if sec.samples is not None and sec.samples != n:
            self.add(("samples",), f"method grid makes {n} samples (the product of the axes); "
                                   f"leave samples out or give {n}")
        elif n > MAX_SAMPLES:
            self.add(("parameters",), f"the grid has {n} samples; the limit is MAX_SAMPLES = "
                                      f"{MAX_SAMPLES}")

    def spec(self) -> None:
        runs = adapter.variant_names(self.prep)
        metrics = adapter.metric_names(self.prep)
        for i, lim in enumerate(self.sec.spec):
            if lim.variant is not None and lim.variant not in runs:
                self.add(("spec", i, "variant"), f"unknown variant {lim.variant!r} (runs: "
                                                 f"{', '.join(runs)})")
            head, dot, rest = lim.metric.partition(".")
            if not dot or not rest:
                self.add(("spec", i, "metric"), f"expected 'metric.figure' (e.g. "
                                                f"{(metrics or ['tracking'])[0]}.rms_error), "
                                                f"got {lim.metric!r}")
            elif head not in metrics:
                self.add(("spec", i, "metric"), f"unknown metric {head!r} (metrics: "
                                                f"{', '.join(metrics) or 'none'})")


def _semantics(sec: SweepSection, prep, file: Path, lines: dict) -> tuple[list[str], dict, dict]:
    """Problems the schema cannot see, and the nominal values and resolved variations."""
    check = _Checker(sec, prep, file, lines)
    for ref, var in sec.parameters.items():
        check.parameter(ref, var)
    check.noise_seeds()
    check.method()
    check.spec()
    return check.out, check.nominal, check.resolved


def _samples(sec: SweepSection, resolved: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    refs = list(sec.parameters)
    if sec.method == "grid":
        axes = [sec.parameters[r].discrete() for r in refs]
        return [dict(zip(refs, combo, strict=True)) for combo in itertools.product(*axes)]
    u = unit_samples(sec.method, sec.samples, len(refs), sec.seed)
    cols = [_map_axis(sec.parameters[r], u[:, j], resolved[r]) for j, r in enumerate(refs)]
    return [dict(zip(refs, row, strict=True)) for row in zip(*cols, strict=True)]


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()


def components(text: str, section: SweepSection, native: bool, stop_time: float | None,
               files: dict[str, dict[str, str]] | None = None) -> dict[str, Any]:
    """What decides the rows of a sweep, part by part (the journal's record of it).

    The scenario text (the ``sweep:`` section blanked), the section (with a
    ``--samples`` override), ``--native``, ``--stop-time``, the sea-fmu version and
    the SHA-256 of every file the scenario names (``files``: label -> ``{"path",
    "sha256"}``, :meth:`.inputs.Inputs.digests`; the path is recorded for messages,
    only the bytes count: a moved folder is the same sweep).
    """
    return {"scenario": _sha(text),
            "section": _sha(json.dumps(section.model_dump(mode="json"), sort_keys=True)),
            "samples": section.samples, "native": bool(native), "stop_time": stop_time,
            "version": __version__, "files": dict(sorted((files or {}).items()))}


def fingerprint(text: str, section: SweepSection, native: bool, stop_time: float | None,
                files: dict[str, dict[str, str]] | None = None) -> str:
    """SHA-256 of what decides the rows of a sweep (:func:`components`, paths left out)."""
    parts = components(text, section, native, stop_time, files)
    parts["files"] = {k: v["sha256"] for k, v in parts["files"].items()}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def _count(sec: SweepSection) -> int:
    """Samples the section makes (``grid``: the product of its axes)."""
    if sec.method == "grid":
        return math.prod(len(v.discrete() or ()) for v in sec.parameters.values())
    return int(sec.samples or 0)


def _limit_problems(sec: SweepSection, prep, file: Path, lines: dict) -> list[str]:
    """The sweep's work against ``MAX_SWEEP_RUNS`` and ``MAX_TOTAL_STEPS``, before any."""
    lim = adapter.limits
    n, variants = _count(sec), len(adapter.variant_names(prep))
    runs, steps = n * variants, prep.scenario.time.n_steps
    loc = ("sweep", "samples") if sec.method != "grid" else ("sweep", "parameters")
    at = f"{adapter.where(file, lines, loc)}: {adapter.fmt_loc(loc)}"
    if runs > lim.MAX_SWEEP_RUNS:
        return [f"{at}: {n} samples x {variants} variants make {runs} runs; a sweep is "
                f"limited to MAX_SWEEP_RUNS = {lim.MAX_SWEEP_RUNS}"]
    if runs * steps > lim.MAX_TOTAL_STEPS:
        return [f"{at}: {n} samples x {variants} variants x {steps} steps make "
                f"{runs * steps} steps; the limit is MAX_TOTAL_STEPS = {lim.MAX_TOTAL_STEPS} "
                f"(fewer samples, or a shorter --stop-time)"]
    return []


def _typed(prep, ref: str, value: Any) -> tuple[Any, str | None]:
    """``(value as its variable takes it, None)`` or ``(value, why it is refused)``."""
    try:
        return adapter.typed_value(prep, ref, value), None
    except (adapter.SeaFmuError, ValueError) as exc:
        return value, str(exc)


def _value_problems(sec: SweepSection, prep, file: Path, lines: dict) -> list[str]:
    """Each value of a ``values`` or ``linspace`` axis against its variable's type and range."""
    out = []
    for ref, var in sec.parameters.items():
        for i, v in enumerate(var.discrete() or ()):
            why = _typed(prep, ref, v)[1]
            if why is not None:
                loc = ("sweep", "parameters", ref) + (
                    ("values", i) if isinstance(var, ValuesVariation) else ())
                out.append(f"{adapter.where(file, lines, loc)}: {adapter.fmt_loc(loc)}: {why}")
    return out


def _refused_run(side: list[int], refused) -> int:
    """How many of ``side`` from its start are ``refused`` (at least the first; bisection,
    the predicate being an interval's: refused up to a bound, accepted after it)."""
    lo, hi = 1, len(side)
    while lo < hi:
        mid = (lo + hi) // 2
        if refused(side[mid]):
            lo = mid + 1
        else:
            hi = mid
    return lo


def _sample_problems(sweep: Sweep) -> list[str]:
    """Every sample's values checked as the scenario's parameters are, before any run.

    A swept value goes through :func:`adapter.typed_value` (its variable's type and
    declared range; a ``values`` axis's ``2.0`` for an Integer is set as 2) and, in
    every variant, the core's check of the sea-fmu instance it sets
    (:func:`adapter.builtin_problems`), the other parameters as the variant sets
    them. Those ranges are intervals of each parameter (``J_A > 0``, ``T_d <=
    T_D_MAX``, a declared ``min``/``max``), so a numeric axis is checked at its
    smallest and largest value, and where one is refused the refused ones are
    found by bisection in the sorted values: a few checks per parameter instead of
    one per sample (the core's check of a plant costs about as much as its run).
    What only a combination of values makes impossible is left to the FMUs, which
    refuse it at initialisation: a ``failed`` row with their message.

    Returns
    -------
    list of str
        ``file:line: sweep.parameters['ref']: sample i (ref = value) is refused: why``,
        with how many samples more the same bound refuses.
    """
    prep, samples, cache = sweep.prepared, sweep.samples, {}

    def why(ref: str, value: Any) -> str | None:
        typed, problem = _typed(prep, ref, value)
        for variant in sweep.variants if problem is None else ():
            msgs = adapter.builtin_problems(prep, variant, {ref: typed}, cache)
            if msgs:
                return f"in variant {variant}: {msgs[0][0]}: {msgs[0][1]}"
        return problem

    out = []
    for ref in sweep.refs:
        values = [s[ref] for s in samples]
        loc = ("sweep", "parameters", ref)
        at = f"{sweep.where(loc)}: {adapter.fmt_loc(loc)}"
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        if not numeric:  # a values axis of Booleans or strings: each value once
            refused = {}
            for v in {(type(v), v) for v in values}:
                refused[v] = why(ref, v[1])
            bad = [i for i, v in enumerate(values) if refused[(type(v), v)] is not None]
            if bad:
                out.append(f"{at}: sample {bad[0]} ({ref} = {values[bad[0]]!r}) is refused: "
                           f"{refused[(type(values[bad[0]]), values[bad[0]])]}"
                           + (f"; {len(bad) - 1} more samples likewise" if len(bad) > 1 else ""))
            continue
        order = sorted(range(len(values)), key=values.__getitem__)
        for side, op in ((order, "<="), (order[::-1], ">=")):  # the smallest, then the largest
            first = why(ref, values[side[0]])
            if first is None:
                continue
            n = _refused_run(side, lambda i, r=ref, v=values: why(r, v[i]) is not None)
            more = f"; {n - 1} more samples are refused likewise ({ref} {op} " \
                   f"{values[side[n - 1]]!r})" if n > 1 else ""
            out.append(f"{at}: sample {side[0]} ({ref} = {values[side[0]]!r}) is refused: "
                       f"{first}{more}")
            if n == len(side):
                break
    for ref, var in sweep.section.parameters.items():  # a values axis's values as typed
        if var.discrete() is not None and not out:
            typed = {(type(v), v): _typed(prep, ref, v)[0] for v in var.discrete()}
            for s in samples:
                s[ref] = typed[(type(s[ref]), s[ref])]
    return out


def parse_sweep(text: str, file: Path, native: bool = False,
                stop_time: float | None = None, samples: int | None = None) -> Sweep:
    """Check a scenario text with a ``sweep:`` section and draw its samples.

    Parameters
    ----------
    text : str
        The scenario file's text.
    file : Path
        Its path (for messages and relative paths).
    native : bool
        Run every built-in instance's native FMU.
    stop_time : float, optional
        Override the scenario's stop time [s].
    samples : int, optional
        Override the section's ``samples`` (methods random, lhs and sobol): a smaller
        (or larger) study of the same definition; its samples are drawn afresh, not
        the first of the file's.

    Raises
    ------
    SweepError
        Every problem of the section (and of the scenario), as ``file:line: path:
        message``.
    """
    file = Path(file)
    raw, stripped, lines, dups, node = _split(text, file)
    problems = [f"{file}:{line}: {adapter.fmt_loc(p)}: duplicate key" for p, line in dups]
    section = None
    try:
        section = SweepSection.model_validate(raw)
    except ValidationError as exc:
        problems += _format(exc, file, lines, raw)
    named = inputs.Inputs(stripped)
    try:
        named = inputs.snapshot(stripped, node, file, lines)  # a file unreadable: refused
        sc = adapter.parse_scenario(named.text, file)
        strays = named.unknown(sc)
        if strays:  # the safety net: only the copies may be read
            raise ScenarioError([f"{adapter.where(file, lines, loc)}: {adapter.fmt_loc(loc)}: "
                                 f"the sweep cannot follow this name of a file ({name!r}) to "
                                 f"read it once; write it directly (no YAML alias or merge "
                                 f"key)" for loc, name in strays])
        prep = adapter.prepare(sc, native=native, stop_time=stop_time)
    except ScenarioError as exc:
        raise SweepError(adapter.by_line(problems + named.unmap(exc.problems))) from None
    if section is not None and samples is not None:
        if section.method == "grid":
            problems.append(f"{adapter.where(file, lines, ('sweep', 'method'))}: sweep.method: "
                            f"method grid makes its own samples; the sample count cannot be "
                            f"overridden")
        elif not 1 <= samples <= MAX_SAMPLES:
            problems.append(f"{adapter.where(file, lines, ('sweep',))}: sweep: the samples "
                            f"override {samples} is outside 1 to MAX_SAMPLES = {MAX_SAMPLES}")
        else:
            section = section.model_copy(update={"samples": int(samples)})
    if section is None or problems:
        raise SweepError(adapter.by_line(problems))
    more, nominal, resolved = _semantics(section, prep, file, lines)
    more = more or _limit_problems(section, prep, file, lines) \
        or _value_problems(section, prep, file, lines)
    if more:
        raise SweepError(adapter.by_line(more))
    files = named.digests()
    sweep = Sweep(file, stripped, section, prep, native, stop_time, list(section.parameters),
                  resolved, nominal, _samples(section, resolved), adapter.variant_names(prep),
                  fingerprint(stripped, section, native, stop_time, files), lines, named,
                  components(stripped, section, native, stop_time, files))
    refused = _sample_problems(sweep)
    if refused:
        raise SweepError(refused)
    return sweep


def load_sweep(path: str | Path, native: bool = False, stop_time: float | None = None,
               samples: int | None = None) -> Sweep:
    """Read a scenario file with a ``sweep:`` section; see :func:`parse_sweep`."""
    path = Path(path)
    try:
        text = adapter.read_text(path)
    except ScenarioError as exc:
        raise SweepError(exc.problems) from None
    return parse_sweep(text, path, native, stop_time, samples)
