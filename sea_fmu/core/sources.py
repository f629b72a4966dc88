"""Signal sources for the inputs of a co-simulation.

Every source is a function of time evaluated on the communication grid
``t_n = t0 + n h``. Two ways to evaluate one:

* :meth:`Source.values` takes an array of times and returns the signal there
  (vectorised; this is what the master uses, once per run);
* :meth:`Source.sampler` returns a :class:`Sampler` that gives the value at step
  ``n`` of a grid ``(t0, h)`` one step at a time.

Both give the same numbers for the same grid. Deterministic sources are pure
functions of time. :class:`Noise` is white: sample ``n`` of the grid is the
``n``-th draw of ``numpy.random.Generator(PCG64(seed))``, so its values depend on
the sample index, not on the time, and ``values(t)`` must be called with the whole
grid (starting at ``n = 0``) to be reproducible.

Conventions (after Modelica.Blocks.Sources): every source has an ``offset``
(the output before ``start``) and a ``start`` time; frequencies are in Hz and
phases in rad. The module is pure numpy.

Examples
--------
>>> import numpy as np
>>> s = Sum([Step(height=0.01, start=0.1), Sine(amplitude=1e-3, frequency=2.0)])
>>> t = np.arange(5) * 0.05
>>> np.round(s.values(t), 6).tolist()
[0.0, 0.000588, 0.010951, 0.010951, 0.010588]
"""

from __future__ import annotations

import array
import csv
import io
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import ParameterError, SeaFmuError
from .inputfile import read_regular_file
from .params import check_value

__all__ = ["SourceError", "Source", "Sampler", "Constant", "Step", "Ramp", "Sine", "Chirp",
           "Sum", "Table", "Noise", "grid", "read_regular_file", "MAX_TABLE_BYTES",
           "MAX_TABLE_ROWS"]

#: Largest table file :meth:`Table.from_csv` reads [bytes] (it is read whole).
MAX_TABLE_BYTES = 16 << 20
#: Most data rows :meth:`Table.from_csv` accepts.
MAX_TABLE_ROWS = 1_000_000


#: Integer ``kind`` codes of the SignalSource FMU (the order is its interface: append only).
#: ``table`` and ``sum`` are data the native SignalSource has compiled in
#: (:mod:`sea_fmu.fmu.signal_program`), not scalar parameters.
SOURCE_KINDS = ("constant", "step", "ramp", "sine", "chirp", "noise", "table", "sum")
#: Integer ``method`` codes of a chirp.
CHIRP_METHODS = ("linear", "logarithmic")


class SourceError(SeaFmuError, ValueError):
    """A source is given impossible settings (names the field)."""


def _finite(name: str, value, *, minimum: float | None = None, strict: bool = False) -> float:
    """:func:`sea_fmu.core.params.check_value`, raising :class:`SourceError`."""
    try:
        return check_value(name, value, minimum=minimum, strict=strict)
    except ParameterError as exc:
        raise SourceError(str(exc)) from None


def grid(t0: float, h: float, n: int) -> np.ndarray:
    """The communication grid ``t0 + k h`` for ``k = 0 .. n-1`` (no accumulated rounding)."""
    return t0 + np.arange(int(n), dtype=float) * h


class Sampler:
    """Per-step evaluation of a source on the grid ``t0 + n h``.

    Parameters
    ----------
    source : Source
        The source to evaluate.
    t0 : float
        Start of the grid [s].
    h : float
        Grid step [s].
    """

    def __init__(self, source: Source, t0: float, h: float):
        self.source = source
        self.t0 = float(t0)
        self.h = float(h)

    def __call__(self, n: int) -> float:
        """Value at step ``n`` (time ``t0 + n h``)."""
        return float(self.source.values(np.array([self.t0 + n * self.h]))[0])


class Source(ABC):
    """A signal ``y(t)``."""

    @abstractmethod
    def values(self, t: np.ndarray) -> np.ndarray:
        """The signal at the times ``t`` [s] (a new float array of the same shape)."""

    def sampler(self, t0: float, h: float) -> Sampler:
        """Per-step evaluator on the grid ``t0 + n h``; see :class:`Sampler`."""
        return Sampler(self, t0, h)

    def on_grid(self, t0: float, h: float, n: int) -> np.ndarray:
        """The values at the ``n`` grid points ``t0 + k h``, ``k = 0 .. n-1``."""
        return self.values(grid(t0, h, n))


class Constant(Source):
    """``y = value``."""

    def __init__(self, value: float):
        self.value = _finite("value", value)

    def values(self, t):
        return np.full(np.shape(t), self.value, dtype=float)


