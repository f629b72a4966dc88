"""Streamed recording: a run's rows go to writers in chunks of fixed size.

The master (:meth:`Master.run <sea_fmu.cosim.master.Master.run>`) and the compiled
loop (:func:`~sea_fmu.cosim.compiled.run_compiled`) record into a buffer of
:data:`CHUNK_ROWS` rows and hand each full buffer, as a structured array (``time``
first, then ``"<instance>.<variable>"``), to a *sink*: any object with

* ``write(block)``: take the rows of one chunk (the array is reused: copy what is kept);
* ``result()``: what the run returns once the last chunk is written.

so a run's memory does not grow with its length, whatever the sinks keep. Sinks here:

* :class:`ArraySink`: the whole record in one array (what ``run()`` returns by default);
* :class:`CsvSink`: the CSV text of :func:`sea_fmu.cosim.runner.write_csv`, chunk by chunk;
* :class:`ParquetSink`: a Parquet file (pyarrow), in row groups;
* :class:`NpySink`: a ``.npy`` file, read back as a read-only :class:`numpy.memmap`;
* :class:`DecimatedSink`: every ``d``-th row, at most ``max_rows`` rows, for plots;
* :class:`Tee`: several sinks at once.

The sources of a run are read in chunks too (:func:`source_chunk`), from the plan's
sampled arrays or from a :class:`GridSignal`, which samples a source on a part of the
grid at a time with the values :func:`sea_fmu.core.sources.grid` sampling gives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from sea_fmu.core.sources import Noise, Source, Sum

__all__ = ["CHUNK_ROWS", "SOURCE_CHUNK", "Sink", "ArraySink", "CsvSink", "ParquetSink",
           "NpySink",
           "DecimatedSink", "Tee", "NullSink", "GridSignal", "lazy_sources", "source_chunk",
           "first_value", "record_dtype", "row_times", "csv_header", "csv_text"]

#: Rows of the recording buffer handed to the sinks at a time (``CHUNK_ROWS x columns``
#: doubles: 256 KiB for 8 columns).
CHUNK_ROWS = 1 << 12
#: Steps of source values read at a time.
SOURCE_CHUNK = 1 << 12


class Sink(Protocol):
    """What receives a run's record (see the module notes)."""

    def write(self, block: np.ndarray) -> None: ...

    def result(self) -> Any: ...


def record_dtype(columns: Sequence[tuple[str, str]]) -> np.dtype:
    """The record's structured dtype: ``time``, then ``"inst.var"`` (all float64)."""
    return np.dtype([("time", "f8")] + [(f"{i}.{v}", "f8") for i, v in columns])


def row_times(t0: float, h: float, k: int, first: int, stop: int) -> np.ndarray:
    """Times of the rows ``first .. stop-1``: ``t0 + (r k) h`` (as the whole record's)."""
    return t0 + (np.arange(first, stop) * k) * h


# ----------------------------------------------------------------------------- sinks


class ArraySink:
    """The whole record in one structured array of ``n_rows`` rows."""

    def __init__(self, dtype: np.dtype, n_rows: int):
        self.data = np.empty(n_rows, dtype=dtype)
        self.n = 0

    def write(self, block: np.ndarray) -> None:
        self.data[self.n:self.n + block.shape[0]] = block
        self.n += block.shape[0]

    def result(self) -> np.ndarray:
        return self.data if self.n == self.data.shape[0] else self.data[:self.n]


class NullSink:
    """Keeps nothing (for measuring a run without its record)."""

    def __init__(self) -> None:
        self.n = 0

    def write(self, block: np.ndarray) -> None:
        self.n += block.shape[0]

    def result(self) -> None:
        return None


def csv_header(names: Sequence[str]) -> str:
    """The CSV's first line."""
    return ",".join(names) + "\n"


def csv_text(block: np.ndarray) -> str:
    """The CSV lines of a structured block: every number, time included, as its ``repr``.

    Python's ``repr`` of a float is the shortest text that reads back to the same
    double, so the CSV's time column parses to exactly the times the run used (and
    the Parquet file holds): a grid that ``validate`` accepts keeps its distinct
    times however fine (rounding to 12 decimals merged them below 1e-12 s), and
    the text is shorter than 17 significant digits and cheaper to make (measured
    on 1e6 rows of time and seven columns, on a shared 2-core machine: 17.2 s and
    146 MB, against 18.2 s and 145 MB rounded to 12 decimals and 20.4 s and 154 MB
    with 17 significant digits).
    """
    names = block.dtype.names
    cols = [block[n].tolist() for n in names]
    return "".join(",".join(map(repr, row)) + "\n" for row in zip(*cols, strict=True))


