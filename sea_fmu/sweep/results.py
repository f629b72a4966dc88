"""The rows of a sweep: the journal they are kept in as they finish, and the final table.

Journal
-------
``rows.jsonl`` in the output folder: a header line (the sweep's fingerprint), then
one JSON line per finished (sample, variant) run, written whole with one
``write`` as the run comes back, and ``fsync``-ed at least every
:data:`FSYNC_INTERVAL` seconds and when the sweep ends. A killed sweep loses only
the runs in flight (the lines written are in the operating system's hands); a
power cut loses at most the last ``FSYNC_INTERVAL`` seconds of rows. A line cut
short by a kill is dropped when the journal is opened again. Numbers are written
as the shortest text that reads back to the same float (``NaN``/``Infinity`` as
JSON's extensions), so a row read back is the row computed.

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

import csv
import io
import json
import math
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sea_fmu.core.errors import SeaFmuError

__all__ = ["JournalError", "Journal", "Table", "build_table", "write_atomic", "JOURNAL",
           "FSYNC_INTERVAL", "pass_rates", "sensitivities", "significance_level",
           "variance_shares", "share_bins", "share_level"]

#: The journal's file name in the output folder.
JOURNAL = "rows.jsonl"
#: Longest time [s] between two fsyncs of the journal while rows arrive.
FSYNC_INTERVAL = 0.2
_MAGIC = "sea-fmu sweep journal"


class JournalError(SeaFmuError, ValueError):
    """The journal cannot be used: another sweep's, damaged, or there without ``--resume``."""


def _dumps(row: dict[str, Any]) -> str:
    return json.dumps(row, allow_nan=True, separators=(",", ":"), ensure_ascii=False)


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

    Raises
    ------
    JournalError
        See the class.
    """

    def __init__(self, path: Path, fingerprint: str, resume: bool = False):
        self.path = Path(path)
        self.rows: dict[tuple[int, str], dict[str, Any]] = {}
        self._last_sync = time.monotonic()
        if self.path.exists():
            if not resume:
                raise JournalError(f"{self.path} holds the rows of a sweep: --resume continues "
                                   f"it (only the missing runs are made); remove it, or choose "
                                   f"another --out, to start again")
            good = self._read(fingerprint)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
            if good < self.path.stat().st_size:  # a line cut short by a kill
                os.ftruncate(self._fd, good)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_EXCL,
                               0o644)
            os.write(self._fd, (_dumps({"journal": _MAGIC, "fingerprint": fingerprint})
                                + "\n").encode())
            os.fsync(self._fd)
            _fsync_dir(self.path.parent)

    def _read(self, fingerprint: str) -> int:
        """Read the rows; return the length of the file's whole, valid lines."""
        data = self.path.read_bytes()
        pos, lineno = 0, 0
        while pos < len(data):
            end = data.find(b"\n", pos)
            if end < 0:
                break  # cut short: dropped
            lineno += 1
            try:
                doc = json.loads(data[pos:end])
            except ValueError:
                if data.find(b"\n", end + 1) < 0 and end + 1 >= len(data):
                    break  # the last line, damaged by a kill: dropped
                raise JournalError(f"{self.path}:{lineno}: not a journal line; the file is "
                                   f"damaged (remove it to start again)") from None
            if lineno == 1:
                if not isinstance(doc, dict) or doc.get("journal") != _MAGIC:
                    raise JournalError(f"{self.path}:1: not a sea-fmu sweep journal")
                if doc.get("fingerprint") != fingerprint:
                    raise JournalError(
                        f"{self.path}: made by another sweep (the scenario, its sweep: "
                        f"section, --native, --stop-time or the sea-fmu version differ); "
                        f"--resume continues only the same sweep: remove it or choose another "
                        f"--out")
            else:
                key = (doc["sample"], doc["variant"])
                self.rows.setdefault(key, doc)
            pos = end + 1
        if lineno == 0:
            raise JournalError(f"{self.path}: empty; remove it to start again")
        return pos

    def append(self, row: dict[str, Any]) -> None:
        """Write ``row`` (one line, one ``write``); fsync if the last was long ago."""
        key = (row["sample"], row["variant"])
        if key in self.rows:
            return
        os.write(self._fd, (_dumps(row) + "\n").encode())
        self.rows[key] = row
        now = time.monotonic()
        if now - self._last_sync >= FSYNC_INTERVAL:
            os.fsync(self._fd)
            self._last_sync = now

    def close(self) -> None:
        """fsync and close."""
        if self._fd >= 0:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = -1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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
    from scipy.stats import spearmanr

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
                    res[p] = float(spearmanr(x[ok], y[ok]).statistic)
            out[v][m] = res
    return out


def significance_level(n: int, level: float = 0.05) -> float:
    """``|rho|`` a Spearman correlation of ``n`` independent samples exceeds with
    probability ``level`` when there is no relation: ``z_(1 - level/2) / sqrt(n - 1)``
    (the large-sample normal approximation; ``nan`` below three samples)."""
    from scipy.stats import norm

    return float(norm.ppf(1 - level / 2) / math.sqrt(n - 1)) if n >= 3 else math.nan


def share_bins(n: int) -> int:
    """Bins of :func:`variance_shares` for ``n`` runs: ``round(sqrt(n))``, at least 2."""
    return max(2, round(math.sqrt(n)))


def share_level(n: int, bins: int, level: float = 0.05) -> float:
    """``eta^2`` a parameter with no relation exceeds with probability ``level`` (one-way
    analysis of variance of ``n`` runs in ``bins`` groups, F test; ``nan`` if
    ``n <= bins``)."""
    from scipy.stats import f as f_dist

    if n <= bins:
        return math.nan
    F = float(f_dist.ppf(1 - level, bins - 1, n - bins))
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
