"""Share of the figures in ``sea-fmu run``'s wall time (goal: <= 20 % for
``sea-fmu run scenarios/load_fixed_sine.yaml``).

Each case is the command as a user types it, a new process timed from outside, with and
without ``--no-plots``, alternated ``--repeat`` times (default 3) into fresh results
folders; the figures' share is ``(with - without) / with`` of the medians (and of the
minima, the runs least disturbed by other load on a shared machine), so it counts
everything the figures cost: importing matplotlib, drawing, writing the files. Cases:
``scenarios/load_fixed_sine.yaml`` (the goal's), the same with ``--native`` and
``scenarios/impedance.yaml`` (12 variants; 13 PNGs before the figures were one per
metric). Also, inside one process, the time of :func:`sea_fmu.cosim.runner.write_plots`
alone on the finished run (first call, matplotlib imported by it; then warm).

The machine may be shared: the figures are of the moment; the load average is printed.

Run: ``.venv/bin/python benchmarks/bench_plots.py [--repeat N] [--only load_fixed_sine]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL = 0.20
CASES = {
    "load_fixed_sine": ["scenarios/load_fixed_sine.yaml"],
    "load_fixed_sine --native": ["scenarios/load_fixed_sine.yaml", "--native"],
    "impedance": ["scenarios/impedance.yaml"],
}


def _cli(args: list[str], out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sea_fmu.cli", "run", *args, "--out", str(out)],
                   cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _in_process(args: list[str]) -> tuple[float, float]:
    code = f"""
import sys, time, tempfile
from pathlib import Path
from sea_fmu.cosim.runner import run, write_plots
res = run({str(ROOT / args[0])!r}, write=False, plots=False, progress=False,
          native={'--native' in args})
folder = Path(tempfile.mkdtemp())
t0 = time.perf_counter(); write_plots(res, folder); t1 = time.perf_counter()
write_plots(res, folder); t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True,
                       capture_output=True, text=True)
    first, warm = (float(x) for x in r.stdout.split())
    return first, warm


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", choices=sorted(CASES), action="append")
    opts = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
          f"{opts.repeat} runs of each, medians")
    verdict = None
    with tempfile.TemporaryDirectory(prefix="bench-plots-") as tmp:
        for name, args in CASES.items():
            if opts.only and name not in opts.only:
                continue
            _cli([*args, "--no-plots"], Path(tmp) / "warm")  # FMU builds, disk caches
            with_, without = [], []
            for k in range(opts.repeat):
                with_.append(_cli(args, Path(tmp) / f"{name}-p{k}"))
                without.append(_cli([*args, "--no-plots"], Path(tmp) / f"{name}-n{k}"))
            w, n = statistics.median(with_), statistics.median(without)
            share = (w - n) / w
            share_min = (min(with_) - min(without)) / min(with_)
            files = sorted(p.name for p in (Path(tmp) / f"{name}-p0").iterdir()
                           if p.suffix == ".png")
            first, warm = _in_process(args)
            print(f"sea-fmu run {' '.join(args)}: {w:.2f} s, {n:.2f} s with --no-plots: "
                  f"figures {100 * share:.0f} % of the wall time (of the minima "
                  f"{min(with_):.2f} s, {min(without):.2f} s: {100 * share_min:.0f} %; "
                  f"{len(files)} files: "
                  f"{', '.join(files)}); write_plots alone {first:.2f} s (importing "
                  f"matplotlib), {warm:.2f} s warm")
            if name == "load_fixed_sine":
                verdict = share
    if verdict is not None:
        print(f"goal: figures <= {100 * GOAL:.0f} % of sea-fmu run "
              f"scenarios/load_fixed_sine.yaml: {100 * verdict:.0f} % -> "
              f"{'met' if verdict <= GOAL else 'not met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
