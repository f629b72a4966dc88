"""A native model is one C file and its row in sea_fmu.core.interface.

The test adds, in the test alone, a first-order lag ``T x' = u - x, y = x`` (one
parameter, one input, one output, one continuous state): the C file below, written to a
temporary folder, and a :class:`~sea_fmu.core.interface.Model` row with its
:class:`~sea_fmu.core.interface.NativeC` (co-simulation and model exchange). The one
builder (:func:`sea_fmu.fmu.builder.build_fmu`) makes it an FMI 2.0 and an FMI 3.0 FMU
with nothing else written for it; both pass ``fmpy validate`` and simulate in fmpy and in
Reference-FMUs' ``fmusim`` (``../shared/tools/fmusim/fmusim``, skipped with the reason
where absent), co-simulation and model exchange, and give the closed form of a unit step,
``y = 1 - exp(-t / T)``: to rounding in co-simulation (the C file steps the exact
discretisation), to the integrator's tolerance in model exchange.
"""

from __future__ import annotations

import csv
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from host_tools import FMUSIM

from sea_fmu.core import interface
from sea_fmu.core.interface import Model, NativeC, Variable
from sea_fmu.fmu import builder

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
T = 0.2      # [s] the time constant the tests set (default 0.1)
STOP = 1.0   # [s]
CS_TOL = 1e-12   # exact discretisation: rounding only
ME_TOL = 1e-4    # CVODE: fmpy at its default tolerance, fmusim at --tolerance 1e-8

if shutil.which("cc") is None and shutil.which("gcc") is None:
    pytest.skip("no C compiler", allow_module_level=True)

LAG_C = r"""
/* lag.c - a first-order lag T x' = u - x, y = x: the whole native model. */
#include <math.h>
#include "fmu_core.h"

#define V(name) (s->value[VR_##name])

static void publish(InstanceState *s)
{
    V(y) = V(x);
    V(der_x) = (V(u) - V(x)) / V(T);
}

FmuStatus model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    if (!(V(T) > 0.0)) {
        fmu_log(comp, FMU_ERROR, "bad parameter: T must be > 0, got %g s", V(T));
        return FMU_ERROR;
    }
    V(x) = 0.0;
    publish(s);
    return FMU_OK;
}

double model_sample_time(const InstanceState *s) { (void)s; return 0.0; }
void model_refresh(ModelInstance *comp) { publish(&comp->s); }
int model_check_state(InstanceState *s, char *msg, size_t size)
{
    (void)msg; (void)size;
    publish(s);
    return V(T) > 0.0;
}

FmuStatus model_do_step(ModelInstance *comp, double t, double h)
{
    InstanceState *s = &comp->s;
    (void)t;
    V(x) = V(u) + (V(x) - V(u)) * exp(-h / V(T));
    publish(s);
    return FMU_OK;
}

void model_get_states(const InstanceState *s, double x[]) { x[0] = V(x); }
void model_set_states(InstanceState *s, const double x[]) { V(x) = x[0]; publish(s); }
void model_nominals(double nominal[]) { nominal[0] = 1.0; }
void model_derivatives(InstanceState *s, double dx[]) { publish(s); dx[0] = V(der_x); }
void model_indicators(InstanceState *s, double z[]) { (void)s; (void)z; }
int model_event_update(InstanceState *s, double *next) { (void)s; *next = 0.0; return 0; }
"""


def lag_row(folder: Path) -> Model:
    table = (
        Variable("T", "parameter", "fixed", "Real", 0.1, "s", "Time constant [s]"),
        Variable("u", "input", "continuous", "Real", 0.0, "1", "Input [1]"),
        Variable("y", "output", "continuous", "Real", None, "1", "Output, the state [1]"),
        Variable("x", "local", "continuous", "Real", None, "1", "Continuous state [1]"),
        Variable("der(x)", "local", "continuous", "Real", None, "Hz",
                 "Derivative of x [Hz]", derivative_of="x"),
    )
    return Model(table, "First-order lag T x' = u - x, y = x", (STOP, 1e-2),
                 {"y": ("x",), "der(x)": ("u", "x")},
                 c=NativeC(("lag.c",), interfaces=("cs", "me"), source_dir=str(folder)))


@pytest.fixture(scope="module")
def lag(tmp_path_factory) -> dict[str, Path]:
    """FMI version -> the Lag FMU built from the C file and the row above."""
    folder = tmp_path_factory.mktemp("lag")
    (folder / "lag.c").write_text(LAG_C)
    mp = pytest.MonkeyPatch()
    mp.setitem(interface.NATIVE_ONLY, "Lag", lag_row(folder))
    built = {}
    try:
        for version in ("2.0", "3.0"):
            (folder / version).mkdir()
            built[version] = builder.build_fmu("Lag", version, folder / version / "Lag.fmu",
                                               builder.resolve_settings(None), force=True)
        return built
    finally:
        mp.undo()


def closed_form(t) -> np.ndarray:
    return 1.0 - np.exp(-np.asarray(t) / T)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_lag_is_a_valid_fmu_with_both_interfaces(lag, version):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(lag[version])) == []
    md = read_model_description(str(lag[version]))
    assert md.coSimulation is not None and md.modelExchange is not None
    assert md.numberOfContinuousStates == 1
    names = {v.valueReference: v.name for v in md.modelVariables}
    output = md.outputs[0]
    assert names[output.variable.valueReference] == "y"
    assert [names[d.valueReference] for d in output.dependencies] == ["x"]


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_lag_runs_in_fmpy(lag, version, kind):
    from fmpy import simulate_fmu

    result = simulate_fmu(str(lag[version]), fmi_type=kind, stop_time=STOP,
                          output_interval=1e-2, start_values={"T": T, "u": 1.0},
                          output=["y"])
    err = np.max(np.abs(result["y"] - closed_form(result["time"])))
    assert err <= (CS_TOL if kind == "CoSimulation" else ME_TOL), err
    assert result["time"][-1] == pytest.approx(STOP)


def _fmusim(fmu: Path, kind: str, out: Path) -> tuple[np.ndarray, np.ndarray]:
    solver = ["--solver", "cvode", "--tolerance", "1e-8"] if kind == "me" else []
    run = subprocess.run([str(FMUSIM), "--interface-type", kind, *solver, "--stop-time", str(STOP),
                          "--output-interval", "0.01", "--start-value", "T", str(T),
                          "--start-value", "u", "1", "--output-file", str(out), str(fmu)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    with out.open() as f:
        rows = list(csv.reader(f))
    header = [h.strip('"') for h in rows[0]]
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    return data[:, header.index("time")], data[:, header.index("y")]


@pytest.mark.skipif(not FMUSIM.is_file(), reason=f"fmusim not found at {FMUSIM} "
                    "(../shared/tools/fmusim, see ../shared/tools/README.md)")
@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_lag_runs_in_reference_fmus_fmusim(lag, version, kind, tmp_path):
    t, y = _fmusim(lag[version], kind, tmp_path / "out.csv")
    assert t[-1] == pytest.approx(STOP) and len(t) >= 100
    err = float(np.max(np.abs(y - closed_form(t))))
    assert err <= (CS_TOL if kind == "cs" else ME_TOL), err
    assert math.isclose(y[-1], 1.0 - math.exp(-STOP / T), abs_tol=ME_TOL)
