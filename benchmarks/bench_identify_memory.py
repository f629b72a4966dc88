"""Peak memory of ``sea-fmu identify`` relative to the record it reads.

The record is a long chirp experiment with the load fixed (default 60 s at 1 kHz:
60,001 rows of the eight columns ``sea-fmu run`` writes for scenarios/identify_chirp.yaml),
made with the exact sampled model (:func:`sea_fmu.ident.model.simulate`) of a plant that
is not Table 1, plus the Fig. 9 sensor noise on the torque. Printed:

* the record's size as float64 columns (rows x columns x 8 bytes) and as CSV text;
* the tracemalloc peak of :func:`sea_fmu.ident.identify` on the CSV, and its ratio to the
  record's size (what the issue bounds at about 3x; before this change: 70x traced, the
  whole text, its lines and a list of cells per row being held at once);
* the resident-set growth of ``sea-fmu identify --no-plots`` in a subprocess over the
  same interpreter's import of the package (RSS includes the allocator's slack).

Run: ``.venv/bin/python benchmarks/bench_identify_memory.py [--seconds 60]``.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np

#: Columns of a record of scenarios/identify_chirp.yaml, in its order.
COLUMNS = ("time", "plant.omega_d", "plant.omega_cmd", "plant.tau_L_meas", "plant.tau_L",
           "plant.phi_A", "plant.omega_A", "controller.tau_ref")
#: The plant that made the record (the report's virtual rig: not Table 1).
TRUE = {"J_A": 6.9e-4 * 1.3, "b_f": 0.0059 * 0.6, "K_pv": 0.0457 * 1.15,
        "K_iv": 1.3455 * 0.8, "K_s": 0.0484, "T_d": 1.5e-3}


def make_record(path: Path, seconds: float = 60.0, h: float = 1e-3, seed: int = 1,
                params: dict | None = None, noise: float = 0.1) -> int:
    """Write a chirp record of ``seconds`` at step ``h`` to ``path``; return its rows.

    The command is a 0.5-20 Hz linear chirp of 2 rad/s over the first 10 s (at rest
    before and after: the record starts and ends at rest), the outputs the exact sampled
    model's; ``tau_L_meas`` adds Gaussian noise of standard deviation ``noise`` [N.m].
    """
    from sea_fmu.ident.model import PHYSICAL, simulate

    p = dict(TRUE, **(params or {}))
    n = int(round(seconds / h)) + 1
    t = np.arange(n) * h
    sweep = (t >= 0.5) & (t < 10.5)
    ts = t - 0.5
    u = np.where(sweep, 2.0 * np.sin(2 * np.pi * (0.5 * ts + (19.5 / 20.0) * ts ** 2)), 0.0)
    y = simulate({k: p[k] for k in PHYSICAL}, p["T_d"], u, h)
    rng = np.random.default_rng(seed)
    tau = y["tau_L"]
    cols = {"time": t, "plant.omega_d": u,
            "plant.omega_cmd": np.concatenate([[0.0], np.clip(u[:-1], -50, 50)]),
            "plant.tau_L_meas": tau + noise * rng.standard_normal(n), "plant.tau_L": tau,
            "plant.phi_A": y["phi_A"], "plant.omega_A": y["omega_A"],
            "controller.tau_ref": np.where(sweep, 0.01 * u, 0.0)}
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for i in range(n):
            w.writerow([repr(float(cols[c][i])) for c in COLUMNS])
    return n


def traced_ratio(path: Path, rows: int) -> tuple[float, float]:
    """``(peak bytes, peak / record bytes)`` of :func:`identify` under tracemalloc."""
    from sea_fmu.ident import identify

    size = rows * len(COLUMNS) * 8
    tracemalloc.start()
    try:
        identify(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return peak, peak / size


def rss_growth(path: Path) -> tuple[int, int]:
    """``(max RSS of sea-fmu identify, max RSS of importing sea_fmu.ident)`` [bytes]."""
    def maxrss(code: str) -> int:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True)
        return int(out.stdout.split()[-1]) * 1024        # ru_maxrss is in kB on Linux

    probe = ("import resource, sys; {0}; "
             "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    base = maxrss(probe.format("import sea_fmu.ident, sea_fmu.cli.app"))
    run = maxrss(probe.format(
        "from sea_fmu.cli.app import app; sys.argv = ['sea-fmu', 'identify', "
        f"{str(path)!r}, '--no-plots', '--out', {str(path.parent / 'out')!r}]\n"
        "try:\n    app()\nexcept SystemExit as e:\n    assert not e.code, e.code"))
    return run, base


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="record length [s]")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="sea-fmu-bench-ident-") as tmp:
        path = Path(tmp) / "record.csv"
        rows = make_record(path, args.seconds)
        size = rows * len(COLUMNS) * 8
        print(f"record: {rows} rows x {len(COLUMNS)} columns = {size / 1e6:.2f} MB as "
              f"float64, {os.path.getsize(path) / 1e6:.2f} MB as CSV")
        peak, ratio = traced_ratio(path, rows)
        print(f"identify, tracemalloc peak: {peak / 1e6:.2f} MB = {ratio:.2f}x the record")
        run, base = rss_growth(path)
        print(f"sea-fmu identify --no-plots, max RSS {run / 1e6:.1f} MB, {base / 1e6:.1f} MB "
              f"after the imports alone: growth {(run - base) / 1e6:.1f} MB = "
              f"{(run - base) / size:.2f}x the record")


if __name__ == "__main__":
    main()
