"""OpenModelica's OMSimulator runs a closed loop of native FMUs without an algebraic loop.

The native FMUs declare in ``ModelStructure`` which inputs each output
depends on at the same instant (:attr:`sea_fmu.core.interface.Model.feedthrough`): none
for SeaPlant's and SeaController's outputs (they change in doStep only), ``phi_L`` and
``omega_L`` for HumanArm's ``tau_h``. The impedance loop below (controller -> plant <->
arm, plant -> controller, load_mode 2) then has no cycle of direct feedthrough, and
OMSimulator (``../shared/tools/omsimulator/bin/OMSimulator``, its CLI on an SSP whose
SSD carries OMSimulator's own ``org.openmodelica`` annotation; skipped with the reason
where absent) runs it without its "Alg. loop" message. The same archive with the
``dependencies`` attributes removed from the model descriptions (every output then
depends on every input) makes OMSimulator report one: the check sees the declarations.
"""

from __future__ import annotations

import csv
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from host_tools import OMS
from oms_ssp import write_ssp

ROOT = Path(__file__).resolve().parents[2]
STOP = 0.5  # [s]
LOOP_MESSAGE = re.compile(r"alg(ebraic|\.) loop", re.IGNORECASE)

pytestmark = pytest.mark.skipif(not OMS.is_file(), reason=f"OMSimulator not found at {OMS} "
                                "(../shared/tools/omsimulator, see ../shared/tools/README.md)")
pytestmark = [pytestmark, pytest.mark.hosts, pytest.mark.slow]

#: component -> (FMU, {connector: kind}, {parameter: (SSV type, value)})
COMPONENTS = {
    "controller": ("SeaController", {"tau_meas": "input", "phi_L_meas": "input",
                                     "omega_d": "output"}, {"mode": ("Integer", 1)}),
    "plant": ("SeaPlant", {"omega_d": "input", "tau_h": "input", "tau_L_meas": "output",
                           "phi_L": "output", "omega_L": "output", "tau_L": "output"},
              {"load_mode": ("Integer", 2)}),
    "arm": ("HumanArm", {"phi_L": "input", "omega_L": "input", "tau_h": "output"},
            {"amplitude": ("Real", 0.2)}),
}
CONNECTIONS = (("controller", "omega_d", "plant", "omega_d"),
               ("plant", "tau_L_meas", "controller", "tau_meas"),
               ("plant", "phi_L", "controller", "phi_L_meas"),
               ("plant", "phi_L", "arm", "phi_L"),
               ("plant", "omega_L", "arm", "omega_L"),
               ("arm", "tau_h", "plant", "tau_h"))

def run_oms(ssp: Path) -> tuple[subprocess.CompletedProcess, Path]:
    result = ssp.with_suffix(".csv")
    # generous: the run itself takes well under a second; the FMUs are extracted first
    run = subprocess.run([str(OMS), ssp.name, f"--stopTime={STOP}", f"--resultFile={result.name}",
                          f"--tempDir={ssp.parent}"], cwd=ssp.parent, capture_output=True,
                         text=True, timeout=600)
    return run, result


@pytest.fixture(scope="module")
def fmus() -> dict[str, Path]:
    from sea_fmu.fmu.native import build_native_fmus

    return build_native_fmus()


def test_omsimulator_runs_the_native_impedance_loop_without_an_algebraic_loop(fmus, tmp_path):
    run, result = run_oms(write_ssp(tmp_path / "loop.ssp", fmus, COMPONENTS, CONNECTIONS, STOP))
    log = run.stdout + run.stderr
    assert run.returncode == 0, log
    assert not LOOP_MESSAGE.search(log), log
    assert not re.search(r"^error:", log, re.MULTILINE), log
    with result.open() as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"') for h in rows[0]]
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    assert data[-1, header.index("time")] == pytest.approx(STOP)
    # the loop did something: the arm moved the handle, the spring saw torque
    assert np.max(np.abs(data[:, header.index("loop.root.plant.phi_L")])) > 1e-3
    assert np.max(np.abs(data[:, header.index("loop.root.plant.tau_L")])) > 1e-5
    assert np.all(np.isfinite(data))


def test_without_the_declared_dependencies_omsimulator_sees_an_algebraic_loop(fmus, tmp_path):
    """The negative control: what the test above checks is what the FMUs declare."""
    run, _ = run_oms(write_ssp(tmp_path / "loop.ssp", fmus, COMPONENTS, CONNECTIONS, STOP,
                                 declared=False))
    assert LOOP_MESSAGE.search(run.stdout + run.stderr), run.stdout + run.stderr