class CsvSink:
    """The record as CSV text, appended to ``path`` chunk by chunk.

    The file is opened at construction (the header written) and closed by
    :meth:`result` or :meth:`close`. Its bytes are those of
    :func:`sea_fmu.cosim.runner.write_csv` for the whole record.
    """

    def __init__(self, path: str | Path, names: Sequence[str]):
        self.path = Path(path)
        self._fh = open(self.path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
        self._fh.write(csv_header(names))
        self.n = 0

    def write(self, block: np.ndarray) -> None:
        self._fh.write(csv_text(block))
        self.n += block.shape[0]

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def result(self) -> Path:
        self.close()
        return self.path


class ParquetSink:
    """The record as a Parquet file (pyarrow), ``time`` first, float64 columns named as the
    CSV's; rows are buffered into row groups of ``group_rows`` (4 MiB for 8 columns)."""

    def __init__(self, path: str | Path, dtype: np.dtype, group_rows: int = 1 << 16):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.path = Path(path)
        self._pa = pa
        self._schema = pa.schema([(n, pa.float64()) for n in dtype.names])
        self._writer = pq.ParquetWriter(self.path, self._schema)
        self._buf = np.empty(int(group_rows), dtype=dtype)
        self._k = 0
        self.n = 0

    def write(self, block: np.ndarray) -> None:
        i = 0
        while i < block.shape[0]:
            m = min(block.shape[0] - i, self._buf.shape[0] - self._k)
            self._buf[self._k:self._k + m] = block[i:i + m]
            self._k += m
            i += m
            if self._k == self._buf.shape[0]:
                self._flush()
        self.n += block.shape[0]

    def _flush(self) -> None:
        if self._k:
            part = self._buf[:self._k]
            self._writer.write_table(self._pa.Table.from_arrays(
                [self._pa.array(np.ascontiguousarray(part[n])) for n in part.dtype.names],
                schema=self._schema))
            self._k = 0

    def close(self) -> None:
        if self._writer is not None:
            self._flush()
            self._writer.close()
            self._writer = None

    def result(self) -> Path:
        self.close()
        return self.path


class NpySink:
    """The record in a ``.npy`` file; :meth:`result` maps it read-only (:func:`numpy.load`
    with ``mmap_mode="r"``).

    Rows are appended with plain file writes (no writable mapping), so the pages of
    the record are in the page cache, not in the process, until they are read.
    """

    def __init__(self, path: str | Path, dtype: np.dtype, n_rows: int):
        self.path = Path(path)
        self.n_rows = int(n_rows)
        self._fh = open(self.path, "wb")  # noqa: SIM115
        np.lib.format.write_array_header_1_0(
            self._fh, {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)),
                       "fortran_order": False, "shape": (self.n_rows,)})
        self.n = 0

    def write(self, block: np.ndarray) -> None:
        self._fh.write(np.ascontiguousarray(block).tobytes())
        self.n += block.shape[0]

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def result(self) -> np.ndarray:
        self.close()
        if self.n != self.n_rows:
            raise ValueError(f"{self.path}: {self.n} rows written, {self.n_rows} announced")
        return np.load(self.path, mmap_mode="r")


class DecimatedSink:
    """Every ``every``-th row of the record (row 0 first) and its last row.

    Parameters
    ----------
    dtype : numpy.dtype
        The record's dtype.
    n_rows : int
        Rows of the whole record.
    max_rows : int
        At most this many rows are kept (plus the last): ``every = ceil(n_rows / max_rows)``.
    """

    def __init__(self, dtype: np.dtype, n_rows: int, max_rows: int):
        self.every = max(1, math.ceil(n_rows / max(1, int(max_rows))))
        kept = (n_rows + self.every - 1) // self.every
        last = (n_rows - 1) % self.every != 0
        self.data = np.empty(kept + (1 if last else 0), dtype=dtype)
        self.n_rows = n_rows
        self._seen = 0
        self._kept = 0

    def write(self, block: np.ndarray) -> None:
        m = block.shape[0]
        first = (-self._seen) % self.every
        take = block[first::self.every]
        self.data[self._kept:self._kept + take.shape[0]] = take
        self._kept += take.shape[0]
        self._seen += m
        if self._seen == self.n_rows and self._kept < self.data.shape[0]:
            self.data[self._kept] = block[-1]
            self._kept += 1

    def result(self) -> np.ndarray:
        return self.data[:self._kept]


