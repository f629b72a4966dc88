"""Closed-loop co-simulation speed at h = 1 ms: this master against libcosimpy and fmpy.ssp.

The workload is paper Fig. 9's loop: SeaController (2-DOF, Ts = 1 ms) and SeaPlant
(load fixed), the pythonfmu FMUs of ``sea-fmu build``, ``tau_ref = 0.033 sin(2 pi 2 t)``
N.m, three connections (omega_d, tau_L_meas, phi_L). Every figure is closed-loop
macro steps per second of the *stepping* (set-up and instantiation are measured
separately and subtracted), best of ``--repeat`` runs. The machine's other load
shows in the numbers: compare the rows of one run, not runs on different days.

Rows:

* ``fmpy bare loop``: a hand-written ctypes loop on fmpy's FMU2Slave with
  preallocated buffers and no checks, no recording: the floor set by the FMUs;
* ``sea_fmu.cosim.master``: Gauss-Seidel and Jacobi, recording tau_L, or every output,
  with every status and NaN check on;
* ``libcosimpy step()``: libcosim's fixed-step (Jacobi) execution stepped from
  Python, the reference set by an override manipulator each step, tau_L read
  back by a last-value observer (the same work as the master);
* ``libcosimpy simulate_until``: libcosim's own loop with a constant reference
  (its best case: no Python per step);
* ``fmpy.ssp.simulate_ssp``: the same system as an SSP archive (fmpy's
  reference SSP simulator, Jacobi, per-variable get/set);
* ``... pythonfmu's binary alone``: the bare loop and the master again on FMUs
  built without the guard library (``CC`` pointed at no compiler), so the two
  rows above them show what the guard's checks cost per closed-loop step.

Run: ``python benchmarks/bench_master.py [--seconds 10] [--repeat 3]``. Not a test.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import tempfile
import time
import zipfile
from ctypes import c_double, c_uint
from pathlib import Path

from sea_fmu.cosim.fmi import raw_functions

H = 1e-3
AMP, FREQ = 0.033, 2.0
CONNECTIONS = [("controller", "omega_d", "plant", "omega_d"),
               ("plant", "tau_L_meas", "controller", "tau_meas"),
               ("plant", "phi_L", "controller", "phi_L_meas")]


def paths() -> dict[str, Path]:
    from sea_fmu.fmu.build import build_fmus

    return build_fmus(names=["SeaPlant", "SeaController"])


def unguarded_paths(tmp: Path) -> dict[str, Path]:
    """The two FMUs built without the guard library: pythonfmu's binary alone."""
    import os
    import warnings

    from sea_fmu.fmu.build import GuardUnavailableWarning, build_fmus

    saved = os.environ.get("CC")
    os.environ["CC"] = str(tmp / "no-compiler")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GuardUnavailableWarning)
            return build_fmus(tmp / "unguarded", names=["SeaPlant", "SeaController"])
    finally:
        if saved is None:
            del os.environ["CC"]
        else:
            os.environ["CC"] = saved


def best_rate(fn, steps: int, repeat: int) -> float:
    """Best steps/s of ``fn(steps) -> loop seconds`` over ``repeat`` runs."""
    return max(steps / fn(steps) for _ in range(repeat))


# ----------------------------------------------------------------------------- master


def master_rate(p, coupling: str, record_all: bool):
    from sea_fmu.core.sources import Sine
    from sea_fmu.cosim.master import Connection, InstanceConfig, Master

    def make(n):
        return Master([InstanceConfig("controller", p["SeaController"], {"mode": 0}),
                       InstanceConfig("plant", p["SeaPlant"], {"load_mode": 0})],
                      [Connection((a, b), (c, d)) for a, b, c, d in CONNECTIONS],
                      sources={("controller", "tau_ref"): Sine(AMP, FREQ)},
                      record=None if record_all else [("plant", "tau_L")],
                      stop=n * H, step=H, coupling=coupling)

    def run(n):
        make(1).run()  # warm the model-description and extraction caches first
        t = time.perf_counter()
        make(1).run()
        setup = time.perf_counter() - t
        t = time.perf_counter()
        make(n).run()
        return time.perf_counter() - t - setup

    return run


