"""Sweep throughput: runs per second of the 5 s Fig. 9 loop (goal: >= 200 runs/s
with native FMUs on a 2-core machine, start-up included).

The sweep of ``scenarios/robustness.yaml`` (the plant's J_A, b_f, K_s, K_pv, K_iv
+-20 %, two variants per sample, 5000 steps of 1 ms per run, its own 512 samples
for native FMUs unless ``--native-samples`` says otherwise) is run on

* native FMUs and pythonfmu FMUs (the same file with ``native: false``);
* local worker processes (``--workers 2``) started the default way (``fork`` on
  Linux) and with ``spawn`` (each worker a fresh interpreter), and a Dask
  ``LocalCluster`` of 2 workers;

and, for scale, one process running the samples in a loop through
:func:`sea_fmu.sweep.adapter.run_sample` (no pool: the cost of a run itself).

Figures per executor: *total* (rows / wall time of :func:`run_sweep`: starting the
workers, every run, writing the journal, the table and ``sweep.json``; no plots),
*start-up* (from the call to the first row back), and *steady* (rows after the first
tenth / the time they took: the rate a long sweep approaches); for local pools also
the CPU time per run of every process (caller and workers, start-up included), and
what it implies for idle cores (``workers / CPU per run``: an estimate for when the
machine is shared, not the goal's figure). Last, the whole
command ``sea-fmu sweep scenarios/robustness.yaml --no-plots`` as a user types it
(a new process: imports, the scenario's checks, the sweep, the table), timed from
outside. The goal's verdict is on *total* with local processes.

The machine may be shared: the figures are of the moment, say so beside them.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--native-samples N]
[--python-samples N] [--workers N]``. Prints one line per case and the goal's verdict.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "robustness.yaml"
GOAL = 200.0  # runs/s, native, 2 cores, start-up included


def _scenario(folder: Path, native: bool, samples: int | None) -> Path:
    text = SCENARIO.read_text()
    if samples is not None:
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


def _cpu() -> float:
    """CPU seconds of this process and its reaped children so far."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _pool(sweep, executor, out: Path) -> dict:
    from sea_fmu.sweep.run import run_sweep

    stamps: list[float] = []
    cpu0 = _cpu()
    t0 = time.perf_counter()
    res = run_sweep(sweep, out, executor, progress=False, plots=False,
                    on_row=lambda row: stamps.append(time.perf_counter()))
    wall = time.perf_counter() - t0
    cpu = _cpu() - cpu0  # local pools: the workers are reaped by now
    k = max(1, len(stamps) // 10)
    steady = (len(stamps) - k) / (stamps[-1] - stamps[k - 1]) if len(stamps) > k else 0.0
    shutil.rmtree(out)
    return {"total": len(stamps) / wall, "wall": wall, "startup": stamps[0] - t0,
            "steady": steady, "counts": res.counts, "cpu_per_run": cpu / len(stamps)}


def _command(path: Path, out: Path, workers: int) -> tuple[float, int]:
    """Wall time of ``sea-fmu sweep PATH --no-plots`` in a new process, and its rows."""
    exe = Path(sys.executable).with_name("sea-fmu")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sea_fmu.cli.app"]
    t0 = time.perf_counter()
    subprocess.run(cmd + ["sweep", str(path), "--out", str(out), "--workers", str(workers),
                          "--no-plots"], check=True, capture_output=True)
    wall = time.perf_counter() - t0
    rows = sum(1 for _ in open(out / "sweep.csv")) - 1
    shutil.rmtree(out)
    return wall, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--native-samples", type=int, default=None,
                    help="samples of the native sweep (default: the scenario's)")
    ap.add_argument("--python-samples", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from sea_fmu.sweep.run import DaskExecutor, LocalExecutor, default_start_method
    from sea_fmu.sweep.spec import load_sweep

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"sweep throughput, {SCENARIO.name} (5 s Fig. 9 loop, 5000 steps, 2 variants per "
          f"sample), {os.cpu_count()} cores, {args.workers} workers, load average "
          f"{load:.2f} at the start")
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_sweep-") as tmp:
        tmp = Path(tmp)
        for native, samples in ((True, args.native_samples), (False, args.python_samples)):
            kind = "native" if native else "pythonfmu"
            path = _scenario(tmp, native, samples)
            sweep = load_sweep(path)
            rate = _in_process(sweep, min(sweep.n_runs, 200 if native else 10))
            print(f"  {kind:9s} one process, no pool (run_sample loop): {rate:8.1f} runs/s")
            default = default_start_method()
            cases = [(f"local/{default}", LocalExecutor(args.workers))]
            if default != "spawn":
                cases.append(("local/spawn", LocalExecutor(args.workers, start_method="spawn")))
            cases.append(("dask", DaskExecutor("local", args.workers)))
            for name, ex in cases:
                r = _pool(sweep, ex, tmp / f"{kind}-{name.replace('/', '-')}")
                results[(kind, name)] = r
                print(f"  {kind:9s} {name:12s} x{args.workers}: {sweep.n_runs:5d} runs in "
                      f"{r['wall']:6.2f} s: total {r['total']:7.1f} runs/s (start-up "
                      f"{r['startup']:5.2f} s), steady {r['steady']:7.1f} runs/s  "
                      f"{r['counts']}")
                if name.startswith("local"):
                    print(f"  {'':9s} {'':12s}     CPU {1e3 * r['cpu_per_run']:.2f} ms per run "
                          f"(every process, start-up included): {args.workers} idle cores "
                          f"would give about {args.workers / r['cpu_per_run']:.0f} runs/s")
            if native:
                wall, rows = _command(path, tmp / "cmd", args.workers)
                print(f"  {kind:9s} 'sea-fmu sweep --no-plots' as a new process: {rows} runs "
                      f"in {wall:.2f} s: {rows / wall:.1f} runs/s (interpreter, imports and "
                      f"checks included)")
    best = results[("native", f"local/{default_start_method()}")]["total"]
    print(f"goal: >= {GOAL:g} runs/s native on {args.workers} workers, start-up included "
          f"(run_sweep total, local processes): {best:.1f} runs/s -> "
          f"{'met' if best >= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
