"""Closed-loop steps/s: native (C) vs pythonfmu FMUs, in fmpy and in a C host.

The closed loop is SeaController + SeaPlant, load fixed, 2-DOF, torque reference
0.033 N.m at 2 Hz (paper Fig. 9), h = 1 ms, noise off. One closed-loop step is
one controller step plus one plant step (10 RK4 substeps) with the signals
exchanged. Figures:

* fmpy, preallocated: the same plain fmpy ``FMU2Slave`` loop for both kinds of
  FMU, calling ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` through fmpy with
  ctypes buffers allocated once (what a lean master does).
* fmpy, list API: the same loop through ``setReal``/``getReal`` with Python lists.
* sea_fmu master: :class:`sea_fmu.cosim.master.Master`, if present.
* C host: ``tests/c_host/sea_host.c`` (no Python in the process), native only.
* core models: microseconds per ``SeaPlantModel.step`` (each load mode) and per
  ``SeaControllerModel.step`` in plain Python (what the pythonfmu FMUs run per step,
  with their finiteness and range checks), best of ``--repeats``.

Goals: native >= 5x pythonfmu in the fmpy loop; >= 1,000,000 closed-loop
steps/s in the C host. Run: ``python benchmarks/bench_native.py [--seconds S]``.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

from sea_fmu.fmu.build import build_fmus
from sea_fmu.fmu.native import build_native_fmus, header_dir

H = 1e-3
ROOT = Path(__file__).resolve().parents[1]
PLANT_OUT = ("tau_L_meas", "phi_L")


def _load(path: Path, name: str):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def fmpy_loop(paths: dict, n_steps: int, lists: bool) -> float:
    """Closed-loop steps/s of ``n_steps`` steps in a plain fmpy FMU2Slave loop."""
    plant, pv = _load(paths["SeaPlant"], "plant")
    ctrl, cv = _load(paths["SeaController"], "controller")
    w = 2.0 * math.pi * 2.0
    if lists:
        c_in = [cv["tau_ref"], cv["tau_meas"], cv["phi_L_meas"]]
        c_out, p_in = [cv["omega_d"]], [pv["omega_d"]]
        p_out = [pv[n] for n in PLANT_OUT]
        y = plant.getReal(p_out)
        t0 = time.perf_counter()
        for k in range(n_steps):
            t = k * H
            ctrl.setReal(c_in, [0.033 * math.sin(w * t), y[0], y[1]])
            ctrl.doStep(t, H)
            plant.setReal(p_in, ctrl.getReal(c_out))
            plant.doStep(t, H)
            y = plant.getReal(p_out)
        elapsed = time.perf_counter() - t0
    else:
        c_in = (fmi2ValueReference * 3)(cv["tau_ref"], cv["tau_meas"], cv["phi_L_meas"])
        c_out = (fmi2ValueReference * 1)(cv["omega_d"])
        p_in = (fmi2ValueReference * 1)(pv["omega_d"])
        p_out = (fmi2ValueReference * 2)(*(pv[n] for n in PLANT_OUT))
        cin, u, y = (fmi2Real * 3)(), (fmi2Real * 1)(), (fmi2Real * 2)()
        cc, pc = ctrl.component, plant.component
        c_set, c_step, c_get = ctrl.fmi2SetReal, ctrl.fmi2DoStep, ctrl.fmi2GetReal
        p_set, p_step, p_get = plant.fmi2SetReal, plant.fmi2DoStep, plant.fmi2GetReal
        p_get(pc, p_out, 2, y)
        t0 = time.perf_counter()
        for k in range(n_steps):
            t = k * H
            cin[0] = 0.033 * math.sin(w * t)
            cin[1] = y[0]
            cin[2] = y[1]
            c_set(cc, c_in, 3, cin)
            c_step(cc, t, H, 1)
            c_get(cc, c_out, 1, u)
            p_set(pc, p_in, 1, u)
            p_step(pc, t, H, 1)
            p_get(pc, p_out, 2, y)
        elapsed = time.perf_counter() - t0
    for f in (ctrl, plant):
        f.terminate()
        f.freeInstance()
    return n_steps / elapsed


def master_loop(paths: dict, stop: float) -> float | None:
    """Closed-loop steps/s in sea_fmu's Master (None if it is not available)."""
    try:
        from sea_fmu.core.sources import Sine
        from sea_fmu.cosim.master import Connection, InstanceConfig, Master
    except ImportError:
        return None
    m = Master([InstanceConfig("ctrl", paths["SeaController"]),
                InstanceConfig("plant", paths["SeaPlant"])],
               [Connection(("ctrl", "omega_d"), ("plant", "omega_d")),
                Connection(("plant", "tau_L_meas"), ("ctrl", "tau_meas")),
                Connection(("plant", "phi_L"), ("ctrl", "phi_L_meas"))],
               sources={("ctrl", "tau_ref"): Sine(0.033, 2.0)},
               record=[("plant", "tau_L")], start=0.0, stop=stop, step=H)
    t0 = time.perf_counter()
    m.run()
    return round(stop / H) / (time.perf_counter() - t0)


