"""SSP round trip: export a scenario, run the archive in three importers, compare.

The importers run as a user runs them: in a fresh interpreter that never
imports sea_fmu (each script checks it did not), with nothing but the archive:

* ``fmpy.ssp.simulate_ssp(path, stop_time, step_size)`` (fmpy 0.3.32) with no
  other argument: every component sets its inputs from the connector values,
  steps, reads its outputs; connections are applied after *all* stepped. Its
  row ``i`` (time ``t_i``) holds the outputs at ``t_(i+1)``. It ignores the
  ParameterBindings and LinearTransformation; the FMU copies in the archive
  carry the parameter values as start values. It starts every connector at 0.0.
* libcosim's ``CosimExecution.from_ssp_file``: all slaves step from ``t`` with
  the values transferred after the previous step; it applies bindings and
  LinearTransformation.
* ``fmucontainer -container system.ssp:h`` (fmu-manipulation-toolbox) builds one
  container FMU, run here with ``fmpy.simulate_fmu``; the connected signals are
  the container's locals.

All three are Jacobi schemes, so the master runs the scenario with
``coupling: jacobi``. Tolerances:

* libcosim: 1e-12 of each signal's range. libcosim keeps time in integer
  nanoseconds, so the step sizes it hands the FMUs differ from 1e-3 in the
  last bit and the plant's RK4 maps differ by rounding.
* fmpy.ssp: its first step sees 0.0 on every input where the master sees the
  initial outputs. Without sensor noise those are all 0 and the result is the
  master's to rounding (1e-12 of the range). With the seeded sensor noise the
  initial ``tau_L_meas`` is noise sample 0, so the first command differs and
  the loop carries a small transient: bounded by 1e-3 of each signal's range.
* fmucontainer: the same first-step effect as fmpy.ssp (its container
  initialises the loop without the values its inputs get from it); bound 1e-3.

Each importer runs in its own subprocess: pythonfmu FMUs of several hosts in
one process crashed the interpreter at exit once (glibc "corrupted
double-linked list"), although each alone is clean.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sea_fmu.cosim.ssp import SspExportError, export_ssp, source_parameters

pytestmark = pytest.mark.hosts
pytestmark = [pytestmark, pytest.mark.slow]

H = 1e-3
STOP = 0.5
N = round(STOP / H)
AMP, FREQ = 0.033, 2.0
SIGNALS = ("plant.tau_L", "plant.tau_L_meas", "plant.phi_A", "plant.omega_A",
           "controller.omega_d")
RTOL = 1e-12

SCENARIO = f"""
name: ssp_sine
time: {{start: 0.0, stop: {STOP}, step: {H}}}
instances:
  controller: {{fmu: SeaController, parameters: {{mode: 0, Ts: {H}}}}}
  plant: {{fmu: SeaPlant, parameters: {{load_mode: 0, noise_variance: VARIANCE, seed: 1}}}}
connections:
  - {{from: controller.omega_d, to: plant.omega_d}}
  - {{from: plant.tau_L_meas, to: controller.tau_meas, factor: FACTOR, offset: OFFSET}}
  - {{from: plant.phi_L, to: controller.phi_L_meas}}
sources:
  controller.tau_ref: {{kind: sine, amplitude: {AMP}, frequency: {FREQ}}}
coupling: jacobi
record: [{", ".join(SIGNALS)}]
variants:
  two_dof: {{controller.structure: 0}}
  pi: {{controller.structure: 1, controller.Kp: 204.0, controller.Ki: 111.0}}
"""

CLEAN_HOST = """
assert not [m for m in sys.modules if m.split(".")[0] in ("sea_fmu", "pythonfmu")]
"""

FMPY_SCRIPT = """
import json, os, sys
import numpy as np
from fmpy.ssp.simulation import simulate_ssp
ssp, out, stop, h, names = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), \\
    json.loads(sys.argv[5])
