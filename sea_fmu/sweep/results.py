"""The rows of a sweep: the journal they are kept in as they finish, and the final table.

Journal
-------
``rows.jsonl`` in the output folder: a header line (the sweep's fingerprint), then
one JSON line per finished (sample, variant) run, written whole with one
``write`` as the run comes back, and ``fsync``-ed at least every
:data:`FSYNC_INTERVAL` seconds and when the sweep ends. A killed sweep loses only
the runs in flight (the lines written are in the operating system's hands); a
power cut loses at most the last ``FSYNC_INTERVAL`` seconds of rows. Numbers are
written as the shortest text that reads back to the same float (``NaN``/``Infinity``
as JSON's extensions), so a row read back is the row computed.

A journal is evidence, not trust: ``--resume`` reads it as input. The file must be
a regular file of at most ``MAX_JOURNAL_BYTES`` (:mod:`sea_fmu.cosim.limits`; read
through :func:`sea_fmu.core.sources.read_regular_file`, so a FIFO or a link to
``/dev/zero`` is refused, not waited on), each line at most
:data:`MAX_LINE_BYTES`. The header must be this sweep's: its fingerprint, and the
parts it was made of (:func:`sea_fmu.sweep.spec.components`), so that a refusal
says what changed (the scenario, a file it names, ``--native``, ...). Every row
must be one this sweep could have written (:func:`row_problem`): a sample of the
sweep with that sample's very values and seeds, one of its variants, the fields
and types of a row, each (sample, variant) once. The last line, if it cannot be
read (cut short by a kill, or zeros after a power cut), is dropped, and its run
made again; any other line that is not such a row is refused, naming the file and
the line, and nothing is run. A sweep holds its journal locked (``flock``) while it
writes: a second sweep on the same folder is refused.

Table
-----
One row per (sample, variant), sorted by sample and then by the variant's order
in the scenario, whatever order the runs finished in: ``sample``, ``variant``,
the swept parameters, the noise seeds, every metric figure (``metric.figure``),
``status`` and ``error``. Written as ``sweep.csv`` (numbers as ``repr``, an empty
cell for a figure a run does not have) and ``sweep.parquet`` (pyarrow), each
into a temporary file beside it and moved into place with :func:`os.replace`.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import json
import math
import os
import stat
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.sources import read_regular_file
from sea_fmu.cosim.limits import MAX_JOURNAL_BYTES

__all__ = ["JournalError", "Journal", "Table", "build_table", "write_atomic", "JOURNAL",
           "FSYNC_INTERVAL", "MAX_LINE_BYTES", "MAX_ERROR_CHARS", "ROW_FIELDS", "row_problem",
           "changes", "release_inherited", "pass_rates", "sensitivities", "significance_level",
           "variance_shares", "share_bins", "share_level"]

#: The journal's file name in the output folder.
JOURNAL = "rows.jsonl"
#: Longest time [s] between two fsyncs of the journal while rows arrive.
FSYNC_INTERVAL = 0.2
#: Longest journal line [bytes]: a row is about 1 KB (the robustness sweep's four
#: metrics); the bound keeps what one line can parse into small.
MAX_LINE_BYTES = 1 << 20
#: Longest error message kept in a row [characters] (an FMU's log can be long).
MAX_ERROR_CHARS = 4000
#: The fields of a row, and the types of their values.
ROW_FIELDS = {"sample": (int,), "variant": (str,), "status": (str,), "error": (str,),
              "parameters": (dict,), "seeds": (dict,), "metrics": (dict,), "engine": (str,),
              "seconds": (int, float), "worker": (str,)}
_MAGIC = "sea-fmu sweep journal"


class JournalError(SeaFmuError, ValueError):
    """The journal cannot be used: another sweep's, damaged, or there without ``--resume``."""


def _dumps(row: dict[str, Any]) -> str:
    return json.dumps(row, allow_nan=True, separators=(",", ":"), ensure_ascii=False)


