"""How long the native SeaController takes to design itself.

Rows, each the best of ``--repeat`` runs:

* ``C synthesis``: one call of ``sea_synthesise`` (sea_fmu/fmu/native_src/sea_synthesis.c),
  everything the FMU designs when it leaves initialisation (H2 2-DOF or PI, the
  compensator, the velocity filter, their discretisation, the anti-windup form), timed
  in C over ``--calls`` calls by ``tests/c_synth/synth_driver.c`` built with the FMU's
  flags (``-O2``), for Table 1 and other designs;
* ``FMU re-initialisation``: what a host does to retune the native FMU between runs,
  ``fmi2Reset``, ``fmi2SetReal`` of ``rho``, ``fmi2SetupExperiment``,
  ``fmi2EnterInitializationMode``, ``fmi2ExitInitializationMode`` (the synthesis and
  the parameter checks), through fmpy's ctypes calls;
* ``Python core``: :class:`sea_fmu.core.controller.SeaControllerModel` for the same
  parameters (what the pythonfmu controller does), for comparison.

Goal: one synthesis in the C FMU under 1 ms on this machine, so a host can retune
between steps. The machine's other load shows in the numbers.

Run: ``python benchmarks/bench_native_synthesis.py [--calls 2000] [--repeat 5]``. Not a test.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

from sea_fmu.core import interface
from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.fmu.native import CFLAGS, build_native_fmus, native_source_dir

ROOT = Path(__file__).resolve().parents[1]
DRIVER = ROOT / "tests" / "c_synth" / "synth_driver.c"
SOURCES = ("sea_synthesis.c", "poly.c", "sea_linalg.c")
ORDER = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max", "rho", "lam", "k", "Kp", "Ki", "Ts",
         "T_f", "compensator_cutoff_hz", "I_d", "T_d")
CODES = ("structure", "compensator_kind", "method", "pade_order")
DEFAULTS = {v.name: v.start for v in interface.variables("SeaController")
            if v.causality == "parameter"}
DESIGNS = {
    "Table 1, 2-DOF, Tustin, C_L = G2": {},
    "Table 1, 2-DOF, ZOH, inverse C_L": {"method": 1, "compensator_kind": 1},
    "Table 1, PI, Tustin": {"structure": 1},
    "T_d = 1.5 ms, Pade order 2, 2-DOF": {"T_d": 1.5e-3},
    "T_d = 20 ms, Pade order 4, 2-DOF, ZOH": {"T_d": 0.02, "pade_order": 4, "method": 1},
}
GOAL = 1e-3  # [s]


def _driver(folder: Path) -> Path:
    src = native_source_dir()
    exe = folder / "synth_driver"
    cc = os.environ.get("CC", "cc").split()
    flags = [f for f in CFLAGS if f not in ("-shared", "-fPIC", "-fvisibility=hidden")]
    subprocess.run([*cc, *flags, "-I", str(src), str(DRIVER), *(str(src / s) for s in SOURCES),
                    "-o", str(exe), "-lm"], check=True)
    return exe


def c_synthesis(exe: Path, values: dict, calls: int, repeat: int) -> float:
    """Seconds per C synthesis (CPU time in the driver), best of ``repeat``."""
    args = " ".join([*(repr(float(values[n])) for n in ORDER), *(str(int(values[n]))
                                                                  for n in CODES)])
    request = "".join(f"bench {calls} {args}\n" for _ in range(repeat))
    out = subprocess.run([str(exe)], input=request, capture_output=True, text=True, check=True)
    times = [float(line.split()[1]) for line in out.stdout.splitlines()
             if line.startswith("seconds_per_synthesis")]
    return min(times)


def fmu_reinitialisation(path: Path, calls: int, repeat: int) -> float:
    """Seconds per reset + set rho + initialisation of the native FMU, best of ``repeat``."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for i in range(calls):
            fmu.reset()
            fmu.setReal([vr["rho"]], [4e-4 + 1e-7 * i])
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        best = min(best, (time.perf_counter() - t0) / calls)
    fmu.terminate()
    fmu.freeInstance()
    return best


def python_core(values: dict, calls: int, repeat: int) -> float:
    best = float("inf")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(calls):
                SeaControllerModel(ControllerConfig.from_values(values))
            best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000, help="syntheses per timing")
    parser.add_argument("--repeat", type=int, default=5, help="timings; the best is shown")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        exe = _driver(Path(tmp))
        fmu = build_native_fmus(Path(tmp) / "fmus", names=["SeaController"])["SeaController"]
        print(f"{'design':42s} {'C synthesis':>14s} {'Python core':>14s}")
        worst = 0.0
        for label, change in DESIGNS.items():
            values = DEFAULTS | change
            c = c_synthesis(exe, values, args.calls, args.repeat)
            py = python_core(values, max(1, args.calls // 50), args.repeat)
            worst = max(worst, c)
            print(f"{label:42s} {c * 1e6:11.1f} us {py * 1e6:11.1f} us")
        reinit = fmu_reinitialisation(fmu, max(1, args.calls // 4), args.repeat)
        print(f"{'FMU re-initialisation (reset, set rho, init)':42s} {reinit * 1e6:11.1f} us")
    verdict = "met" if max(worst, reinit) < GOAL else "NOT met"
    print(f"goal: one synthesis in the C FMU < {GOAL * 1e3:g} ms: {verdict} (slowest C "
          f"synthesis {worst * 1e6:.1f} us, FMU re-initialisation {reinit * 1e6:.1f} us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
