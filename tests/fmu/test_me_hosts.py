"""SeaPlantME under the ME hosts' own solvers, through slack and both end stops (issue 25 item 5).

fmusim's CVODE failed on SeaPlantME ("error test failed repeatedly", rtol 1e-9, t = 0.172
s of the reference input): after a time event it restarts CVODE only when the FMU reports
``valuesOfContinuousStatesChanged``, and otherwise went on from a history integrated past
the event with the inputs before it. The ME core now reports it after every event
(``sea_fmu/fmu/c/core/fmu_me.c``). Here the plant is driven by the reference input of
``tests/data/reference_fmus/SeaPlantME`` (a sine, then a 60 rad/s step: spring 2 slack
and spring 1 at its end stop) and by the same input negated (spring 1 slack, spring 2 at
its stop), in fmusim (CVODE; FMI 2.0 and 3.0) and fmpy (CVode), each compared with the
native co-simulation SeaPlant run by fmusim on the same input. OMSimulator, which runs
SSP archives, has its row in tests/cosim/test_omsimulator_ssp.py
(``test_omsimulator_runs_seaplantme_through_slack_and_both_stops``).

Tolerance: 1e-6 of each signal's range on the 1 ms grid (``tau_L``, ``phi_A``,
``omega_A``: no direct feedthrough, so no half-step shift). The co-simulation plant
integrates its substeps to near machine precision; the ME hosts' solvers run at rtol
1e-9 and locate the slack and stop crossings to their root tolerance; measured 1.4e-7
(omega_A) to 1.4e-8 (phi_A) of range. The run must also reach the stop time and pass
through both slack and end-stop modes (the FMU's ``slack`` and ``at_stop``).
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from host_tools import FMUSIM

pytestmark = [pytest.mark.hosts, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
INPUT = ROOT / "tests" / "data" / "reference_fmus" / "SeaPlantME" / "SeaPlantME_in.csv"
STOP, STEP, RTOL = 0.5, 0.001, 1e-9  # [s], [s], [-]
COMPARED = ("tau_L", "phi_A", "omega_A")
TOLERANCE = 1e-6  # of range, see the module docstring

needs_fmusim = pytest.mark.skipif(not (FMUSIM.is_file() and os.access(FMUSIM, os.X_OK)),
                                  reason=f"fmusim is not at {FMUSIM}")


def read_csv(path: Path) -> np.ndarray:
    with path.open() as f:
        rows = [r for r in csv.reader(f) if r]
    names = [h.strip().strip('"') for h in rows[0]]
    return np.array([tuple(float(x) for x in r) for r in rows[1:]],
                    dtype=[(n, float) for n in names])


def write_input(path: Path, sign: float) -> Path:
    data = read_csv(INPUT)
    data["omega_d"] *= sign
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(data.dtype.names)
        w.writerows([[repr(float(v)) for v in row] for row in data])
    return path


def on_grid(result: np.ndarray) -> np.ndarray:
    """The last row at each grid time (after the event there), the grid's rows only."""
    last = np.r_[result["time"][1:] != result["time"][:-1], True]
    result = result[last]
    n = np.round(result["time"] / STEP)
    result = result[np.abs(result["time"] - n * STEP) <= 1e-9]
    assert len(result) == round(STOP / STEP) + 1, f"{len(result)} grid rows"
    return result


def fmusim(fmu: Path, kind: str, inputs: Path, tmp: Path, extra=()) -> np.ndarray:
    out = tmp / f"{fmu.stem}-{kind}.csv"
    local = tmp / f"{kind}-{fmu.parent.name}-{fmu.name}"
    shutil.copyfile(fmu, local)
    cmd = [str(FMUSIM), "--interface-type", kind, "--stop-time", repr(STOP),
           "--output-interval", repr(STEP), "--tolerance", repr(RTOL), "--input-file",
           str(inputs), "--output-file", str(out), *extra, str(local)]
    # a native FMU over 500 steps: seconds; no timeout a busy machine could trip
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)
    log = run.stdout + run.stderr
    assert run.returncode == 0 and "ERROR" not in log, log[-3000:]
    return read_csv(out)


def compare(result: np.ndarray, cs: np.ndarray, host: str) -> None:
    for name in COMPARED:
        scale = np.ptp(cs[name])
        err = np.max(np.abs(result[name] - cs[name])) / scale
        assert err <= TOLERANCE, f"{host}: {name} off by {err:.2e} of range"


@pytest.fixture(scope="module")
def fmus() -> dict[str, Path]:
    from sea_fmu.fmu.native import build_native_fmus
    from sea_fmu.fmu.native3 import build_me_fmus

    out = {f"me{v}": p for v, p in build_me_fmus(versions=["2.0", "3.0"]).items()}
    out["cs"] = build_native_fmus(names=["SeaPlant"])["SeaPlant"]
    return out


@pytest.fixture(scope="module", params=[1.0, -1.0], ids=["spring1-stop", "spring2-stop"])
def case(request, fmus, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("me-hosts")
    inputs = write_input(tmp / "in.csv", request.param)
    if not (FMUSIM.is_file() and os.access(FMUSIM, os.X_OK)):
        pytest.skip(f"fmusim is not at {FMUSIM} (it runs the co-simulation reference)")
    cs = fmusim(fmus["cs"], "cs", inputs, tmp)
    return request.param, inputs, cs, tmp


@needs_fmusim
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmusim_cvode_runs_seaplantme_through_slack_and_the_stop(fmus, case, version):
    sign, inputs, cs, tmp = case
    extra = ["--solver", "cvode", "--output-variable", "tau_L", "--output-variable", "phi_A",
             "--output-variable", "omega_A", "--output-variable", "slack",
             "--output-variable", "at_stop"]
    result = fmusim(fmus[f"me{version}"], "me", inputs, tmp, extra)
    assert result["time"][-1] == pytest.approx(STOP)
    stopped, slack = (1, 2) if sign > 0 else (2, 1)
    assert stopped in set(result["at_stop"]) and slack in set(result["slack"])
    compare(on_grid(result), on_grid(cs), f"fmusim CVODE (FMI {version})")


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmpy_cvode_runs_seaplantme_through_slack_and_the_stop(fmus, case, version):
    from fmpy import simulate_fmu

    sign, inputs, cs, _ = case
    result = simulate_fmu(str(fmus[f"me{version}"]), stop_time=STOP, step_size=STEP,
                          output_interval=STEP, relative_tolerance=RTOL,
                          fmi_type="ModelExchange", solver="CVode", input=read_csv(inputs),
                          output=[*COMPARED, "slack", "at_stop"])
    stopped, slack = (1, 2) if sign > 0 else (2, 1)
    assert stopped in set(result["at_stop"]) and slack in set(result["slack"])
    compare(on_grid(result), on_grid(cs), f"fmpy CVode (FMI {version})")