r = simulate_ssp(ssp, stop_time=stop, step_size=h)
np.save(out, np.column_stack([r[n] for n in names]))
""" + CLEAN_HOST + """
sys.stdout.flush()
os._exit(0)  # skip interpreter finalisation (see _subprocess)
"""

LIBCOSIM_SCRIPT = """
import json, os, sys
import numpy as np
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
ssp, out, n_steps, h_ns, names = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), \\
    json.loads(sys.argv[5])
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(ssp, step_size=h_ns)
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
dec = lambda s: s.decode() if isinstance(s, bytes) else s
idx = {dec(s.name): s.index for s in ex.slave_infos()}
refs = []
for n in names:
    inst, var = n.split(".", 1)
    vrs = {dec(v.name): v.reference for v in ex.slave_variables(idx[inst])}
    refs.append((idx[inst], vrs[var]))
rows = np.empty((n_steps, len(names)))
for k in range(n_steps):
    assert ex.step(), ex.status()
    rows[k] = [obs.last_real_values(i, [r])[0] for i, r in refs]
assert int(ex.status().error_code) == 0, ex.status()
np.save(out, rows)
""" + CLEAN_HOST + """
sys.stdout.flush()
os._exit(0)  # skip interpreter finalisation (see _subprocess)
"""

CONTAINER_SCRIPT = """
import json, os, sys
import numpy as np
import fmpy
container, out, stop, h, names = sys.argv[1], sys.argv[2], float(sys.argv[3]), \\
    float(sys.argv[4]), json.loads(sys.argv[5])
