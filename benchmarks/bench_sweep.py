"""Sweep throughput: runs per second of ``sea-fmu sweep scenarios/robustness.yaml --native``
with 2 workers, start-up included (goal: >= 1,000 runs/s on this 2-core machine).

The sweep: the plant's J_A, b_f, K_s, K_pv, K_iv +-20 % (Latin hypercube, 512 samples),
two variants per sample, 1,024 runs of the 5 s Fig. 9 loop (5,000 steps of 1 ms),
native FMUs, the compiled loop. Cases, each repeated ``--repeat`` times after a
warm-up (which also builds the FMUs if the cache lacks them), min and median printed:

* **command** (the goal's figure): ``sea-fmu sweep scenarios/robustness.yaml --native
  --workers 2 --no-plots --out TMP`` as a new process, timed from outside: the
  interpreter, the imports, the checks of the scenario and its samples, starting the
  workers, every run, the journal, the table and ``sweep.json`` (the figures are
  optional and come after the table: ``--no-plots``). Rows / wall time; the CPU time
  of the command and its workers per run.
* **start-up**: a new process that imports what the command imports and checks the
  scenario (:func:`sea_fmu.sweep.spec.load_sweep`), then exits: what comes before
  the first run.
* **run_sweep**: :func:`sea_fmu.sweep.run.run_sweep` in this process (the scenario
  checked already): starting the workers, the runs, the journal, the table; the time
  to the first row too.
* **one process**: the runs one after the other in this process
  (:func:`sea_fmu.sweep.adapter.run_sample`, no pool), CPU per run, and the compiled
  loop alone on the same plan (no metrics, no plan): what two idle cores would give
  (``2 / CPU per run``) bounds the sweep.
* **ceiling**: the sweep's runs with no Python at all, as ``--workers`` processes at
  once, each given an equal share of the runs (the variants in turn, nominal
  parameters, the scenario's reference, noise and step), timed from outside:
  the two native FMUs in the C host ``tests/c_host/sea_host.c`` (FMI calls,
  instantiation and initialisation per run, no metrics, no record), and their
  models alone (``benchmarks/c/model_loop.c``: ``sea_controller_step`` and
  ``sea_plant_step`` called directly, no FMI). The first is what the FMUs
  cost in a host that does nothing else (the C host's own share, its sine and
  its reads, is about 15 % of it); the second is the arithmetic of the models.

The machine is shared: the load average (1 min) is printed before and after each
case; a figure is of its moment. Run: ``.venv/bin/python benchmarks/bench_sweep.py
[--repeat 5] [--workers 2] [--samples N]``.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "robustness.yaml"
GOAL = 1000.0  # runs/s, native, 2 workers, start-up included


def _load() -> str:
    return f"{os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else "?"


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _stats(values: list[float]) -> str:
    return f"min {min(values):7.1f}  median {statistics.median(values):7.1f}"


def _command_line(path: Path, out: Path, workers: int) -> list[str]:
    exe = Path(sys.executable).with_name("sea-fmu")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sea_fmu.cli.app"]
    return cmd + ["sweep", str(path), "--native", "--workers", str(workers), "--no-plots",
                  "--out", str(out)]


def command(path: Path, tmp: Path, workers: int) -> dict:
    """One ``sea-fmu sweep`` as a new process: wall, rows, CPU (it and its workers)."""
    out = tmp / "cmd"
    shutil.rmtree(out, ignore_errors=True)
    cpu0 = _children_cpu()
    t0 = time.perf_counter()
    proc = subprocess.run(_command_line(path, out, workers), capture_output=True,
                          text=True, check=True)
    wall = time.perf_counter() - t0
    cpu = _children_cpu() - cpu0
    rows = sum(1 for _ in open(out / "sweep.csv")) - 1
    m = re.search(r"run now in ([\d.]+) s", proc.stdout)
    shutil.rmtree(out)
    return {"wall": wall, "rows": rows, "rate": rows / wall, "cpu_run": cpu / rows,
            "runs_phase": float(m.group(1)) if m else float("nan")}


STARTUP = """\
import sys, time
t0 = time.perf_counter()
try:  # as sea-fmu sweep does (before numpy loads)
    from sea_fmu.sweep.threads import one_thread
    one_thread()
except ImportError:  # a sea-fmu from before it
    pass
from sea_fmu.sweep.run import LocalExecutor, run_sweep
from sea_fmu.sweep.spec import load_sweep
t1 = time.perf_counter()
sweep = load_sweep(sys.argv[1], native=True)
print(t1 - t0, time.perf_counter() - t1)
"""


def startup(path: Path) -> dict:
    """Imports and checks in a new process (what ``sea-fmu sweep`` does before a run)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", STARTUP, str(path)], capture_output=True,
                          text=True, check=True)
    imports, checks = map(float, proc.stdout.split())
    return {"wall": time.perf_counter() - t0, "imports": imports, "checks": checks}