class Step(Source):
    """``y = offset`` for ``t < start``, ``offset + height`` from ``start`` on."""

    def __init__(self, height: float, offset: float = 0.0, start: float = 0.0):
        self.height = _finite("height", height)
        self.offset = _finite("offset", offset)
        self.start = _finite("start", start)

    def values(self, t):
        t = np.asarray(t, dtype=float)
        return np.where(t >= self.start, self.offset + self.height, self.offset)


class Ramp(Source):
    """Linear rise by ``height`` over ``duration`` from ``start``, then hold."""

    def __init__(self, height: float, duration: float, offset: float = 0.0, start: float = 0.0):
        self.height = _finite("height", height)
        self.duration = _finite("duration", duration, minimum=0.0, strict=True)
        self.offset = _finite("offset", offset)
        self.start = _finite("start", start)

    def values(self, t):
        t = np.asarray(t, dtype=float)
        frac = np.clip((t - self.start) / self.duration, 0.0, 1.0)
        return self.offset + self.height * frac


class Sine(Source):
    """``offset + amplitude sin(2 pi frequency (t - start) + phase)`` from ``start`` on.

    Before ``start`` the output is ``offset``.
    """

    def __init__(self, amplitude: float, frequency: float, phase: float = 0.0,
                 offset: float = 0.0, start: float = 0.0):
        self.amplitude = _finite("amplitude", amplitude)
        self.frequency = _finite("frequency", frequency, minimum=0.0)
        self.phase = _finite("phase", phase)
        self.offset = _finite("offset", offset)
        self.start = _finite("start", start)

    def values(self, t):
        t = np.asarray(t, dtype=float)
        tau = t - self.start
        y = self.offset + self.amplitude * np.sin(2.0 * np.pi * self.frequency * tau + self.phase)
        return np.where(tau >= 0.0, y, self.offset)


class Chirp(Source):
    """A sine sweep from ``f0`` to ``f1`` [Hz] over ``duration`` [s] starting at ``start``.

    ``y = offset + amplitude sin(theta(tau) + phase)``, ``tau = t - start``, with the
    instantaneous frequency ``f(tau) = dtheta/dtau / (2 pi)``

    * linear: ``f(tau) = f0 + (f1 - f0) tau / T``;
    * logarithmic: ``f(tau) = f0 (f1/f0)^(tau/T)`` (needs ``f0, f1 > 0``).

    Outside ``[start, start + duration]`` the output is ``offset`` (the sweep does
    not continue; a record that runs on after the sweep lets the response settle).
    """

    def __init__(self, amplitude: float, f0: float, f1: float, duration: float,
                 method: str = "linear", phase: float = 0.0, offset: float = 0.0,
                 start: float = 0.0):
        self.amplitude = _finite("amplitude", amplitude)
        self.f0 = _finite("f0", f0, minimum=0.0)
        self.f1 = _finite("f1", f1, minimum=0.0)
        self.duration = _finite("duration", duration, minimum=0.0, strict=True)
        self.phase = _finite("phase", phase)
        self.offset = _finite("offset", offset)
        self.start = _finite("start", start)
        if method not in CHIRP_METHODS:
            raise SourceError(f"method: must be 'linear' or 'logarithmic', got {method!r}")
        self.method = method
        if method == "logarithmic":
            if self.f0 <= 0.0:
                raise SourceError(f"f0: must be > 0 for a logarithmic chirp, got {self.f0:g}")
            if self.f1 <= 0.0:
                raise SourceError(f"f1: must be > 0 for a logarithmic chirp, got {self.f1:g}")

    def frequency(self, t: np.ndarray) -> np.ndarray:
        """Instantaneous frequency [Hz] at ``t`` (``nan`` outside the sweep)."""
        tau = (np.asarray(t, dtype=float) - self.start) / self.duration
        inside = (tau >= 0.0) & (tau <= 1.0)
        if self.method == "linear":
            f = self.f0 + (self.f1 - self.f0) * tau
        else:
            f = self.f0 * (self.f1 / self.f0) ** tau
        return np.where(inside, f, np.nan)

    def values(self, t):
        t = np.asarray(t, dtype=float)
        tau = t - self.start
        T = self.duration
        if self.method == "linear":
            theta = 2.0 * np.pi * (self.f0 * tau + 0.5 * (self.f1 - self.f0) * tau * tau / T)
        else:
            ratio = self.f1 / self.f0
            if abs(ratio - 1.0) < 1e-12:
                theta = 2.0 * np.pi * self.f0 * tau
            else:
                k = math.log(ratio)
                theta = 2.0 * np.pi * self.f0 * T / k * np.expm1(k * tau / T)
        y = self.offset + self.amplitude * np.sin(theta + self.phase)
        return np.where((tau >= 0.0) & (tau <= T), y, self.offset)