r = fmpy.simulate_fmu(container, stop_time=stop, step_size=h, output_interval=h, output=names)
np.save(out, np.column_stack([r[n] for n in names]))
""" + CLEAN_HOST + """
sys.stdout.flush()
os._exit(0)  # skip interpreter finalisation (see _subprocess)
"""


def _scenario(folder: Path, factor: float = 1.0, offset: float = 0.0,
              variance: float = 0.01) -> Path:
    path = folder / f"ssp_sine_{factor:g}_{offset:g}_{variance:g}.yaml"
    text = SCENARIO.replace("FACTOR", repr(factor)).replace("OFFSET", repr(offset))
    path.write_text(text.replace("VARIANCE", repr(variance)), encoding="utf-8")
    return path


def _subprocess(script: str, *args, cwd: Path | None = None) -> None:
    """Run an importer in its own interpreter (``-I``: no user site, no working directory
    on ``sys.path``), which must not import sea_fmu or pythonfmu.

    pythonfmu 0.7 slaves freed by a host can crash the interpreter later (glibc
    "corrupted double-linked list", SIGABRT): measured once in about 15 fmpy.ssp
    runs of these archives; 14 runs of the same archive alone did not repeat it.
    The scripts skip finalisation with ``os._exit``; a run killed by a signal is
    retried once and the retry must succeed. A Python error is never retried.
    """
    cmd = [sys.executable, "-I", "-c", textwrap.dedent(script), *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=cwd)
    if proc.returncode < 0:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]


def run_fmpy(ssp: Path, tmp: Path, signals=SIGNALS, stop: float = STOP) -> np.ndarray:
    """Outputs at t_1 .. t_N (fmpy's row i is the state after its step from t_i)."""
    n = round(stop / H)
    out = tmp / f"{ssp.stem}_fmpy.npy"
    _subprocess(FMPY_SCRIPT, ssp, out, stop, H, json.dumps(signals))
    rows = np.load(out)
    # fmpy advances with time += h: stop / h steps or one more
    assert rows.shape[0] in (n, n + 1), rows.shape
    return rows[:n]


def run_libcosim(ssp: Path, tmp: Path, signals=SIGNALS, stop: float = STOP) -> np.ndarray:
    """Outputs at t_1 .. t_N."""
    pytest.importorskip("libcosimpy")
    out = tmp / f"{ssp.stem}_libcosim.npy"
    _subprocess(LIBCOSIM_SCRIPT, ssp, out, round(stop / H), round(H * 1e9), json.dumps(signals))
    return np.load(out)


def run_fmucontainer(ssp: Path, tmp: Path, signals, stop: float = STOP) -> np.ndarray:
    """The container's values at t_1 .. t_N (``simulate_fmu`` rows start at t_0)."""
    tool = Path(sys.executable).with_name("fmucontainer")
    if not tool.is_file():
        pytest.skip("fmu-manipulation-toolbox is not installed (test extra)")
    work = tmp / f"{ssp.stem}_container"
    work.mkdir(exist_ok=True)
    (work / ssp.name).write_bytes(ssp.read_bytes())
    proc = subprocess.run([str(tool), "-container", f"{ssp.name}:{H!r}"], cwd=work,
                          capture_output=True, text=True, timeout=300)
    container = work / f"{ssp.stem}.fmu"
    assert proc.returncode == 0 and container.is_file(), proc.stdout[-3000:] + proc.stderr[-3000:]
    out = tmp / f"{ssp.stem}_container.npy"
    _subprocess(CONTAINER_SCRIPT, container, out, stop, H, json.dumps(signals), cwd=work)
    rows = np.load(out)
    n = round(stop / H)
    assert rows.shape[0] == n + 1, rows.shape
    return rows[1:]


def run_master(scenario: Path, variant: str, signals=SIGNALS, stop: float | None = None):
    """The master's outputs at t_1 .. t_N (its row n is t_n)."""
    from sea_fmu.cosim.runner import run

    res = run(scenario, write=False, progress=False, plots=False, variants=[variant])
    data = res.variants[variant].data
    assert abs(data["time"][1] - H) < 1e-15
    n = round((stop or STOP) / H)
    return np.column_stack([data[s] for s in signals])[1:n + 1]


def _close(a: np.ndarray, b: np.ndarray, rtol: float = RTOL) -> np.ndarray:
    """Per signal: max |a - b| / range of b."""
    return np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("ssp")


@pytest.fixture(scope="module")
def exported(folder) -> tuple[Path, Path]:
    scenario = _scenario(folder)
    return scenario, export_ssp(scenario, folder / "two_dof.ssp", variant="two_dof")


def test_archive_content(exported):
    """One FMU copy per component, carrying its parameter values as start values."""
    _, ssp = exported
    with zipfile.ZipFile(ssp) as z:
        names = z.namelist()
        ssd = z.read("SystemStructure.ssd").decode()
        controller = z.read("resources/controller.fmu")
    assert set(names) == {"SystemStructure.ssd", "resources/controller.fmu",
                          "resources/plant.fmu", "resources/src_controller_tau_ref.fmu"}
    assert 'name="src_controller_tau_ref"' in ssd
    assert '<ssv:Parameter name="structure"><ssv:Integer value="0" />' in ssd
    assert "<ssd:DefaultExperiment" in ssd and 'stopTime="0.5"' in ssd
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd

    read_ssd(str(ssp))  # validates against fmpy's SSP 1.0 schema
    copy = ssp.parent / "controller_copy.fmu"
    copy.write_bytes(controller)
    starts = {v.name: v.start for v in read_model_description(str(copy)).modelVariables}
    assert starts["structure"] == "0" and starts["mode"] == "0" and starts["Ts"] == repr(H)


def test_undriven_inputs_are_not_connectors(exported):
    """fmpy 0.3's get_connections wires an undriven input connector to the source of the
    input before it (a leaked loop variable): only driven inputs are declared."""
    _, ssp = exported
    with zipfile.ZipFile(ssp) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    for undriven in ("phi_L_ref", "phi_L_in", "tau_h"):
        assert f'name="{undriven}"' not in ssd
    assert 'name="tau_meas" kind="input"' in ssd


def test_start_values_reject_what_the_fmu_does_not_have(exported):
    from sea_fmu.cosim.ssp import with_start_values

    _, ssp = exported
    with zipfile.ZipFile(ssp) as z:
        fmu = z.read("resources/plant.fmu")
    with pytest.raises(SspExportError, match="no variable nope"):
        with_start_values(fmu, {"nope": 1.0}, "plant")
    with pytest.raises(SspExportError, match="tau_L is not a parameter or input"):
        with_start_values(fmu, {"tau_L": 1.0}, "plant")
    with pytest.raises(SspExportError, match="load_mode = 1.5 is not a valid Integer"):
        with_start_values(fmu, {"load_mode": 1.5}, "plant")
    assert with_start_values(fmu, {}, "plant") is fmu


def test_signal_source_fmu_validates(exported):
    _, ssp = exported
    from fmpy.validation import validate_fmu

    with zipfile.ZipFile(ssp) as z:
        data = z.read("resources/src_controller_tau_ref.fmu")
    path = ssp.parent / "SignalSource.fmu"
    path.write_bytes(data)
    assert validate_fmu(str(path)) == []


def test_fmpy_ssp_matches_the_master_without_sensor_noise(folder):
    """All initial outputs are 0 here, so fmpy's 0.0 start changes nothing: rounding only."""
    scenario = _scenario(folder, variance=0.0)
    ssp = export_ssp(scenario, folder / "clean.ssp", variant="two_dof")
    ref = run_master(scenario, "two_dof")
    got = run_fmpy(ssp, folder)
    assert np.abs(ref[:, 0]).max() > 0.02  # the loop tracked the 0.033 N.m sine
    assert np.all(_close(got, ref) <= RTOL), _close(got, ref)


def test_fmpy_ssp_matches_the_master_with_sensor_noise_but_for_the_first_step(exported,
                                                                              folder):
    """fmpy's first step sees tau_meas = 0.0 where the master sees the initial sensor
    reading (noise sample 0: 0.082 N.m), so the controller's first command differs
    (0 vs -1.6e-3 rad/s) and the loop carries that transient; measured 3.6e-4 of the
    range at most. Bound: 1e-3 of each signal's range."""
    scenario, ssp = exported
    ref = run_master(scenario, "two_dof")
    got = run_fmpy(ssp, folder)
    w = SIGNALS.index("controller.omega_d")
    assert got[0, w] == 0.0 and ref[0, w] != 0.0  # the first step is where they part
    assert np.all(_close(got, ref) <= 1e-3), _close(got, ref)


def test_libcosim_matches_the_master(exported, folder):
    scenario, ssp = exported
    ref = run_master(scenario, "two_dof")
    got = run_libcosim(ssp, folder)
    err = _close(got, ref)
    assert np.all(err <= RTOL), err


def test_libcosim_applies_the_linear_transformation(folder):
    scenario = _scenario(folder, factor=0.8, offset=0.001)
    ssp = export_ssp(scenario, folder / "factor.ssp", variant="two_dof")
    with zipfile.ZipFile(ssp) as z:
        assert 'factor="0.8" offset="0.001"' in z.read("SystemStructure.ssd").decode()
    ref = run_master(scenario, "two_dof")
    got = run_libcosim(ssp, folder)
    assert np.all(_close(got, ref) <= RTOL), _close(got, ref)
    plain = run_master(_scenario(folder), "two_dof")
    assert _close(ref, plain)[0] > 1e-3  # the transformation changes the run visibly


def test_fmpy_ssp_ignores_the_linear_transformation(folder):
    """Documents fmpy 0.3.32: simulate_ssp copies connections untransformed."""
    plain = export_ssp(_scenario(folder), folder / "plain_f.ssp", variant="two_dof")
    scaled = export_ssp(_scenario(folder, factor=0.8, offset=0.001), folder / "scaled_f.ssp",
                        variant="two_dof")
    assert np.array_equal(run_fmpy(plain, folder), run_fmpy(scaled, folder))


@pytest.mark.parametrize("spec, kind", [
    ({"kind": "table", "points": [(0.0, 0.0), (1.0, 1.0)]}, 6),
    ({"kind": "sum", "terms": [{"kind": "constant", "value": 1.0}]}, 7),
])
def test_table_and_sum_sources_are_only_a_kind_code(spec, kind):
    """Their points and terms are compiled into a native SignalSource copy, not parameters."""
    from pydantic import TypeAdapter

    from sea_fmu.cosim.scenario.schema import SourceSpec

    assert source_parameters(TypeAdapter(SourceSpec).validate_python(spec)) == {"kind": kind}


#: tau_ref as a sum (a table from a CSV file, a sine, a nested sum with a step) and
#: phi_L_ref as an inline table: two compiled signals in a pythonfmu export.
TABLE_SUM_SOURCES = f"""
sources:
  controller.tau_ref:
    kind: sum
    offset: 0.001
    terms:
      - {{kind: table, file: tau.csv, scale: 1.5}}
      - {{kind: sine, amplitude: {AMP}, frequency: {FREQ}}}
      - {{kind: sum, terms: [{{kind: step, height: 0.002, start: 0.05}}]}}
  controller.phi_L_ref: {{kind: table, points: [[0, 0], [0.05, 0.01], [0.1, 0.0]]}}
"""


def test_table_and_sum_sources_run_in_libcosim_as_native_copies(folder):
    """A pythonfmu export whose sources are a table and a sum: both are native copies
    with the signal compiled in (no pythonfmu SignalSource), and libcosim's run equals
    the master's (Jacobi) within RTOL of range."""
    (folder / "tau.csv").write_text("time,tau\n0,0\n0.03,0.005\n0.08,-0.004\n0.1,0\n")
    text = _scenario(folder, variance=0.0).read_text()
    head, tail = text.split("sources:")
    scenario = folder / "ssp_table_sum.yaml"
    scenario.write_text(head + TABLE_SUM_SOURCES.lstrip("\n") + tail.split("\n", 2)[2])
    ssp = export_ssp(scenario, folder / "table_sum.ssp", variant="two_dof")
    with zipfile.ZipFile(ssp) as z:
        for src in ("src_controller_tau_ref", "src_controller_phi_L_ref"):
            with zipfile.ZipFile(io.BytesIO(z.read(f"resources/{src}.fmu"))) as fmu:
                names = fmu.namelist()
                assert "sources/signal_source_program.h" in names, src
                assert not [n for n in names if n.endswith(".py")], src
    ref = run_master(scenario, "two_dof")
    assert np.ptp(ref[:, SIGNALS.index("plant.tau_L")]) > 0.01  # the loop tracked it
    got = run_libcosim(ssp, folder)
    assert np.all(_close(got, ref) <= RTOL), _close(got, ref)


def test_variant_must_be_chosen(exported, folder):
    scenario, _ = exported
    with pytest.raises(SspExportError, match="choose one with --variant: two_dof, pi"):
        export_ssp(scenario, folder / "x.ssp")
    with pytest.raises(SspExportError, match="unknown variant 'nope'"):
        export_ssp(scenario, folder / "x.ssp", variant="nope")
    assert not (folder / "x.ssp").exists()


SOURCE_CASES = [
    {"kind": "constant", "value": 1.5},
    {"kind": "step", "height": 2.0, "offset": -1.0, "start": 0.0505},
    {"kind": "ramp", "height": 1.0, "duration": 0.07, "offset": 0.5, "start": 0.02},
    {"kind": "sine", "amplitude": 0.033, "frequency": 7.0, "phase": 0.3, "offset": 0.1,
     "start": 0.01},
    {"kind": "chirp", "amplitude": 1.0, "f0": 1.0, "f1": 40.0, "duration": 0.15,
     "method": "linear", "start": 0.01},
    {"kind": "chirp", "amplitude": 1.0, "f0": 1.0, "f1": 40.0, "duration": 0.15,
     "method": "logarithmic", "phase": 1.0},
    {"kind": "noise", "variance": 0.01, "seed": 7, "offset": 0.2},
]


@pytest.fixture(scope="module")
def source_fmu(folder):
    from sea_fmu.cosim.ssp import build_source_fmu

    return build_source_fmu(folder / "fmus")


@pytest.mark.parametrize("spec", SOURCE_CASES, ids=lambda s: f"{s['kind']}-{s.get('method', '')}")
def test_signal_source_reproduces_the_master_sources(source_fmu, tmp_path, spec):
    """The FMU's y after step n equals the master's source value at step n + 1, bit for bit
    (the same sea_fmu.core.sources code on the same grid t0 + n h)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from pydantic import TypeAdapter

    from sea_fmu.cosim.scenario.schema import SourceSpec

    parsed = TypeAdapter(SourceSpec).validate_python(spec)
    expected = parsed.build(Path(".")).on_grid(0.0, H, 201)
    md = read_model_description(str(source_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(source_fmu), str(tmp_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="src")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in source_parameters(parsed).items():
        (fmu.setInteger if isinstance(value, int) else fmu.setReal)([vr[name]], [value])
    fmu.exitInitializationMode()
    got = [fmu.getReal([vr["y"]])[0]]
    for n in range(200):
        fmu.doStep(n * H, H)
        got.append(fmu.getReal([vr["y"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    assert np.array_equal(np.array(got), expected), np.abs(np.array(got) - expected).max()


# ----------------------------------------------------------------------------- the paper's Fig. 9
ROOT = Path(__file__).resolve().parents[2]
PAPER_STOP = 5.0
PAPER = ("plant.tau_L", "plant.tau_L_meas", "controller.omega_d", "plant.phi_A",
         "controller.tau_ref")


@pytest.fixture(scope="module")
def fig9(folder):
    """``scenarios/load_fixed_sine.yaml`` as it is (sine and seeded sensor noise), variant
    two_dof, exported twice (plain, and with system outputs), and the master's run of the
    same file with ``coupling: jacobi`` (the only change)."""
    src = ROOT / "scenarios" / "load_fixed_sine.yaml"
    text = src.read_text(encoding="utf-8")
    assert "coupling: gauss-seidel" in text and "stop: 5.0" in text
    jacobi = folder / "load_fixed_sine_jacobi.yaml"
    jacobi.write_text(text.replace("coupling: gauss-seidel", "coupling: jacobi"), encoding="utf-8")
    plain = export_ssp(src, folder / "fig9.ssp", variant="two_dof")
    with_outputs = export_ssp(src, folder / "fig9_out.ssp", variant="two_dof",
                              system_outputs=True)
    ref = run_master(jacobi, "two_dof", PAPER, stop=PAPER_STOP)
    assert np.abs(ref[:, PAPER.index("controller.tau_ref")]).max() == pytest.approx(0.033)
    noise = ref[:, 1] - ref[:, 0]
    assert 0.09 < noise[1000:].std() < 0.11  # the scenario's sensor noise (variance 0.01)
    return plain, with_outputs, ref


def test_fig9_archive_runs_in_plain_fmpy_ssp(fig9, folder):
    plain, _, ref = fig9
    got = run_fmpy(plain, folder, PAPER, stop=PAPER_STOP)
    assert np.all(_close(got, ref) <= 1e-3), _close(got, ref)


def test_fig9_archive_runs_in_libcosim(fig9, folder):
    """Outputs only: libcosim's observer shows an input as the value its last step used."""
    plain, _, ref = fig9
    outputs = PAPER[:-1]
    got = run_libcosim(plain, folder, outputs, stop=PAPER_STOP)
    assert np.all(_close(got, ref[:, :-1]) <= RTOL), _close(got, ref[:, :-1])


def test_fig9_archive_runs_in_fmucontainer(fig9, folder):
    """The plain archive: the connected signals are the container's locals, bit for bit
    the master's (Jacobi)."""
    plain, _, ref = fig9
    locals_ = {"plant.tau_L_meas": "plant.tau_L_meas", "controller.omega_d": "controller.omega_d",
               "src_controller_tau_ref.y": "controller.tau_ref"}
    got = run_fmucontainer(plain, folder, list(locals_), stop=PAPER_STOP)
    want = ref[:, [PAPER.index(s) for s in locals_.values()]]
    assert np.array_equal(got, want), _close(got, want)


def test_fig9_archive_with_system_outputs_runs_in_fmucontainer_and_fmpy(fig9, folder):
    """--system-outputs: the recorded signals are the container's outputs. The container
    runs the archive bit for bit as the master does (Jacobi, with the FMU copies'
    initial outputs on its connections from the first step); fmpy.ssp, which starts every
    connection at 0.0, within 1e-3 (its first step)."""
    _, with_outputs, ref = fig9
    outputs = [f"out.{s}" for s in PAPER]
    container = run_fmucontainer(with_outputs, folder, outputs, stop=PAPER_STOP)
    assert np.array_equal(container, ref), _close(container, ref)
    got = run_fmpy(with_outputs, folder, outputs, stop=PAPER_STOP)
    assert np.all(_close(got, ref) <= 1e-3), _close(got, ref)


# ---------------------------------------------------------------------------- SSP schemas
def _ssd_schemas() -> dict[str, Path]:
    """The SSP 1.0 ``SystemStructureDescription.xsd`` of fmpy and of OMSimulator's tree."""
    import fmpy

    found = {"fmpy": Path(fmpy.__file__).parent / "ssp" / "schema"}
    from host_tools import OMS_LIB as oms
    found["OMSimulator"] = oms / "OMSimulator" / "schema" / "ssp"
    return {k: v / "SystemStructureDescription.xsd" for k, v in found.items()}


EXPORTS = {  # name -> (scenario, variant, export options)
    "fig9": ("load_fixed_sine.yaml", "two_dof", {}),
    "fig9_native": ("load_fixed_sine.yaml", "pi", {"native": True}),
    "fig9_fmi3": ("load_fixed_sine.yaml", "two_dof", {"fmi": "3"}),
    "fig9_me": ("load_fixed_sine_me.yaml", "two_dof", {}),
    "fig9_me_fmi3": ("load_fixed_sine_me.yaml", "two_dof", {"fmi": "3"}),
    "impedance_outputs": ("impedance.yaml", "uncompensated-Id_0.6Ks", {"system_outputs": True}),
}


@pytest.mark.parametrize("schema", ["fmpy", "OMSimulator"])
@pytest.mark.parametrize("case", list(EXPORTS))
def test_every_exported_ssd_is_valid_ssp_and_says_how_to_run_each_component(folder, case,
                                                                           schema):
    """Valid against the SSP 1.0 XSDs (OMSimulator's annotation is an ``ssc:Annotation``,
    whose content the schema leaves open); every component has ``implementation``, ME
    where its FMU has no co-simulation; the system carries OMSimulator's annotation."""
    from lxml import etree

    xsd = _ssd_schemas()[schema]
    if not xsd.is_file():
        pytest.skip(f"no SSP schema at {xsd}")
    scenario, variant, options = EXPORTS[case]
    ssp = export_ssp(ROOT / "scenarios" / scenario, folder / f"xsd_{case}.ssp", variant,
                     **options)
    with zipfile.ZipFile(ssp) as z:
        doc = etree.fromstring(z.read("SystemStructure.ssd"))
    validator = etree.XMLSchema(etree.parse(str(xsd)))
    assert validator.validate(doc), [str(e) for e in validator.error_log]
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    comps = doc.findall(".//ssd:Component", ns)
    kinds = {c.get("name"): c.get("implementation") for c in comps}
    me = {"plant_fmu"} if "me" in case else set()
    assert kinds == {n: "ModelExchange" if n in me else "CoSimulation" for n in kinds}, kinds
    assert doc.find("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']",
                    ns) is not None