# ----------------------------------------------------------------------------- bare fmpy


def bare_rate(p):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    def open_fmu(path, name, tmp):
        md = read_model_description(str(path))
        f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=tmp),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        return f, {v.name: v.valueReference for v in md.modelVariables}

    def run(n):
        with tempfile.TemporaryDirectory() as tmp:
            c, cv = open_fmu(p["SeaController"], "controller", tmp + "/c")
            pl, pv = open_fmu(p["SeaPlant"], "plant", tmp + "/p")
            cf, pf = raw_functions(c), raw_functions(pl)  # the one adapter of private fmpy
            cset, cdo, cget = cf.set_real, cf.do_step, cf.get_real
            pset, pdo, pget = pf.set_real, pf.do_step, pf.get_real
            cc, pc = c.component, pl.component
            cin = (c_uint * 3)(cv["tau_ref"], cv["tau_meas"], cv["phi_L_meas"])
            cinb = (c_double * 3)()
            cout, coutb = (c_uint * 1)(cv["omega_d"]), (c_double * 1)()
            pin, pinb = (c_uint * 1)(pv["omega_d"]), (c_double * 1)()
            pout = (c_uint * 3)(pv["tau_L_meas"], pv["phi_L"], pv["tau_L"])
            poutb = (c_double * 3)()
            ref = [AMP * math.sin(2 * math.pi * FREQ * k * H) for k in range(n)]
            t0 = time.perf_counter()
            for k in range(n):
                t = k * H
                cinb[0] = ref[k]
                cinb[1] = poutb[0]
                cinb[2] = poutb[1]
                cset(cc, cin, 3, cinb)
                cdo(cc, t, H, 1)
                cget(cc, cout, 1, coutb)
                pinb[0] = coutb[0]
                pset(pc, pin, 1, pinb)
                pdo(pc, t, H, 1)
                pget(pc, pout, 3, poutb)
            dt = time.perf_counter() - t0
            for f in (c, pl):
                f.terminate()
                f.freeInstance()
        return dt

    return run


# ----------------------------------------------------------------------------- libcosim


def libcosim_rate(p, stepwise: bool):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    from sea_fmu.core.interface import variable

    def vr(model, name):
        return variable(model, name)[0]

    log_output_level(CosimLogLevel.ERROR)

    def make():
        ex = CosimExecution.from_step_size(step_size=round(H * 1e9))
        idx = {"plant": ex.add_local_slave(CosimLocalSlave(str(p["SeaPlant"]), "plant")),
               "controller": ex.add_local_slave(CosimLocalSlave(str(p["SeaController"]),
                                                                "controller"))}
        model = {"plant": "SeaPlant", "controller": "SeaController"}
        for a, b, c, d in CONNECTIONS:
            ex.connect_real_variables(idx[a], vr(model[a], b), idx[c], vr(model[c], d))
        override = CosimManipulator.create_override()
        ex.add_manipulator(override)
        observer = CosimObserver.create_last_value()
        ex.add_observer(observer)
        if not stepwise:
            ex.real_initial_value(idx["controller"], vr("SeaController", "tau_ref"), AMP)
        return ex, idx, override, observer

    def run(n):
        ex, idx, override, observer = make()
        ref_vr = [vr("SeaController", "tau_ref")]
        tau_vr = [vr("SeaPlant", "tau_L")]
        if stepwise:  # one step to initialise, then time n steps from Python
            override.slave_real_values(idx["controller"], ref_vr, [0.0])
            ex.step()
            t = time.perf_counter()
            for k in range(1, n + 1):
                override.slave_real_values(idx["controller"], ref_vr,
                                           [AMP * math.sin(2 * math.pi * FREQ * k * H)])
                if not ex.step():
                    raise RuntimeError(f"libcosim step {k} failed: {ex.status()}")
                observer.last_real_values(idx["plant"], tau_vr)
        else:
            ex.simulate_until(round(H * 1e9))
            t = time.perf_counter()
            if not ex.simulate_until(round((n + 1) * H * 1e9)):
                raise RuntimeError(f"libcosim failed: {ex.status()}")
        dt = time.perf_counter() - t
        del ex
        return dt

    return run


