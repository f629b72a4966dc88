"""Peak memory and steps/s of runs of 10^4 to 10^7 steps: streamed recording.

The workload is ``scenarios/load_fixed_sine.yaml``, variant ``two_dof`` (paper
Fig. 9's loop, seven recorded columns, four metrics), with ``--stop-time`` set to
``n`` steps of 1 ms, run by :func:`sea_fmu.cosim.runner.run` end to end, once on
the native FMUs (the compiled loop) and once on the pythonfmu FMUs (the Python
master). Each size runs in a fresh subprocess; its peak RSS is that process's
``ru_maxrss`` (interpreter, numpy, scipy and the FMUs included). Modes:

* ``csv``: ``run(write=True, plots=False)``: the CSV streamed into the results
  folder, metrics from streaming passes past ``IN_MEMORY_BYTES`` (what
  ``sea-fmu run`` does);
* ``map``: ``run(write=False, memmap=folder)``: the record streamed into a
  ``.npy`` file and returned as a memory map, metrics from streaming passes;
* ``npy``: the loop alone (no metrics), its seven columns streamed into a ``.npy`` file;
* ``rec``: the loop alone, its seven columns recorded in chunks into a sink that
  keeps nothing (the cost of recording itself);
* ``bare``: the loop alone recording only ``time`` into that sink (the step rate
  without recording);
* ``pair``: ``bare`` and ``rec`` in turn in one process, best of ``--repeat`` each:
  what recording costs, measured as fairly as a shared machine allows.

The run limits of :mod:`sea_fmu.cosim.limits` (``MAX_STEPS`` = 5e6 and the
recorded values) are raised in the subprocess, and ``--sources lazy`` (default)
samples the sources a chunk at a time (:class:`sea_fmu.cosim.record.GridSignal`,
put in place of :func:`sea_fmu.cosim.plan._sample`'s whole-grid arrays; with
``eager`` the plan samples them whole, 16 bytes a step for this scenario's two
sources, as plan.py does today). Say ``--max-steps`` to skip larger pythonfmu
runs (10^7 pythonfmu steps take about 10 minutes; skipped by default, and said).

Goals: peak at 10^7 steps within 50 MB of the peak at 10^4; recording
costs at most 10 % of the step rate.

Steps/s count the whole ``run`` call for ``csv`` and ``map`` (checks, set-up and metrics
included, so small runs show the set-up), and the loop from instantiation to the last
row for the others. Run: ``python benchmarks/bench_memory.py [--sizes
1e4,1e5,1e6,1e7] [--max-steps 1e6] [--sources lazy|eager] [--modes csv,map,npy,rec,bare]
[--engines native,pythonfmu] [--repeat 3]``. Not a test.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "load_fixed_sine.yaml"
STEP = 1e-3


def _child(n: int, engine: str, mode: str, sources: str, repeat: int) -> dict:
    import dataclasses

    from sea_fmu.cosim import limits, plan, record
    from sea_fmu.cosim import runner as runner_mod

    limits.MAX_STEPS = max(limits.MAX_STEPS, n)
    limits.MAX_TOTAL_STEPS = max(limits.MAX_TOTAL_STEPS, n)
    limits.MAX_RECORDED_VALUES = max(limits.MAX_RECORDED_VALUES, 64 * (n + 1))
    if sources == "lazy":
        def lazy(ref, src, t0, h, steps):
            g = record.GridSignal(ref, src, t0, h, steps)
            g.check()
            return g
        plan._sample = lazy
    native = engine == "native"
    extra: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        if mode == "csv":
            runner_mod.run(SCENARIO, out_dir=Path(tmp) / "out", stop_time=n * STEP, plots=False,
                           progress=False, variants=["two_dof"], native=native)
            wall = time.perf_counter() - t
        elif mode == "map":
            runner_mod.run(SCENARIO, stop_time=n * STEP, progress=False, variants=["two_dof"],
                           write=False, native=native, memmap=Path(tmp) / "map")
            wall = time.perf_counter() - t
        else:
            prep = runner_mod.prepare(SCENARIO, stop_time=n * STEP, variants=["two_dof"],
                                      write=False, native=native)
            rp = runner_mod.run_plan(prep.scenario, prep.infos, prep.runs[0])
            plans = {"rec": rp, "npy": rp, "bare": dataclasses.replace(rp, columns=())}
            # "pair": bare and rec in turn in one process (the fairest comparison on a
            # shared machine); the others alone; best of ``repeat`` each
            kinds = ["bare", "rec"] if mode == "pair" else [mode]
            best = dict.fromkeys(kinds, math.inf)
            for _ in range(repeat):
                for kind in kinds:
                    best[kind] = min(best[kind], _loop_time(runner_mod, record, plans[kind],
                                                            kind, Path(tmp)))
            wall = best[kinds[-1]]
            if mode == "pair":
                extra = {"bare_steps_per_s": n / best["bare"]}
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"n": n, "engine": engine, "mode": mode, "peak_mb": peak, "steps_per_s": n / wall,
            **extra}


def _loop_time(runner_mod, record, rp, kind: str, tmp: Path) -> float:
    """Seconds of one run of the loop (instantiation to the last row) into ``kind``'s sink."""
    master = runner_mod.Master(rp)
    if kind == "npy":
        sink = record.NpySink(tmp / "r.npy", record.record_dtype(rp.columns), rp.n_rows)
    else:
        sink = record.NullSink()
    t = time.perf_counter()
    runner_mod._step(master, None, None, sink)
    sink.result()
    return time.perf_counter() - t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e4,1e5,1e6,1e7")
    ap.add_argument("--max-steps", type=float, default=1e6,
                    help="largest pythonfmu run (native runs every size)")
    ap.add_argument("--sources", choices=("lazy", "eager"), default="lazy")
    ap.add_argument("--modes", default="csv,map,npy,rec,bare,pair")
    ap.add_argument("--engines", default="native,pythonfmu")
    ap.add_argument("--repeat", type=int, default=3,
                    help="rec, npy, bare: best of this many runs of the loop")
    ap.add_argument("--child", nargs=5, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        c = a.child
        print(json.dumps(_child(int(c[0]), c[1], c[2], c[3], int(c[4]))))
        return 0
    sizes = [int(float(s)) for s in a.sizes.split(",")]
    print(f"load_fixed_sine two_dof, h = 1 ms, sources {a.sources}; peak RSS of a fresh "
          f"process per run")
    print(f"{'engine':>10} {'mode':>5} {'steps':>10} {'peak MB':>9} {'steps/s':>11}")
    rows, skipped = [], []
    for engine in a.engines.split(","):
        for mode in a.modes.split(","):
            for n in sizes:
                if engine == "pythonfmu" and n > a.max_steps:
                    skipped.append(f"{engine} {mode} {n}")
                    continue
                proc = subprocess.run([sys.executable, __file__, "--child", str(n), engine, mode,
                                       a.sources, str(a.repeat)], capture_output=True, text=True)
                if proc.returncode != 0:
                    print(f"{engine:>10} {mode:>5} {n:>10} failed: {proc.stderr.strip()[-400:]}")
                    continue
                r = json.loads(proc.stdout.strip().splitlines()[-1])
                rows.append(r)
                print(f"{engine:>10} {mode:>5} {n:>10} {r['peak_mb']:9.1f} "
                      f"{r['steps_per_s']:11.0f}", flush=True)
    print()
    for engine in a.engines.split(","):
        for mode in a.modes.split(","):
            mine = {r["n"]: r for r in rows if r["engine"] == engine and r["mode"] == mode}
            if len(mine) > 1:
                lo, hi = min(mine), max(mine)
                print(f"{engine} {mode}: peak at {hi} steps - peak at {lo} = "
                      f"{mine[hi]['peak_mb'] - mine[lo]['peak_mb']:+.1f} MB (goal: within 50 MB)")
        by = {(r["mode"], r["n"]): r for r in rows if r["engine"] == engine}
        for n in sizes:
            for mode in ("rec", "npy"):
                if ("bare", n) in by and (mode, n) in by:
                    cost = 1 - by[(mode, n)]["steps_per_s"] / by[("bare", n)]["steps_per_s"]
                    print(f"{engine} {n}: recording ({mode} vs bare, separate processes) costs "
                          f"{100 * cost:.1f} % of the step rate")
            if ("pair", n) in by:
                r = by[("pair", n)]
                cost = 1 - r["steps_per_s"] / r["bare_steps_per_s"]
                print(f"{engine} {n}: recording (pair: rec {r['steps_per_s']:.0f} vs bare "
                      f"{r['bare_steps_per_s']:.0f} steps/s) costs {100 * cost:.1f} % of the "
                      f"step rate (goal: at most 10 %)")
    if skipped:
        print("skipped (above --max-steps): " + ", ".join(skipped))
    return 0


if __name__ == "__main__":
    sys.exit(main())
