"""The hardware loop's timing (a benchmark, not a test).

The Fig. 9 loop at 1 kHz (scenarios/hil_bridge.yaml, variant two_dof: native
SeaController + native SeaPlantBridge, stepped by the compiled loop) against the C rig
(``sea-fmu rig --native --fast --fig9-noise --seed 1``) on loopback:

1. real time, paced in C (``sea-fmu run --realtime``, SCHED_FIFO where permitted), for
   ``--seconds`` (60) with the other core idle, and with ``--load`` also with a
   CPU-bound process on the other core: lateness p50 / p99 / p99.9 / max and overruns
   (lateness: how late after its deadline the next step starts; the goal: p99 <=
   100 us, max <= 1 ms, 0 overruns with the other core idle);
2. without real time (the rig's fast mode, the run unpaced): bridged closed-loop steps
   per second, from two run lengths (the difference removes set-up and FMU loading; goal
   >= 50,000).

Each figure is printed with the 1-minute load average at the time, since the machine's
other work sets the lateness. ``--pin`` (default when there are 2 cores or more) puts the
run and the rig on core 0 and the load on core 1 (the "other core"); the rig runs at
SCHED_FIFO one below the run where permitted. ``--bridge python`` runs the pythonfmu
bridge instead (paced by the Python pacer, SCHED_OTHER: the comparison).

    .venv/bin/python benchmarks/bench_hil.py [--seconds 60] [--load] [--rt-priority 80]
        [--fast-seconds 20] [--bridge native|python] [--no-pin]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "hil_bridge.yaml"


def load_average() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


@contextmanager
def rig(pin: bool, priority: int):
    """``sea-fmu rig --native --fast`` on a free port: yields the port."""
    cmd = [sys.executable, "-m", "sea_fmu.cli", "rig", "--native", "--port", "0", "--fast",
           "--fig9-noise", "--seed", "1", "--timeout", "10"]
    if priority > 1 and subprocess.run(["chrt", "-f", "1", "true"],
                                       capture_output=True).returncode == 0:
        cmd = ["chrt", "-f", str(priority - 1), *cmd]
    if pin:
        cmd = ["taskset", "-c", "0", *cmd]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        port = None
        lines = []
        while port is None:
            line = proc.stdout.readline()
            if not line:
                raise SystemExit("the rig exited before listening:\n" + "".join(lines))
            lines.append(line)
            m = re.search(r"listening on udp://127\.0\.0\.1:(\d+)", line)
            if m:
                port = int(m.group(1))
        threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()
        yield port
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextmanager
def cpu_load(pin: bool):
    """A CPU-bound process (on core 1 when pinned)."""
    cmd = [sys.executable, "-c", "while True: pass"]
    if pin:
        cmd = ["taskset", "-c", "1", *cmd]
    proc = subprocess.Popen(cmd)
    try:
        yield
    finally:
        proc.kill()
        proc.wait()


def scenario(folder: Path, port: int, stop: float, native: bool) -> Path:
    doc = yaml.safe_load(SCENARIO.read_text())
    doc["time"]["stop"] = float(stop)
    doc["instances"]["plant"]["parameters"]["port"] = port
    doc["instances"]["plant"]["parameters"]["timeout"] = 5.0
    doc["instances"]["plant"]["native"] = native
    doc["instances"]["controller"]["native"] = True
    doc["variants"] = {"two_dof": doc["variants"]["two_dof"]}
    doc.pop("metrics", None)
    path = folder / f"hil_{port}_{stop:g}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def run(path: Path, realtime: bool, priority: int, status=None):
    from sea_fmu.cosim.runner import run as run_scenario

    n = 10**9
    res = run_scenario(path, write=False, plots=False, progress=False, realtime=realtime,
                       overrun_budget=min(n, 100_000), overrun_window=n,
                       rt_priority=priority, status=status)
    return res["two_dof"]


def realtime_figures(folder: Path, port: int, seconds: float, priority: int, native: bool,
                     label: str) -> None:
    got = []
    v = run(scenario(folder, port, seconds, native), True, priority,
            status=lambda line: got.append(line) if line.startswith("realtime:") else None)
    f = v.metrics["realtime"]

    def us(x):
        return f"{1e6 * x:8.1f} us"

    print(f"real time, {label}: {f['steps']} steps of 1 ms ({v.engine} loop, {f['pacer']} "
          f"pacer, {f['scheduling']}); {load_average()}")
    print(f"    lateness p50 {us(f['lateness_p50'])}  p99 {us(f['lateness_p99'])}  "
          f"p99.9 {us(f['lateness_p999'])}  max {us(f['lateness_max'])}  "
          f"overruns {f['overruns']}", flush=True)


def steps_per_second(folder: Path, port: int, seconds: float, native: bool,
                     repeat: int = 3) -> None:
    """Steps/s from the best of ``repeat`` runs of two lengths, after a warm-up run (the
    first run of a process pays for extracting and loading the FMUs)."""
    short, long_ = 1.0, max(2.0, float(seconds))
    paths = {stop: scenario(folder, port, stop, native) for stop in (0.1, short, long_)}
    run(paths[0.1], False, 0)
    best = {}
    for _ in range(repeat):
        for stop in (short, long_):
            t0 = time.perf_counter()
            v = run(paths[stop], False, 0)
            best[stop] = min(best.get(stop, math.inf), time.perf_counter() - t0)
    rate = (long_ - short) * 1000 / (best[long_] - best[short])
    print(f"fast (rig --fast, unpaced, {v.engine} loop): {rate:,.0f} bridged closed-loop "
          f"steps/s ({int(long_ * 1000)} steps in {best[long_]:.2f} s, {int(short * 1000)} "
          f"in {best[short]:.2f} s, best of {repeat}); {load_average()}", flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="paced run length [s]")
    ap.add_argument("--fast-seconds", type=float, default=20.0,
                    help="simulated time of the long unpaced run [s]")
    ap.add_argument("--load", action="store_true",
                    help="also run with a CPU-bound process on the other core")
    ap.add_argument("--rt-priority", type=int, default=80,
                    help="SCHED_FIFO priority of the paced run (0: none)")
    ap.add_argument("--bridge", choices=("native", "python"), default="native")
    ap.add_argument("--no-pin", dest="pin", action="store_false",
                    help="do not pin the run and the rig to core 0, the load to core 1")
    ap.add_argument("--skip-fast", action="store_true")
    ap.add_argument("--skip-realtime", action="store_true")
    args = ap.parse_args(argv)
    pin = args.pin and (os.cpu_count() or 1) >= 2
    native = args.bridge == "native"
    if pin:
        os.sched_setaffinity(0, {0})
    print(f"bench_hil: Fig. 9 through the {args.bridge} SeaPlantBridge and the native "
          f"controller against sea-fmu rig --native on "
          f"loopback; {os.cpu_count()} cores{', run and rig on core 0' if pin else ''}")
    with tempfile.TemporaryDirectory() as tmp, rig(pin, args.rt_priority) as port:
        folder = Path(tmp)
        if not args.skip_realtime:
            realtime_figures(folder, port, args.seconds, args.rt_priority, native,
                             "other core idle" if pin else "no load added (not pinned)")
            if args.load:
                with cpu_load(pin):
                    realtime_figures(folder, port, args.seconds, args.rt_priority, native,
                                     "CPU-bound process on the other core")
        if not args.skip_fast:
            steps_per_second(folder, port, args.fast_seconds, native)


if __name__ == "__main__":
    main()