class Tee:
    """Hands every block to each of ``sinks``; :meth:`result` is the first sink's."""

    def __init__(self, sinks: Sequence[Any]):
        self.sinks = list(sinks)

    def write(self, block: np.ndarray) -> None:
        for s in self.sinks:
            s.write(block)

    def result(self) -> Any:
        results = [s.result() for s in self.sinks]
        return results[0] if results else None


# ----------------------------------------------------------------------------- sources


class GridSignal:
    """A source on the grid ``t0 + n h``, ``n = 0..n_steps``, sampled a chunk at a time.

    :meth:`chunk` gives the values that sampling the whole grid at once
    (:meth:`Source.on_grid <sea_fmu.core.sources.Source.on_grid>`) gives at the same
    steps: ``t0 + n h`` from the integer ``n``, and for noise the draws of one generator
    taken in order (chunks must then be asked for in increasing order, without gaps).
    """

    def __init__(self, ref: tuple[str, str], source: Source, t0: float, h: float,
                 n_steps: int):
        self.ref = ref
        self.source = source
        self.t0, self.h, self.n_steps = float(t0), float(h), int(n_steps)
        self._noise = _has_noise(source)
        self._rng = None
        self._next = 0

    def __len__(self) -> int:
        return self.n_steps + 1

    def chunk(self, first: int, stop: int) -> np.ndarray:
        """Values at steps ``first .. stop-1`` (a new array).

        Raises
        ------
        SimulationError
            If a value is not finite (naming the input and the time), as the plan does.
        """
        t = self.t0 + np.arange(first, stop, dtype=float) * self.h
        if self._noise:
            if first == 0:
                self._rng, self._next = self._fresh(), 0
            if first != self._next:
                raise ValueError(f"noise source {self.ref}: chunks must be read in order "
                                 f"(asked for {first}, next is {self._next})")
            vals = _values_with(self.source, t, self._rng)
            self._next = stop
        else:
            vals = self.source.values(t)
        vals = np.ascontiguousarray(vals, dtype=np.float64)
        if not np.all(np.isfinite(vals)):
            from sea_fmu.cosim.plan import SimulationError  # plan may import this module

            bad = int(np.nonzero(~np.isfinite(vals))[0][0])
            raise SimulationError("the source is not finite", self.ref[0], self.ref[1],
                                  float(t[bad]))
        return vals

    def check(self) -> None:
        """Sample the whole grid once, a chunk at a time, and raise where it is not finite."""
        for a in range(0, self.n_steps + 1, SOURCE_CHUNK):
            self.chunk(a, min(a + SOURCE_CHUNK, self.n_steps + 1))

    def _fresh(self):
        return {id(s): s.generator() for s in _noises(self.source)}


def _noises(src: Source) -> list[Noise]:
    if isinstance(src, Noise):
        return [src]
    if isinstance(src, Sum):
        return [n for term in src.terms for n in _noises(term)]
    return []


def _has_noise(src: Source) -> bool:
    return bool(_noises(src))


def _values_with(src: Source, t: np.ndarray, rngs: dict[int, Any]) -> np.ndarray:
    """``src.values(t)`` with each noise drawing from its running generator."""
    if isinstance(src, Noise):
        draws = rngs[id(src)].standard_normal(t.size)
        return src.offset + src.std * draws
    if isinstance(src, Sum):
        out = np.full(np.shape(t), src.offset, dtype=float)
        for term in src.terms:
            out = out + _values_with(term, t, rngs)
        return out
    return src.values(t)


def lazy_sources(sources, t0: float, h: float, n_steps: int) -> dict[tuple[str, str], GridSignal]:
    """``(instance, input) -> GridSignal`` for a run's ``Source`` objects (nothing sampled)."""
    return {tuple(ref): GridSignal(tuple(ref), src, t0, h, n_steps)
            for ref, src in sources.items()}


def source_chunk(values, first: int, stop: int) -> np.ndarray:
    """Values of a plan's source at steps ``first .. stop-1``: a view of a sampled array,
    or :meth:`GridSignal.chunk`."""
    if isinstance(values, GridSignal):
        return values.chunk(first, stop)
    return values[first:stop]


def first_value(values) -> float:
    """The source's value at ``t0``."""
    if isinstance(values, GridSignal):
        return float(GridSignal(values.ref, values.source, values.t0, values.h,
                                values.n_steps).chunk(0, 1)[0])
    return float(values[0])