# ----------------------------------------------------------------------------- fmpy.ssp

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="sea_loop"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">
  <ssd:System name="sea_loop">
    <ssd:Connectors>
      <ssd:Connector name="tau_ref" kind="input"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="controller" source="resources/SeaController.fmu"
                     type="application/x-fmu-sharedlibrary">
        <ssd:Connectors>
          <ssd:Connector name="tau_ref" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_meas" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="phi_L_meas" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="omega_d" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="plant" source="resources/SeaPlant.fmu"
                     type="application/x-fmu-sharedlibrary">
        <ssd:Connectors>
          <ssd:Connector name="omega_d" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_L" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_L_meas" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="phi_L" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startConnector="tau_ref" endElement="controller" endConnector="tau_ref"/>
      <ssd:Connection startElement="controller" startConnector="omega_d"
                      endElement="plant" endConnector="omega_d"/>
      <ssd:Connection startElement="plant" startConnector="tau_L_meas"
                      endElement="controller" endConnector="tau_meas"/>
      <ssd:Connection startElement="plant" startConnector="phi_L"
                      endElement="controller" endConnector="phi_L_meas"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def ssp_rate(p, tmp: Path):
    from fmpy.ssp.simulation import simulate_ssp

    ssp = tmp / "sea_loop.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", SSD)
        z.write(p["SeaController"], "resources/SeaController.fmu")
        z.write(p["SeaPlant"], "resources/SeaPlant.fmu")

    def ref(t):
        return AMP * math.sin(2 * math.pi * FREQ * t)

    def run(n):
        t = time.perf_counter()
        simulate_ssp(str(ssp), stop_time=H, step_size=H, input={"tau_ref": ref})
        setup = time.perf_counter() - t
        t = time.perf_counter()
        res = simulate_ssp(str(ssp), stop_time=n * H, step_size=H, input={"tau_ref": ref})
        dt = time.perf_counter() - t - setup
        if len(res) < n:
            raise RuntimeError(f"fmpy.ssp stopped after {len(res)} of {n} steps")
        return dt

    return run


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time per run [s]")
    ap.add_argument("--repeat", type=int, default=3, help="runs per row (best is shown)")
    args = ap.parse_args(argv)
    n = int(round(args.seconds / H))
    p = paths()
    rows = [
        ("fmpy bare loop (FMU floor, no checks)", lambda: bare_rate(p)),
        ("sea_fmu.cosim.master gauss-seidel, record tau_L", lambda: master_rate(p, "gauss-seidel",
                                                                         False)),
        ("sea_fmu.cosim.master gauss-seidel, record all outputs",
         lambda: master_rate(p, "gauss-seidel", True)),
        ("sea_fmu.cosim.master jacobi, record tau_L", lambda: master_rate(p, "jacobi", False)),
        ("libcosimpy step() + override + observer (jacobi)", lambda: libcosim_rate(p, True)),
        ("libcosimpy simulate_until, constant ref (jacobi)", lambda: libcosim_rate(p, False)),
    ]
    print(f"closed-loop SeaController + SeaPlant, h = {H * 1e3:g} ms, {n} steps per run, "
          f"best of {args.repeat}; Python {platform.python_version()} on {platform.machine()}")
    print(f"{'':52s} {'steps/s':>9s}  {'x realtime':>10s}")
    with tempfile.TemporaryDirectory() as tmp:
        rows.append(("fmpy.ssp.simulate_ssp (jacobi)", lambda: ssp_rate(p, Path(tmp))))
        bare = unguarded_paths(Path(tmp))
        rows += [("fmpy bare loop, pythonfmu's binary alone", lambda: bare_rate(bare)),
                 ("master gauss-seidel tau_L, pythonfmu's binary alone",
                  lambda: master_rate(bare, "gauss-seidel", False))]
        for label, factory in rows:
            try:
                rate = best_rate(factory(), n, args.repeat)
                print(f"{label:52s} {rate:9.0f}  {rate * H:10.2f}")
            except Exception as exc:  # a missing optional tool is reported, not fatal
                print(f"{label:52s} {'n/a':>9s}  ({type(exc).__name__}: {exc})")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
