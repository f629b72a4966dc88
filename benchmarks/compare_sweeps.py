"""Compare two sweeps' results: the same rows, every figure within a relative tolerance.

For a change that must not change a sweep (a faster executor, a reused plan): run the
same sweep before and after into two folders, then::

    python benchmarks/compare_sweeps.py BEFORE_DIR AFTER_DIR [--rtol 1e-12]

Every row of ``sweep.csv`` (by sample and variant) and every column but the timing
ones must be there in both; a number must agree within ``rtol`` relative, text exactly.
``sweep.json``'s counts, pass rates, Spearman figures and variance shares likewise.
Prints how many figures were identical and the worst difference; exits 1 on the first
difference past the tolerance, naming it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

#: Columns that are measurements of the run, not its results.
TIMING = {"seconds", "worker"}


def _rows(folder: Path) -> dict[tuple[str, str], dict[str, str]]:
    with open(folder / "sweep.csv", newline="") as fh:
        return {(r["sample"], r["variant"]): r for r in csv.DictReader(fh)}


class Difference(Exception):
    pass


def _number(x: Any) -> float | None:
    if isinstance(x, bool):
        return None
    if isinstance(x, int | float):
        return float(x)
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _compare(a: Any, b: Any, where: str, rtol: float, tally: list) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            raise Difference(f"{where}: keys {sorted(a)} against {sorted(b)}")
        for k in a:
            _compare(a[k], b[k], f"{where}/{k}", rtol, tally)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            raise Difference(f"{where}: {len(a)} items against {len(b)}")
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _compare(x, y, f"{where}[{i}]", rtol, tally)
        return
    x, y = _number(a), _number(b)
    if x is None or y is None:
        if a != b:
            raise Difference(f"{where}: {a!r} against {b!r}")
        return
    tally[0] += 1
    if x == y or (math.isnan(x) and math.isnan(y)):
        tally[1] += 1
        return
    rel = abs(x - y) / max(abs(x), abs(y))
    tally[2] = max(tally[2], rel)
    if not rel <= rtol:
        raise Difference(f"{where}: {a!r} against {b!r} (relative {rel:.3g} > {rtol:g})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--rtol", type=float, default=1e-12)
    args = ap.parse_args()
    tally = [0, 0, 0.0]  # figures compared, identical, worst relative difference
    try:
        a, b = _rows(args.before), _rows(args.after)
        if a.keys() != b.keys():
            raise Difference(f"sweep.csv: rows {len(a)} against {len(b)}, or other samples")
        for key in a:
            ra = {c: v for c, v in a[key].items() if c not in TIMING}
            rb = {c: v for c, v in b[key].items() if c not in TIMING}
            _compare(ra, rb, f"sweep.csv sample {key[0]} {key[1]}", args.rtol, tally)
        ja, jb = (json.loads((f / "sweep.json").read_text()) for f in (args.before, args.after))
        for part in ("counts", "pass_rates", "sensitivity", "variance_shares"):
            _compare(ja.get(part), jb.get(part), f"sweep.json {part}", args.rtol, tally)
    except Difference as exc:
        print(f"different: {exc}")
        return 1
    print(f"{len(a)} rows; {tally[0]} figures compared, {tally[1]} identical, worst relative "
          f"difference {tally[2]:.3g} (tolerance {args.rtol:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