def in_process(sweep, executor, out: Path) -> dict:
    from sea_fmu.sweep.run import run_sweep

    stamps: list[float] = []
    t0 = time.perf_counter()
    run_sweep(sweep, out, executor, progress=False, plots=False,
              on_row=lambda row: stamps.append(time.perf_counter()))
    wall = time.perf_counter() - t0
    shutil.rmtree(out)
    return {"rate": len(stamps) / wall, "wall": wall, "first": stamps[0] - t0}


def one_process(sweep, n: int) -> tuple[float, float]:
    """CPU ms per run: the sweep's runs in this process, and the compiled loop alone."""
    from sea_fmu.cosim import compiled, record, runner
    from sea_fmu.sweep import adapter

    prep = sweep.prepared
    jobs = [(i, v) for i in range(sweep.n_samples) for v in sweep.variants][:n]
    adapter.run_sample(prep, sweep.overrides(0), sweep.variants[0])  # warm-up
    c0 = time.process_time()
    for i, v in jobs:
        adapter.run_sample(prep, sweep.overrides(i), v)
    runs = (time.process_time() - c0) / len(jobs)
    plan = compiled.compiled_plan(runner.build_master(prep.scenario, prep.infos, prep.runs[0]))
    compiled.run_compiled(plan)
    c0 = time.process_time()
    for _ in range(n):
        compiled.run_compiled(plan, sink=record.NullSink())
    return 1e3 * runs, 1e3 * (time.process_time() - c0) / n


def _c_programs(tmp: Path) -> tuple[Path, Path, dict[str, Path]]:
    """The C host, the model loop and the extracted native FMUs, built in ``tmp`` (the C
    host and its FMU layout by the tests' own helpers, ``tests/c_host/hosting.py``)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from c_host.hosting import compile_host, unzip_fmus

    from sea_fmu.fmu import builder
    from sea_fmu.fmu.native import build_native_fmus

    host, loop = compile_host(tmp / "sea_host"), tmp / "model_loop"
    model = builder.c_source_root() / "model"
    flags = [f for f in builder.CFLAGS if f not in ("-shared", "-fPIC", "-fvisibility=hidden")]
    subprocess.run([*os.environ.get("CC", "cc").split(), *flags, *builder.c_include_flags(),
                    str(ROOT / "benchmarks" / "c" / "model_loop.c"),
                    *(str(model / f"{n}.c") for n in MODEL_SOURCES), "-o", str(loop), "-lm"],
                   check=True)
    fmus = build_native_fmus(tmp / "fmus", names=("SeaPlant", "SeaController"))
    root = unzip_fmus(dict(fmus), tmp / "extracted")
    return host, loop, {name: root / name for name in fmus}


#: The model sources ``model_loop.c`` links (the controller with its synthesis, the plant).
MODEL_SOURCES = ("sea_controller_model", "sea_synthesis", "poly", "sea_linalg",
                 "sea_plant_model")


def _ceiling_args(sweep) -> list[list[str]]:
    """``key=value`` arguments of each variant's nominal run, for both C programs."""
    from sea_fmu.core import interface

    sc = sweep.prepared.scenario
    src = sc.sources["controller.tau_ref"]
    common = [f"stop={sc.time.stop - sc.time.start!r}", f"h={sc.time.step!r}",
              f"tau_amp={src.amplitude!r}", f"tau_f0={src.frequency!r}"]
    starts = {}
    for inst, model in (("controller", "SeaController"), ("plant", "SeaPlant")):
        starts[inst] = {v.name: v.start for v in interface.variables(model)
                        if v.causality == "parameter"}
        starts[inst].update(sc.instances[inst].parameters)
    out = []
    for run in sweep.prepared.runs:
        args = list(common)
        for inst, values in starts.items():
            mine = dict(values)
            mine.update({name: v for (i, name), v in run.overrides.items() if i == inst})
            args += [f"{inst[0]}.{k}={float(v)!r}" for k, v in mine.items()]
        out.append(args)
    return out