class Sum(Source):
    """The sum of other sources (``offset`` added once)."""

    def __init__(self, terms: Sequence[Source], offset: float = 0.0):
        terms = list(terms)
        if not terms:
            raise SourceError("terms: a sum needs at least one term")
        for i, term in enumerate(terms):
            if not isinstance(term, Source):
                raise SourceError(f"terms.{i}: expected a Source, got {type(term).__name__}")
        self.terms = terms
        self.offset = _finite("offset", offset)

    def values(self, t):
        out = np.full(np.shape(t), self.offset, dtype=float)
        for term in self.terms:
            out = out + term.values(t)
        return out

    def sampler(self, t0, h):
        return _SumSampler(self, t0, h)


class _SumSampler(Sampler):
    def __init__(self, source: Sum, t0: float, h: float):
        super().__init__(source, t0, h)
        self._parts = [term.sampler(t0, h) for term in source.terms]

    def __call__(self, n):
        out = np.array([self.source.offset])
        for part in self._parts:
            out = out + part(n)
        return float(out[0])


def _read_table_text(path: Path) -> str:
    """The text of a table file (regular, UTF-8, at most MAX_TABLE_BYTES)."""
    try:
        return read_regular_file(path, MAX_TABLE_BYTES).decode("utf-8-sig")
    except OSError as exc:
        raise SourceError(f"file: cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise SourceError(f"file: {path} is not UTF-8 text ({exc.reason} at byte "
                          f"{exc.start})") from None


def _isnum(cell: str) -> bool:
    try:
        float(cell)
        return True
    except ValueError:
        return False


def _csv_columns(first: list[str], header: list[str] | None, time_column: str | int,
                 value_column: str | int, path: Path) -> list[int]:
    """Indices of the time and value columns, by header name or index."""
    cols = []
    for field, col in (("time_column", time_column), ("value_column", value_column)):
        if isinstance(col, str):
            if header is None or col not in header:
                known = ", ".join(header) if header else "none (no header line)"
                raise SourceError(f"{field}: no column {col!r} in {path}; columns: "
                                  f"{known}")
            cols.append(header.index(col))
        else:
            width = len(header) if header is not None else len(first)
            if not 0 <= int(col) < width:
                raise SourceError(f"{field}: column index {col} out of range "
                                  f"(0..{width - 1})")
            cols.append(int(col))
    return cols


def _csv_pair(row: list[str], cols: list[int], line: int, path: Path) -> tuple[float, float]:
    """The (finite) time and value of a data row."""
    pair = []
    for c in cols:
        try:
            x = float(row[c])
        except (IndexError, ValueError):
            raise SourceError(f"file: {path} line {line}: column {c} is not a "
                              f"number") from None
        if not math.isfinite(x):
            raise SourceError(f"file: {path} line {line}: column {c} is not "
                              f"finite ({row[c].strip()})")
        pair.append(x)
    return pair[0], pair[1]


class Table(Source):
    """Linear interpolation in a table ``(time, value)``; holds the end values outside.

    Parameters
    ----------
    time : array_like
        Strictly increasing times [s].
    value : array_like
        Values at those times.
    offset : float
        Added to the table [unit of the value].
    scale : float
        Multiplies the table before ``offset`` is added [1].
    """

    def __init__(self, time, value, offset: float = 0.0, scale: float = 1.0):
        time = np.asarray(time, dtype=float).ravel()
        value = np.asarray(value, dtype=float).ravel()
        if time.size == 0 or time.size != value.size:
            raise SourceError(f"table: needs equally many times and values, at least one; "
                              f"got {time.size} and {value.size}")
        if not (np.all(np.isfinite(time)) and np.all(np.isfinite(value))):
            bad = int(np.nonzero(~(np.isfinite(time) & np.isfinite(value)))[0][0])
            raise SourceError(f"table: row {bad} is not finite")
        if time.size > 1 and not np.all(np.diff(time) > 0):
            bad = int(np.nonzero(np.diff(time) <= 0)[0][0]) + 1
            raise SourceError(f"table: time must be strictly increasing (row {bad})")
        self.time = time
        self.value = value
        self.offset = _finite("offset", offset)
        self.scale = _finite("scale", scale)

    @classmethod
    def from_csv(cls, path: str | Path, time_column: str | int = 0, value_column: str | int = 1,
                 offset: float = 0.0, scale: float = 1.0) -> Table:
        """Read a table from a CSV file.

        The first line may be a header (it is one if any of its cells is not a
        number); columns are chosen by header name or by 0-based index. Lines
        starting with ``#`` are comments. The file must be a regular UTF-8 file of
        at most :data:`MAX_TABLE_BYTES` bytes and :data:`MAX_TABLE_ROWS` data rows;
        errors name the line of the file (comments counted).

        Raises
        ------
        SourceError
            If the file cannot be read, is not a regular file or too large, a
            column is missing, a cell is not a finite number or the times do not
            increase.
        """
        path = Path(path)
        text = _read_table_text(path)
        # one pass, each row parsed as it is read (no list of string rows is kept)
        times, values = array.array("d"), array.array("d")
        header: list[str] | None = None
        cols: list[int] | None = None
        reader = csv.reader(io.StringIO(text, newline=""))
        end = 0  # line of the file where the previous record ended
        try:
            for row in reader:
                line, end = end + 1, reader.line_num
                if not row or row[0].lstrip().startswith("#"):
                    continue
                if cols is None and header is None and not all(_isnum(c) for c in row):
                    header = [c.strip() for c in row]
                    continue
                if cols is None:
                    cols = _csv_columns(row, header, time_column, value_column, path)
                if len(times) >= MAX_TABLE_ROWS:
                    raise SourceError(f"file: {path} has more than MAX_TABLE_ROWS = "
                                      f"{MAX_TABLE_ROWS} rows")
                t, y = _csv_pair(row, cols, line, path)
                if times and not t > times[-1]:
                    raise SourceError(f"file: {path} line {line}: time must be strictly "
                                      f"increasing; {t:g} follows {times[-1]:g}")
                times.append(t)
                values.append(y)
        except csv.Error as exc:
            raise SourceError(f"file: {path} line {reader.line_num}: {exc}") from None
        if not times:
            raise SourceError(f"file: {path} has {'a header line but ' if header else ''}"
                              f"no data")
        data = np.array([np.frombuffer(times), np.frombuffer(values)]).T
        return cls(data[:, 0], data[:, 1], offset=offset, scale=scale)

    def values(self, t):
        t = np.asarray(t, dtype=float)
        return self.offset + self.scale * np.interp(t, self.time, self.value)


class Noise(Source):
    """White Gaussian noise, one draw per grid sample, reproducible from ``seed``.

    Give exactly one of ``variance`` or ``std``. ``offset`` is the mean.

    Parameters
    ----------
    variance : float, optional
        Variance of each sample [unit^2].
    std : float, optional
        Standard deviation of each sample [unit].
    seed : int
        Seed of ``numpy.random.Generator(PCG64(seed))``, >= 0.
    offset : float
        Mean [unit].
    """

    def __init__(self, variance: float | None = None, std: float | None = None, seed: int = 0,
                 offset: float = 0.0):
        if (variance is None) == (std is None):
            raise SourceError("variance: give exactly one of variance or std")
        if variance is not None:
            self.std = math.sqrt(_finite("variance", variance, minimum=0.0))
        else:
            self.std = _finite("std", std, minimum=0.0)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise SourceError(f"seed: expected a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.offset = _finite("offset", offset)

    @property
    def variance(self) -> float:
        return self.std * self.std

    def generator(self) -> np.random.Generator:
        """A fresh generator at the start of the sequence."""
        return np.random.Generator(np.random.PCG64(self.seed))

    def values(self, t):
        """``len(t)`` successive draws (sample ``k`` for ``t[k]``; ``t`` is the whole grid)."""
        shape = np.shape(t)
        draws = self.generator().standard_normal(int(np.prod(shape)))
        return (self.offset + self.std * draws).reshape(shape)

    def sampler(self, t0, h):
        return _NoiseSampler(self, t0, h)


class _NoiseSampler(Sampler):
    """Draws sample ``n`` after samples ``0 .. n-1``; steps must be asked for in order."""

    def __init__(self, source: Noise, t0: float, h: float):
        super().__init__(source, t0, h)
        self._rng = source.generator()
        self._next = 0
        self._last = math.nan

    def __call__(self, n):
        if n == self._next - 1:
            return self._last
        if n != self._next:
            raise SourceError(f"noise: samples must be taken in order; asked for {n} "
                              f"after {self._next - 1}")
        self._next += 1
        self._last = float(self.source.offset
                           + self.source.std * self._rng.standard_normal(1)[0])
        return self._last