def _same(a: Any, b: Any) -> bool:
    """Equal values of the same type (``True`` is not ``1``, ``1`` is not ``1.0``)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float) and a != a:
        return b != b
    return a == b


def _field_types(row: dict[str, Any]) -> str | None:
    for key, types in ROW_FIELDS.items():
        v = row[key]
        if isinstance(v, bool) or not isinstance(v, types):
            return f"{key}: expected {' or '.join(t.__name__ for t in types)}, got {v!r:.80}"
    return None


def row_problem(row: Any, sweep) -> str | None:
    """Why ``row`` (a parsed journal line) is not a row ``sweep`` could have written.

    A row names a sample of the sweep (``0 <= sample < n_samples``) and one of its
    variants; its ``parameters`` and ``seeds`` are that sample's, value for value and
    type for type; it has exactly the fields of :data:`ROW_FIELDS` with their types,
    a known status, metric figures named ``metric.figure`` after the scenario's
    metrics with numbers for values, and a finite, non-negative ``seconds``.
    """
    from sea_fmu.sweep.adapter import STATUSES

    if not isinstance(row, dict):
        return f"expected a row (a JSON object), got {type(row).__name__}"
    if set(row) != set(ROW_FIELDS):
        missing, extra = sorted(set(ROW_FIELDS) - set(row)), sorted(set(row) - set(ROW_FIELDS))
        return "not a row of a sweep: " + "; ".join(
            ([f"missing {', '.join(missing)}"] if missing else [])
            + ([f"unknown {', '.join(map(repr, extra))}"] if extra else []))
    typed = _field_types(row)
    if typed is not None:
        return typed
    i, variant = row["sample"], row["variant"]
    if not 0 <= i < sweep.n_samples:
        return f"sample {i} is not a sample of this sweep (it has 0 to {sweep.n_samples - 1})"
    if variant not in sweep.variants:
        return (f"variant {variant!r:.80} is not a variant of this sweep (its variants: "
                f"{', '.join(sweep.variants)})")
    if row["status"] not in STATUSES:
        return f"status {row['status']!r:.80} is none of {', '.join(STATUSES)}"
    for key, want in (("parameters", sweep.samples[i]), ("seeds", sweep.seeds(i))):
        got = row[key]
        if set(got) != set(want):
            return (f"{key}: {', '.join(sorted(map(str, got))) or 'none'}; sample {i} of this "
                    f"sweep sets {', '.join(want) or 'none'}")
        for k, v in want.items():
            if not _same(got[k], v):
                return f"{key}: sample {i}'s {k} is {v!r} in this sweep, {got[k]!r:.80} here"
    heads = set(sweep.prepared.scenario.metric_names())
    for k, v in row["metrics"].items():
        if k.partition(".")[0] not in heads or not k.partition(".")[2]:
            return f"metrics: {k!r:.80} is no figure of this scenario's metrics"
        if isinstance(v, bool) or not isinstance(v, int | float):
            return f"metrics: {k}: expected a number, got {v!r:.80}"
    if not (math.isfinite(row["seconds"]) and row["seconds"] >= 0):
        return f"seconds: expected a finite time >= 0, got {row['seconds']!r}"
    return None


#: What each part of :func:`sea_fmu.sweep.spec.components` is, for :func:`changes`.
_PARTS = {"scenario": "the scenario (outside its sweep: section)",
          "section": "the sweep: section", "samples": "the samples (--samples)",
          "native": "--native", "stop_time": "--stop-time", "version": "the sea-fmu version"}


def changes(old: Any, new: dict[str, Any]) -> list[str]:
    """What differs between the parts a journal was made of and this sweep's."""
    if not isinstance(old, dict):
        return []
    out = []
    for key, what in _PARTS.items():
        if old.get(key) != new.get(key):
            shown = key not in ("scenario", "section")
            out.append(f"{what} changed" + (f" (the journal's: {old.get(key)!r:.60}, now: "
                                            f"{new.get(key)!r})" if shown else ""))
    was = old.get("files") if isinstance(old.get("files"), dict) else {}
    now = new.get("files", {})
    for label in sorted(set(was) | set(now)):
        a, b = was.get(label), now.get(label)
        a_sha = a.get("sha256") if isinstance(a, dict) else None
        b_sha = b.get("sha256") if b else None
        if a_sha == b_sha:
            continue
        if b is None:
            out.append(f"{label} no longer names a file (it named {a!r:.120})")
        elif a is None:
            out.append(f"{label} names {b['path']}, which the journal's sweep did not read")
        else:
            out.append(f"{label}: {b['path']} changed (SHA-256 {str(a_sha)[:12]} in the journal, "
                       f"{b_sha[:12]} now)")
    return out


