"""What every metric kind shares: the spec's base and field types, windows, text helpers.

A metric kind is one module of :mod:`sea_fmu.analysis.metrics` with

* ``Spec``: its pydantic model in the scenario file (a :class:`MetricSpec` with a
  ``kind`` literal); the scenario schema takes the union of every kind's ``Spec``;
* ``compute(spec, data, window, context) -> (figures, extras)``: JSON-ready figures
  and the arrays its plot needs, from a run's recorded data (the figure itself is
  drawn by :mod:`sea_fmu.plots`, which imports matplotlib; this package never does);
* ``summary(figures, units) -> str``: the line ``sea-fmu run`` prints, every figure with
  its unit (``units``: column -> unit, from the FMUs' interface);
* ``Stream(spec, grid, context)``: the same figures from a streaming pass over the record as
  the run writes it (a :class:`WindowedStream`: ``write(block)`` per chunk of rows, then
  ``finish(context, decimated)``), for runs too long to keep; its memory does not grow
  with the run. The figures agree with ``compute``'s to rounding (sums in another
  order, least squares by sequential QR), not bit for bit: ``compute`` stays the one
  used for records that are kept whole.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict

from sea_fmu.core.errors import SeaFmuError

__all__ = ["MetricError", "MetricSpec", "Context", "StrictModel", "Finite", "VarRef", "REF",
           "select", "window", "fmt", "with_unit", "unit_of", "Grid",
           "WindowedStream",
           "SequentialLstsq", "Moments"]

#: ``instance.variable`` (the variable name may contain dots).
REF = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.(\S+)$")


class MetricError(SeaFmuError, ValueError):
    """A metric cannot be computed from the data given (too short, no excitation...)."""


# ----------------------------------------------------------------------------- spec fields


def _check_ref(value: str) -> str:
    if not REF.match(value):
        raise ValueError(f"expected 'instance.variable', got {value!r}")
    return value


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError(f"must be finite, got {v!r}")
    return v


#: ``"instance.variable"``.
VarRef = Annotated[str, AfterValidator(_check_ref)]
#: A finite float (an integer is accepted).
Finite = Annotated[float, AfterValidator(_finite)]


class StrictModel(BaseModel):
    """Scenario models: unknown keys refused, nothing coerced but int -> float."""

    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=True)


class MetricSpec(StrictModel):
    """Fields every metric takes: a ``name`` and the window ``after``/``until`` [s]."""

    name: str | None = None
    after: Finite | None = None
    until: Finite | None = None
    #: Fields holding the ``instance.variable`` of a Real signal the metric reads.
    SIGNALS: ClassVar[tuple[str, ...]] = ()

    def signals(self) -> dict[str, str]:
        """Field -> ``instance.variable`` of every signal the metric reads."""
        return {k: getattr(self, k) for k in self.SIGNALS if isinstance(getattr(self, k), str)}

    def refs(self) -> list[str]:
        """Variables this metric reads (recorded automatically)."""
        return list(self.signals().values())

    def parameter_refs(self) -> dict[str, str]:
        """Field -> ``instance.parameter`` the metric reads from the run's parameters."""
        return {}

    def instance_refs(self) -> dict[str, str]:
        """Field -> instance name the metric reads (e.g. ``theory``)."""
        return {}


# ----------------------------------------------------------------------------- computing


@dataclass(frozen=True)
class Context:
    """What a metric may ask of the run besides its data.

    Attributes
    ----------
    parameters : callable
        ``parameters(instance)`` -> every parameter of that instance as the run set
        it (FMU start values, the scenario's values, the variant's overrides).
    """

    parameters: Callable[[str], dict[str, Any]]


def select(t: np.ndarray, after: float | None = None, until: float | None = None) -> np.ndarray:
    """Boolean mask of the samples with ``after <= t <= until`` (either bound optional)."""
    t = np.asarray(t, dtype=float)
    mask = np.ones(t.shape, dtype=bool)
    if after is not None:
        mask &= t >= after - 1e-12
    if until is not None:
        mask &= t <= until + 1e-12
    return mask


