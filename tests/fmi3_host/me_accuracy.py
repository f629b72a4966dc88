"""Print how far the ME plant (SeaPlantME) is from the co-simulation SeaPlant, per solver.

Run: ``.venv/bin/python tests/fmi3_host/me_accuracy.py`` (a few tens of seconds). The
cases and the loop are those of tests/fmu/test_model_exchange.py (imported from it), so the
tolerances stated there and in docs/fmi3_and_me.md come from this table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(TESTS / "fmu"), str(TESTS)]  # the test module and its helpers

import test_model_exchange as t  # noqa: E402

from sea_fmu.fmu import native, native3  # noqa: E402


def main() -> None:
    fmus = {"cs": native.build_native_fmus(), "me": native3.build_me_fmus()}
    solvers = {"cvode": t.CVODE, "rk4": t.RK4, "euler": t.EULER}
    print(f"{'case':28s} {'solver':6s} {'max|dtau_L| [N.m]':>18s} {'peak [N.m]':>11s} "
          f"{'state events':>12s} {'flags equal':>11s} {'time [s]':>8s}")
    for case, params, sources in t.CLOSED:
        ref = t.closed_loop(t._Inst(fmus["cs"]["SeaPlant"], "plant"),
                            t._Inst(fmus["cs"]["SeaController"], "controller"), params,
                            sources, 1000)
        for name, settings in solvers.items():
            start = time.perf_counter()
            plant = t._Inst(fmus["me"]["3.0"], "plant", settings)
            got = t.closed_loop(plant, t._Inst(fmus["cs"]["SeaController"], "controller"),
                                params, sources, 1000)
            _row(case + " (1 s)", name, ref, got, plant, time.perf_counter() - start)
    for case, params, amp, freq, tau_h, n in t.CROSSING:
        ref = t.open_loop(t._Inst(fmus["cs"]["SeaPlant"], "plant"), params, n, amp, freq, tau_h)
        for name, settings in solvers.items():
            start = time.perf_counter()
            plant = t._Inst(fmus["me"]["3.0"], "plant", settings)
            got = t.open_loop(plant, params, n, amp, freq, tau_h)
            _row(f"{case} ({n * t.H:g} s)", name, ref, got, plant, time.perf_counter() - start)


def _row(case, solver, ref, got, plant, seconds) -> None:
    slack, stop = t.PLANT_OUT.index("slack"), t.PLANT_OUT.index("at_stop")
    flags = np.array_equal(ref[:, [slack, stop]], got[:, [slack, stop]])
    print(f"{case:28s} {solver:6s} {np.max(np.abs(got[:, 0] - ref[:, 0])):18.3g} "
          f"{np.max(np.abs(ref[:, 0])):11.3g} {plant.fmu.state_events:12d} {str(flags):>11s} "
          f"{seconds:8.2f}")


if __name__ == "__main__":
    main()