class Journal:
    """The append-only file of finished rows (see the module docstring).

    Parameters
    ----------
    path : Path
        ``<out>/rows.jsonl``.
    fingerprint : str
        The sweep's fingerprint; a journal of another sweep is refused.
    resume : bool
        Continue an existing journal (else an existing one is refused).
    sweep : Sweep, optional
        The sweep: each row read is checked against it (:func:`row_problem`) and the
        header keeps its parts (``sweep.inputs_record``); without it rows are taken
        as they are (tests of the file format only).

    Raises
    ------
    JournalError
        See the class.
    """

    def __init__(self, path: Path, fingerprint: str, resume: bool = False, sweep=None):
        self.path = Path(path)
        self.sweep = sweep
        self.rows: dict[tuple[int, str], dict[str, Any]] = {}
        self._last_sync = time.monotonic()
        self._fd = -1
        if os.path.lexists(self.path):
            if not resume:
                raise JournalError(f"{self.path} holds the rows of a sweep: --resume continues "
                                   f"it (only the missing runs are made); remove it, or choose "
                                   f"another --out, to start again")
            good, size = self._read(fingerprint)
            try:
                self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_NONBLOCK
                                   | getattr(os, "O_CLOEXEC", 0))
                if not stat.S_ISREG(os.fstat(self._fd).st_mode):
                    raise OSError(errno.EINVAL, "not a regular file")
                self._lock()
                if os.fstat(self._fd).st_size != size:
                    raise OSError(errno.EAGAIN, "it changed while it was read (another sweep "
                                                "writing it?)")
                if good < size:  # a last line cut short by a kill
                    os.ftruncate(self._fd, good)
            except OSError as exc:
                self.close()
                raise JournalError(f"{self.path}: cannot continue it: "
                                   f"{exc.strerror or exc}") from None
            self._size = good
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_EXCL
                               | getattr(os, "O_CLOEXEC", 0), 0o644)
            try:
                self._lock()
            except OSError as exc:
                self.close()
                raise JournalError(f"{self.path}: cannot write it: {exc.strerror or exc}"
                                   ) from None
            header = {"journal": _MAGIC, "fingerprint": fingerprint}
            if sweep is not None:
                header["inputs"] = sweep.inputs_record
            line = (_dumps(header) + "\n").encode()
            os.write(self._fd, line)
            os.fsync(self._fd)
            _fsync_dir(self.path.parent)
            self._size = len(line)

    def _lock(self) -> None:
        """Hold the journal for this sweep alone (``flock``; released when it is closed):
        two sweeps appending to one journal would write each run twice."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OSError(errno.EAGAIN, "another sweep is writing it now") from None
        _HELD.add(self._fd)

    def _refuse(self, lineno: int, why: str) -> JournalError:
        return JournalError(f"{self.path}:{lineno}: {why}; the journal is not this sweep's "
                            f"(remove it, or choose another --out, to start again)")

    def _read(self, fingerprint: str) -> tuple[int, int]:
        """Read and check the rows; return the length of the file's whole, valid lines and
        the length of what was read."""
        try:
            data = read_regular_file(self.path, MAX_JOURNAL_BYTES)
        except OSError as exc:
            why = exc.strerror or str(exc)
            if exc.errno == errno.EFBIG:
                why = f"larger than MAX_JOURNAL_BYTES = {MAX_JOURNAL_BYTES} bytes"
            raise JournalError(f"{self.path}: cannot read the journal: {why}") from None
        pos, lineno = 0, 0
        while pos < len(data):
            end = data.find(b"\n", pos)
            if end < 0:
                break  # a last line without its newline, cut short by a kill: dropped
            last = end + 1 == len(data)
            lineno += 1
            doc, why = _parse(data[pos:end])
            if why is not None:
                if last and lineno > 1:
                    break  # the last line, cut short by a kill (or zeros): dropped, run again
                raise self._refuse(lineno, why)
            if lineno == 1:
                self._header(doc, fingerprint)
            else:
                problem = row_problem(doc, self.sweep) if self.sweep is not None else (
                    None if isinstance(doc, dict) and "sample" in doc and "variant" in doc
                    else "not a row of a sweep")
                if problem is not None:
                    raise self._refuse(lineno, problem)
                key = (doc["sample"], doc["variant"])
                if key in self.rows:
                    raise self._refuse(lineno, f"a second row of sample {key[0]} in variant "
                                               f"{key[1]}")
                self.rows[key] = doc
            pos = end + 1
        if lineno == 0:
            raise JournalError(f"{self.path}: empty; remove it to start again")
        return pos, len(data)

    def _header(self, doc: Any, fingerprint: str) -> None:
        if not isinstance(doc, dict) or doc.get("journal") != _MAGIC:
            raise JournalError(f"{self.path}:1: not a sea-fmu sweep journal")
        if doc.get("fingerprint") == fingerprint:
            return
        what = changes(doc.get("inputs"), self.sweep.inputs_record) \
            if self.sweep is not None else []
        raise JournalError(
            f"{self.path}: made by another sweep: "
            + ("; ".join(what) if what else "the scenario, its sweep: section, a file it "
               "names, --native, --stop-time, --samples or the sea-fmu version differ")
            + "; --resume continues only the same sweep: remove it or choose another --out")

    def append(self, row: dict[str, Any]) -> None:
        """Write ``row`` (one line, one ``write``); fsync if the last was long ago.

        An error longer than :data:`MAX_ERROR_CHARS` is shortened; a row whose line
        would exceed :data:`MAX_LINE_BYTES` keeps no figures (a ``metric-error``).

        Raises
        ------
        JournalError
            If the journal would grow past ``MAX_JOURNAL_BYTES``.
        """
        key = (row["sample"], row["variant"])
        if key in self.rows:
            return
        if len(row.get("error", "")) > MAX_ERROR_CHARS:
            row = {**row, "error": row["error"][:MAX_ERROR_CHARS] + " [...]"}
        line = (_dumps(row) + "\n").encode()
        if len(line) > MAX_LINE_BYTES:
            row = {**row, "status": "metric-error", "metrics": {},
                   "error": f"the row's figures make {len(line)} bytes of JSON; a journal "
                            f"line is limited to {MAX_LINE_BYTES}"}
            line = (_dumps(row) + "\n").encode()
        if self._size + len(line) > MAX_JOURNAL_BYTES:
            raise JournalError(f"{self.path}: the journal would grow past MAX_JOURNAL_BYTES = "
                               f"{MAX_JOURNAL_BYTES} bytes; the rows so far are kept")
        os.write(self._fd, line)
        self._size += len(line)
        self.rows[key] = row
        now = time.monotonic()
        if now - self._last_sync >= FSYNC_INTERVAL:
            os.fsync(self._fd)
            self._last_sync = now

    def close(self) -> None:
        """fsync and close."""
        if self._fd >= 0:
            with contextlib.suppress(OSError):
                os.fsync(self._fd)
            _HELD.discard(self._fd)
            os.close(self._fd)
            self._fd = -1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: The descriptors of the journals this process holds locked.
_HELD: set[int] = set()


def release_inherited() -> None:
    """In a forked worker: close the journals inherited from the sweep, so that their lock
    ends with the sweep (a worker outliving a killed sweep must not hold it)."""
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


def _parse(line: bytes) -> tuple[Any, str | None]:
    """``(document, None)`` of a journal line, or ``(None, why it is not one)``."""
    if len(line) > MAX_LINE_BYTES:
        return None, f"a line of {len(line)} bytes; a journal line is at most {MAX_LINE_BYTES}"
    try:
        return json.loads(line), None
    except RecursionError:
        return None, "not a journal line (JSON nested too deeply)"
    except ValueError as exc:  # bad JSON, bad UTF-8, an integer of 5000 digits
        return None, f"not a journal line ({' '.join(str(exc).split())[:120]})"


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path: Path, write) -> None:
    """Write ``path`` through ``write(tmp_path)`` into a temporary file, then replace it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@dataclass