def ceiling(programs, sweep, workers: int) -> dict:
    """Runs/s of the sweep's runs with no Python: the FMUs in the C host, the models alone
    (``programs``: from :func:`_c_programs`)."""
    host, loop, dirs = programs
    variants = _ceiling_args(sweep)
    share = [sweep.n_runs // workers + (k < sweep.n_runs % workers) for k in range(workers)]
    cases = {"fmus": [str(host), f"plant={dirs['SeaPlant']}",
                      f"controller={dirs['SeaController']}", "tau_ref=sine"],
             "models": [str(loop)]}
    count = {"fmus": "bench", "models": "runs"}
    out = {}
    for case, command in cases.items():
        t0 = time.perf_counter()
        procs = [subprocess.Popen([*command, *variants[k % len(variants)],
                                   f"{count[case]}={share[k]}"], stdout=subprocess.PIPE)
                 for k in range(workers)]
        for proc in procs:
            proc.communicate()
            if proc.returncode != 0:
                raise SystemExit(f"{case}: {command[0]} exited with {proc.returncode}")
        wall = time.perf_counter() - t0
        out[case] = {"wall": wall, "rate": sweep.n_runs / wall}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="counted runs of each case")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--samples", type=int, default=None,
                    help="samples of the sweep (default: the scenario's 512)")
    ap.add_argument("--scenario", type=Path, default=SCENARIO)
    args = ap.parse_args()

    try:
        from sea_fmu.sweep.threads import one_thread
    except ImportError:  # a sea-fmu from before it: the workers set theirs
        pass
    else:
        one_thread()  # as sea-fmu sweep does
    from sea_fmu.sweep.run import LocalExecutor
    from sea_fmu.sweep.spec import load_sweep

    print(f"sweep throughput: sea-fmu sweep {args.scenario.name} --native, {args.workers} "
          f"workers, {os.cpu_count()} cores, {args.repeat} counted runs per case "
          f"(min / median); load average {_load()} at the start")
    with tempfile.TemporaryDirectory(prefix="bench_sweep-") as tmp:
        tmp = Path(tmp)
        path = args.scenario
        if args.samples:  # the file's own sample count otherwise
            path = tmp / args.scenario.name
            path.write_text(re.sub(r"(\n  samples:) \d+", rf"\1 {args.samples}",
                                   args.scenario.read_text()))

        load0 = _load()
        command(path, tmp, args.workers)  # warm-up (and FMU builds)
        cmds = [command(path, tmp, args.workers) for _ in range(args.repeat)]
        n = cmds[0]["rows"]
        print(f"  command   {n} runs, new process, start-up included: runs/s "
              f"{_stats([c['rate'] for c in cmds])}; wall s "
              f"{_stats([c['wall'] for c in cmds])}; CPU per run (command and workers) "
              f"{1e3 * statistics.median(c['cpu_run'] for c in cmds):.2f} ms; its runs phase "
              f"(as it prints) {statistics.median(c['runs_phase'] for c in cmds):.2f} s "
              f"[load {load0} -> {_load()}]")

        load0 = _load()
        starts = [startup(path) for _ in range(args.repeat)]
        print(f"  start-up  imports + checks in a new process: wall s "
              f"{_stats([s['wall'] for s in starts])} (imports "
              f"{statistics.median(s['imports'] for s in starts):.2f} s, checks "
              f"{statistics.median(s['checks'] for s in starts):.2f} s) [load {load0} -> "
              f"{_load()}]")

        sweep = load_sweep(path, native=True)
        load0 = _load()
        ins = [in_process(sweep, LocalExecutor(args.workers), tmp / f"in{k}")
               for k in range(args.repeat)]
        print(f"  run_sweep in this process (workers started, runs, journal, table): runs/s "
              f"{_stats([r['rate'] for r in ins])}; first row after "
              f"{statistics.median(r['first'] for r in ins):.2f} s [load {load0} -> "
              f"{_load()}]")

        load0 = _load()
        per_run, loop = one_process(sweep, min(200, sweep.n_runs))
        print(f"  one process: CPU per run {per_run:.2f} ms (plan, loop, metrics), the "
              f"compiled loop alone {loop:.2f} ms: {args.workers} idle cores would give "
              f"{args.workers * 1e3 / per_run:.0f} runs/s ({args.workers * 1e3 / loop:.0f} "
              f"for the loop alone) [load {load0} -> {_load()}]")
        load0 = _load()
        programs = _c_programs(tmp)
        tops = [ceiling(programs, sweep, args.workers) for _ in range(args.repeat)]
        print(f"  ceiling   no Python, {args.workers} processes, {sweep.n_runs} runs: the two "
              f"FMUs in the C host runs/s {_stats([t['fmus']['rate'] for t in tops])}; the "
              f"models alone (no FMI) runs/s {_stats([t['models']['rate'] for t in tops])} "
              f"[load {load0} -> {_load()}]")
    best = statistics.median(c["rate"] for c in cmds)
    print(f"goal: >= {GOAL:g} runs/s, the command with {args.workers} workers, start-up "
          f"included: median {best:.1f} runs/s -> {'met' if best >= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