def c_host(native: dict, work: Path, repeats: int) -> float:
    """Closed-loop steps/s of the C host's timing mode (1 s runs, ``repeats`` times)."""
    dirs = {}
    for name in ("SeaPlant", "SeaController"):
        dirs[name] = work / name
        with zipfile.ZipFile(native[name]) as z:
            z.extractall(dirs[name])
        os.chmod(dirs[name] / "binaries" / "linux64" / f"{name}.so", 0o755)
    exe = work / "sea_host"
    cc = os.environ.get("CC", "cc").split()
    subprocess.run([*cc, "-std=c99", "-O2", "-I", str(header_dir("2.0")),
                    str(ROOT / "tests" / "c_host" / "sea_host.c"), "-o", str(exe), "-ldl",
                    "-lm"], check=True)
    out = subprocess.run([str(exe), f"plant={dirs['SeaPlant']}",
                          f"controller={dirs['SeaController']}", "tau_ref=sine", "stop=1",
                          f"bench={repeats}"], check=True, capture_output=True,
                         text=True).stdout
    print(out.strip().replace("\n", "; "))
    line = [s for s in out.splitlines() if s.startswith("closed-loop steps/s:")][0]
    return float(line.split(":")[1])


def core_steps(n_steps: int, repeats: int) -> dict[str, float]:
    """Microseconds per step of the core plant (each load mode) and controller."""
    from sea_fmu.core.controller import SeaControllerModel
    from sea_fmu.core.plant import LoadMode, SeaPlantModel

    w = 2.0 * math.pi * 2.0
    out = {}
    for mode in LoadMode:
        plant = SeaPlantModel(load_mode=mode)
        best = math.inf
        for _ in range(repeats):
            plant.reset()
            t0 = time.perf_counter()
            for k in range(n_steps):
                plant.step(k * H, H, math.sin(w * k * H), 0.01 * math.sin(w * k * H), 0.0)
            best = min(best, time.perf_counter() - t0)
        out[f"SeaPlantModel.step, load_mode {int(mode)} ({mode.name.lower()})"] = \
            1e6 * best / n_steps
    ctrl = SeaControllerModel()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(n_steps):
            ctrl.step(0.033 * math.sin(w * k * H), 0.0, 0.001, 0.0)
        best = min(best, time.perf_counter() - t0)
    out["SeaControllerModel.step (2-DOF)"] = 1e6 * best / n_steps
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0,
                        help="simulated seconds per pythonfmu run (native runs 10x longer)")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    args = parser.parse_args(argv)
    python_fmus = build_fmus()
    native = build_native_fmus()
    n_py = round(args.seconds / H)
    n_nat = 10 * n_py
    print(f"closed loop SeaController + SeaPlant, h = {H * 1e3:g} ms, "
          f"python {sys.version.split()[0]}")
    print(f"{'loop':34s} {'pythonfmu':>12s} {'native':>12s} {'ratio':>7s}")
    figures = {}
    for label, lists in (("fmpy FMU2Slave, preallocated", False),
                         ("fmpy FMU2Slave, list API", True)):
        py = max(fmpy_loop(python_fmus, n_py, lists) for _ in range(args.repeats))
        nat = max(fmpy_loop(native, n_nat, lists) for _ in range(args.repeats))
        figures[label] = (py, nat)
        print(f"{label:34s} {py:12,.0f} {nat:12,.0f} {nat / py:6.1f}x")
    py = master_loop(python_fmus, args.seconds)
    if py is not None:
        nat = max(master_loop(native, 10 * args.seconds) for _ in range(args.repeats))
        print(f"{'sea_fmu.cosim.master.Master':34s} {py:12,.0f} {nat:12,.0f} {nat / py:6.1f}x")
    with tempfile.TemporaryDirectory() as tmp:
        host = c_host(native, Path(tmp), repeats=100 * args.repeats)
    print(f"{'C host (no Python)':34s} {'-':>12s} {host:12,.0f}")
    for label, us in core_steps(n_py, args.repeats).items():
        print(f"{'core ' + label:50s} {us:8.2f} us/step")
    py, nat = figures["fmpy FMU2Slave, preallocated"]
    print(f"goal native >= 5x pythonfmu in fmpy: {nat / py:.1f}x "
          f"({'met' if nat >= 5 * py else 'NOT met'})")
    print(f"goal C host >= 1,000,000 steps/s: {host:,.0f} "
          f"({'met' if host >= 1e6 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