def window(data: np.ndarray, spec: MetricSpec) -> np.ndarray:
    """The mask of ``spec``'s window in a run's data.

    Raises
    ------
    MetricError
        If no sample lies in the window.
    """
    mask = select(data["time"], spec.after, spec.until)
    if not np.any(mask):
        t = data["time"]
        raise MetricError(f"no samples in the window [{spec.after}, {spec.until}] "
                          f"(the run covers {t[0]:g} to {t[-1]:g} s)")
    return mask


def _arrays(*arrays: np.ndarray) -> list[np.ndarray]:
    out = [np.asarray(a, dtype=float).ravel() for a in arrays]
    n = out[0].size
    for a in out[1:]:
        if a.size != n:
            raise MetricError(f"signals have different lengths ({n} and {a.size})")
    return out


def _sample_time(t: np.ndarray) -> float:
    if t.size < 2:
        raise MetricError("need at least two samples")
    dt = np.diff(t)
    h = float(np.median(dt))
    if not h > 0 or np.max(np.abs(dt - h)) > 1e-6 * h:
        raise MetricError("samples are not uniformly spaced in time")
    return h


# ----------------------------------------------------------------------------- text


def fmt(x: Any, spec: str = ".4g") -> str:
    """A figure for a summary line (``n/a`` for None and NaN)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return format(x, spec)


def with_unit(x: Any, unit: str | None, spec: str = ".4g") -> str:
    """:func:`fmt` of ``x`` followed by ``unit`` (as the FMU interface names it; nothing
    for a dimensionless ``1`` or an unknown unit)."""
    text = fmt(x, spec)
    return f"{text} {unit}" if unit and unit != "1" and text != "n/a" else text


#: Units every kind's figures share, by the end of the figure's name.
_BY_SUFFIX = (("_hz", "Hz"), ("_deg", "deg"), ("_db", "dB"), ("_s", "s"))
#: Figures that count something (dimensionless).
_COUNTS = frozenset({"n_samples", "n_saturated", "n_bins", "n_extrema", "episodes"})


def unit_of(rules: Mapping[str, str], key: str, refs: Any, units: Mapping[str, str]) -> str:
    """The unit of figure ``key`` (``theory.K``: the leaf ``K``) of a metric kind whose
    figures' units are ``rules`` (the kind's ``UNITS``), ``""`` if not known.

    A rule is ``"1"`` (dimensionless), a field of the spec (``"output"``: the unit of
    the signal it names, from ``units``: ``instance.variable`` -> unit) or a ratio of two
    (``"torque/angle"``). ``refs`` holds those fields: the spec, or the figures'
    dictionary (which carries them). A name ending ``_hz``, ``_deg``, ``_db`` or ``_s``
    is in that unit and a count is ``1``, for every kind.
    """
    leaf = key.rsplit(".", 1)[-1]
    for suffix, unit in _BY_SUFFIX:
        if leaf.endswith(suffix):
            return unit
    if leaf in _COUNTS:
        return "1"
    rule = rules.get(leaf, "")
    if rule in ("", "1"):
        return rule

    def signal_unit(field: str) -> str:
        ref = refs.get(field) if isinstance(refs, Mapping) else getattr(refs, field, None)
        return units.get(ref, "") if isinstance(ref, str) else ""

    num, slash, den = rule.partition("/")
    if not slash:
        return signal_unit(num)
    a, b = signal_unit(num), signal_unit(den)
    if not a and not b:
        return ""
    return "1" if a == b else f"{a or '1'}/{b or '1'}"


# ----------------------------------------------------------------------------- streaming


@dataclass(frozen=True)
class Grid:
    """The rows a run will record: ``t_r = t0 + (r k) h``, ``r = 0 .. n_rows - 1``.

    A streaming pass (``Stream`` of a kind's module) is built from it before the run,
    so that it knows the length of its window (:meth:`window_rows`) ahead of the data.
    """

    t0: float
    h: float
    k: int
    n_rows: int

    def time(self, r: int) -> float:
        """Time of row ``r`` [s], as the record has it."""
        return float(self.t0 + (np.int64(r) * self.k) * self.h)

    def window_rows(self, after: float | None, until: float | None) -> tuple[int, int]:
        """Rows ``first .. stop-1`` that :func:`select` keeps (``first == stop``: none)."""
        def first_true(pred) -> int:
            lo, hi = 0, self.n_rows
            while lo < hi:
                mid = (lo + hi) // 2
                if pred(self.time(mid)):
                    hi = mid
                else:
                    lo = mid + 1
            return lo

        first = 0 if after is None else first_true(lambda t: t >= after - 1e-12)
        stop = self.n_rows if until is None else first_true(lambda t: t > until + 1e-12)
        return first, max(first, stop)


class WindowedStream:
    """Base of the kinds' streaming passes: feeds the rows of ``spec``'s window to
    :meth:`take` (``block`` already cut to the window) and counts them.

    Subclasses implement ``take(block)`` and ``figures(context, decimated)``;
    :meth:`finish` raises the error :func:`window` raises for an empty window.
    """

    def __init__(self, spec: MetricSpec, grid: Grid, context: Context | None = None):
        self.spec = spec
        self.grid = grid
        self.context = context
        self.first, self.stop = grid.window_rows(spec.after, spec.until)
        self.n = 0
        self._row = 0

    def write(self, block: np.ndarray) -> None:
        r0, r1 = self._row, self._row + block.shape[0]
        self._row = r1
        a, b = max(r0, self.first), min(r1, self.stop)
        if a < b:
            part = block[a - r0:b - r0]
            self.take(part)
            self.n += part.shape[0]

    def take(self, block: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def result(self) -> WindowedStream:
        """The sink protocol's result (:mod:`sea_fmu.cosim.record`): the pass itself."""
        return self

    def finish(self, context: Context, decimated: np.ndarray | None = None
               ) -> tuple[dict[str, Any], Any]:
        """Figures and plot data, as the kind's ``compute`` gives them.

        Raises
        ------
        MetricError
            If the window is empty or the data do not allow the metric.
        """
        if self.n == 0:
            raise MetricError(f"no samples in the window [{self.spec.after}, {self.spec.until}] "
                              f"(the run covers {self.grid.time(0):g} to "
                              f"{self.grid.time(self.grid.n_rows - 1):g} s)")
        return self.figures(context, decimated)

    def figures(self, context: Context, decimated):  # pragma: no cover - abstract
        raise NotImplementedError

    def decimated_window(self, decimated: np.ndarray) -> np.ndarray:
        """The rows of a decimated copy of the record inside the window (for plots)."""
        return decimated[select(decimated["time"], self.spec.after, self.spec.until)]


class SequentialLstsq:
    """Least squares ``min |A c - y|`` over rows given a chunk at a time (sequential QR).

    The triangular factor ``R`` and ``Q^T y`` of the rows so far are stacked on each
    new chunk and factorised again; the residual of every stacked problem adds up to
    the residual sum of squares of the whole problem. Memory: ``p x p``.
    """

    def __init__(self, p: int):
        self.p = p
        self.R = np.zeros((0, p))
        self.z = np.zeros(0)
        self.rss = 0.0
        self.n = 0

    def add(self, A: np.ndarray, y: np.ndarray) -> None:
        M = np.vstack([self.R, A])
        v = np.concatenate([self.z, y])
        Q, R = np.linalg.qr(M)
        z = Q.T @ v
        r = v - Q @ z
        self.rss += float(r @ r)
        self.R, self.z = R, z
        self.n += A.shape[0]

    def solve(self) -> np.ndarray:
        """The coefficients (least-norm where ``A`` is rank deficient)."""
        coef, *_ = np.linalg.lstsq(self.R, self.z, rcond=None)
        return coef


class Moments:
    """Count, mean and sum of squared deviations of a stream (Chan et al.'s merge)."""

    def __init__(self) -> None:
        self.n = 0
        self.mean = 0.0
        self.m2 = 0.0

    def add(self, x: np.ndarray) -> None:
        m = x.size
        if m == 0:
            return
        mean = float(np.mean(x))
        m2 = float(np.sum((x - mean) ** 2))
        n = self.n + m
        d = mean - self.mean
        self.mean += d * m / n
        self.m2 += m2 + d * d * self.n * m / n
        self.n = n