class Table:
    """The sweep's table: ``columns`` and one dict per row, sorted by (sample, variant)."""

    columns: list[str]
    rows: list[dict[str, Any]]
    parameters: list[str] = field(default_factory=list)
    seeds: list[str] = field(default_factory=list)
    metrics: list[str] = field(default_factory=list)

    def column(self, name: str, variant: str | None = None, ok_only: bool = False) -> list:
        """Values of one column (``None`` where a row has none)."""
        return [r.get(name) for r in self.rows
                if (variant is None or r["variant"] == variant)
                and (not ok_only or r["status"] == "ok")]

    def write_csv(self, path: Path) -> None:
        """``sweep.csv``: numbers as ``repr``, empty cells where a row has no value."""
        def cell(v):
            if v is None:
                return ""
            if isinstance(v, float):
                return repr(v)
            return str(v)

        buf = io.StringIO(newline="")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([cell(r.get(c)) for c in self.columns])
        text = buf.getvalue()
        write_atomic(path, lambda p: p.write_text(text, encoding="utf-8", newline=""))

    def write_parquet(self, path: Path) -> None:
        """``sweep.parquet`` (pyarrow): typed columns, nulls where a row has no value."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrays = {}
        for c in self.columns:
            values = [r.get(c) for r in self.rows]
            kinds = {type(v) for v in values if v is not None}
            if kinds <= {int} and c not in self.metrics:
                typ = pa.int64()
            elif kinds <= {int, float}:
                typ = pa.float64()
                values = [None if v is None else float(v) for v in values]
            elif kinds <= {bool}:
                typ = pa.bool_()
            else:
                typ = pa.string()
                values = [None if v is None else str(v) for v in values]
            arrays[c] = pa.array(values, type=typ)
        table = pa.table(arrays)
        write_atomic(path, lambda p: pq.write_table(table, p))


def build_table(journal_rows: Iterable[dict[str, Any]], variants: list[str],
                parameters: list[str], seeds: list[str]) -> Table:
    """The table from journal rows (any order): sorted, with every metric as a column."""
    order = {v: i for i, v in enumerate(variants)}
    rows = sorted(journal_rows, key=lambda r: (r["sample"], order.get(r["variant"], 1 << 30)))
    metrics: list[str] = []
    seen: set[str] = set()
    for r in rows:
        for k in r.get("metrics", {}):
            if k not in seen:
                seen.add(k)
                metrics.append(k)
    out = []
    for r in rows:
        flat = {"sample": r["sample"], "variant": r["variant"]}
        flat.update({p: r.get("parameters", {}).get(p) for p in parameters})
        flat.update({s: r.get("seeds", {}).get(s) for s in seeds})
        flat.update({m: r.get("metrics", {}).get(m) for m in metrics})
        flat["status"] = r["status"]
        flat["error"] = r.get("error", "")
        out.append(flat)
    columns = ["sample", "variant", *parameters, *seeds, *metrics, "status", "error"]
    return Table(columns, out, list(parameters), list(seeds), metrics)


def pass_rates(table: Table, limits: list, variants: list[str]) -> list[dict[str, Any]]:
    """Per limit and variant it applies to: runs, passes, rate (a failed run does not pass)."""
    out = []
    for lim in limits:
        for v in variants:
            if lim.variant is not None and lim.variant != v:
                continue
            values = table.column(lim.metric, v)
            statuses = [r["status"] for r in table.rows if r["variant"] == v]
            passed = sum(1 for x, s in zip(values, statuses, strict=True)
                         if s == "ok" and lim.passes(x))
            n = len(values)
            out.append({"metric": lim.metric, "variant": v, "min": lim.min, "max": lim.max,
                        "limit": lim.label(), "runs": n, "passed": passed,
                        "rate": passed / n if n else math.nan})
    return out


def sensitivities(table: Table, variants: list[str], metrics: list[str]
                  ) -> dict[str, dict[str, dict[str, float]]]:
    """Spearman rank correlation of each metric with each numeric swept parameter.

    Returns
    -------
    dict
        ``variant -> metric -> parameter -> rho`` over the ``ok`` rows (NaN where a
        column does not vary); the parameter with the largest ``|rho|`` is the one
        the metric is most sensitive to, in the sense of a monotonic relation.
    """
    import numpy as np

    out: dict[str, dict[str, dict[str, float]]] = {}
    for v in variants:
        rows = [r for r in table.rows if r["variant"] == v and r["status"] == "ok"]
        params = [p for p in table.parameters
                  if rows and all(isinstance(r.get(p), int | float)
                                  and not isinstance(r.get(p), bool) for r in rows)]
        out[v] = {}
        for m in metrics:
            y = np.array([r.get(m) if isinstance(r.get(m), int | float) else np.nan
                          for r in rows], dtype=float)
            res = {}
            for p in params:
                x = np.array([r[p] for r in rows], dtype=float)
                ok = np.isfinite(y)
                if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                    res[p] = math.nan
                else:
                    res[p] = spearman(x[ok], y[ok])
            out[v][m] = res
    return out


def _average_ranks(x):
    """Ranks 1..n of ``x``, ties given the mean of their ranks (``rankdata``'s
    ``"average"``)."""
    import numpy as np

    order = np.argsort(x, kind="mergesort")
    sorted_x = x[order]
    starts = np.flatnonzero(np.r_[True, sorted_x[1:] != sorted_x[:-1]])
    ends = np.r_[starts[1:], x.size]
    ranks = np.empty(x.size)
    ranks[order] = np.repeat((starts + ends + 1) / 2.0, ends - starts)
    return ranks


def spearman(x, y) -> float:
    """Spearman's rank correlation of ``x`` and ``y``: the correlation coefficient of
    their average ranks, as :func:`scipy.stats.spearmanr`'s statistic (without importing
    :mod:`scipy.stats`, about a second of CPU; ``tests/sweep/test_sweep.py`` compares)."""
    import numpy as np

    return float(np.corrcoef(_average_ranks(np.asarray(x, dtype=float)),
                             _average_ranks(np.asarray(y, dtype=float)))[0, 1])


def significance_level(n: int, level: float = 0.05) -> float:
    """``|rho|`` a Spearman correlation of ``n`` independent samples exceeds with
    probability ``level`` when there is no relation: ``z_(1 - level/2) / sqrt(n - 1)``
    (the large-sample normal approximation; ``nan`` below three samples)."""
    from scipy.special import ndtri  # the normal quantile (scipy.stats.norm.ppf)

    return float(ndtri(1 - level / 2) / math.sqrt(n - 1)) if n >= 3 else math.nan


def share_bins(n: int) -> int:
    """Bins of :func:`variance_shares` for ``n`` runs: ``round(sqrt(n))``, at least 2."""
    return max(2, round(math.sqrt(n)))


def share_level(n: int, bins: int, level: float = 0.05) -> float:
    """``eta^2`` a parameter with no relation exceeds with probability ``level`` (one-way
    analysis of variance of ``n`` runs in ``bins`` groups, F test; ``nan`` if
    ``n <= bins``)."""
    from scipy.special import fdtri  # the F quantile (scipy.stats.f.ppf)

    if n <= bins:
        return math.nan
    F = float(fdtri(bins - 1, n - bins, 1 - level))
    return F * (bins - 1) / (F * (bins - 1) + n - bins)


def _share(x, y, bins: int) -> float:
    """Correlation ratio: the share of ``y``'s variance its means over equal-count bins of
    ``x`` explain."""
    import numpy as np

    order = np.argsort(x, kind="stable")
    groups = np.array_split(y[order], bins)
    total = float(np.sum((y - y.mean()) ** 2))
    between = sum(g.size * (g.mean() - y.mean()) ** 2 for g in groups if g.size)
    return float(between / total) if total > 0 else math.nan


def variance_shares(table: Table, variants: list[str], metrics: list[str],
                    level: float = 0.05) -> dict[str, Any]:
    """Share of each metric's variance explained by each numeric swept parameter alone.

    The correlation ratio ``eta^2``: the parameter's ``ok`` runs split into
    ``round(sqrt(n))`` bins of equal count, the variance of the bins' means over
    the metric's variance (an estimate of the first-order sensitivity index; it sees
    a relation that is not monotonic, which Spearman's rho misses, e.g. a minimum at
    the nominal value).

    Returns
    -------
    dict
        ``variant -> {"shares": metric -> parameter -> eta^2, "significant": the eta^2
        a parameter with no relation exceeds with probability level`` (one-way
        analysis of variance, F test; :func:`share_level`), ``"bins": the bin count,
        "n": the runs}``.
    """
    import numpy as np

    out: dict[str, Any] = {}
    for v in variants:
        rows = [r for r in table.rows if r["variant"] == v and r["status"] == "ok"]
        params = [p for p in table.parameters
                  if rows and all(isinstance(r.get(p), int | float)
                                  and not isinstance(r.get(p), bool) for r in rows)]
        n = len(rows)
        k = share_bins(n)
        crit = share_level(n, k, level)
        shares: dict[str, dict[str, float]] = {}
        for m in metrics:
            y = np.array([r.get(m) if isinstance(r.get(m), int | float) else np.nan
                          for r in rows], dtype=float)
            res = {}
            for p in params:
                x = np.array([r[p] for r in rows], dtype=float)
                ok = np.isfinite(y)
                if ok.sum() <= k or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                    res[p] = math.nan
                else:
                    res[p] = _share(x[ok], y[ok], k)
            shares[m] = res
        out[v] = {"shares": shares, "significant": crit, "bins": k, "n": n}
    return out
