"""Sweep throughput: runs per second of the 5 s Fig. 9 loop (issue 13, goal: >= 200 runs/s
with native FMUs on a 2-core machine).

The sweep of ``scenarios/robustness.yaml`` (the plant's J_A, b_f, K_s, K_pv, K_iv
+-20 %, two variants per sample, 5000 steps of 1 ms per run) is run with its own
sample count cut to what a few seconds allow, on

* native FMUs and pythonfmu FMUs (the same file with ``native: false``);
* local worker processes (``--workers 2``) and a Dask ``LocalCluster`` of 2 workers;

and, for scale, one process running the samples in a loop through
:func:`sea_fmu.sweep.adapter.run_sample` (no pool: the cost of a run itself).

Two figures per executor: *total* (rows / wall time of :func:`run_sweep`,
start-up of the workers and writing the table included) and *steady* (rows
after the first tenth / the time they took: the rate a long sweep approaches).

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--native-samples N]
[--python-samples N]``. Prints one line per case and the goal's verdict.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "robustness.yaml"
GOAL = 200.0  # runs/s, native, 2 cores (issue 13)


def _scenario(folder: Path, native: bool, samples: int) -> Path:
    text = SCENARIO.read_text()
    text = re.sub(r"(\n  samples:) \d+", rf"\1 {samples}", text)
    if not native:
        text = text.replace("native: true", "native: false")
    path = folder / f"bench_{'native' if native else 'pythonfmu'}.yaml"
    path.write_text(text)
    return path


def _in_process(sweep, n: int) -> float:
    from sea_fmu.sweep import adapter

    prep = adapter.prepare(adapter.parse_scenario(sweep.text, sweep.file), sweep.native,
                           sweep.stop_time)
    jobs = [(i, v) for i in range(sweep.n_samples) for v in sweep.variants][:n]
    adapter.run_sample(prep, sweep.overrides(0), sweep.variants[0])  # warm-up
    t0 = time.perf_counter()
    for i, v in jobs:
        adapter.run_sample(prep, sweep.overrides(i), v)
    return len(jobs) / (time.perf_counter() - t0)


def _pool(sweep, executor, out: Path) -> tuple[float, float, dict]:
    from sea_fmu.sweep.run import run_sweep

    stamps: list[float] = []
    t0 = time.perf_counter()
    res = run_sweep(sweep, out, executor, progress=False, plots=False,
                    on_row=lambda row: stamps.append(time.perf_counter()))
    total = len(stamps) / (time.perf_counter() - t0)
    k = max(1, len(stamps) // 10)
    steady = (len(stamps) - k) / (stamps[-1] - stamps[k - 1]) if len(stamps) > k else total
    shutil.rmtree(out)
    return total, steady, res.counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--native-samples", type=int, default=400)
    ap.add_argument("--python-samples", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from sea_fmu.sweep.run import DaskExecutor, LocalExecutor
    from sea_fmu.sweep.spec import load_sweep

    print(f"sweep throughput, {SCENARIO.name} (5 s Fig. 9 loop, 5000 steps, 2 variants per "
          f"sample), {os.cpu_count()} cores, {args.workers} workers")
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_sweep-") as tmp:
        tmp = Path(tmp)
        for native, samples in ((True, args.native_samples), (False, args.python_samples)):
            kind = "native" if native else "pythonfmu"
            sweep = load_sweep(_scenario(tmp, native, samples))
            rate = _in_process(sweep, min(sweep.n_runs, 200 if native else 10))
            print(f"  {kind:9s} one process, no pool (run_sample loop): {rate:8.1f} runs/s")
            for name, ex in (("local", LocalExecutor(args.workers)),
                             ("dask", DaskExecutor("local", args.workers))):
                total, steady, counts = _pool(sweep, ex, tmp / f"{kind}-{name}")
                results[(kind, name)] = steady
                print(f"  {kind:9s} {name:5s} x{args.workers}: {sweep.n_runs:5d} runs, total "
                      f"{total:8.1f} runs/s, steady {steady:8.1f} runs/s  {counts}")
    best = max(results[("native", "local")], results[("native", "dask")])
    print(f"goal: >= {GOAL:g} runs/s native on 2 cores: best steady {best:.1f} runs/s -> "
          f"{'met' if best >= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
