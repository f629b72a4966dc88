"""OpenModelica's OMSimulator runs the archives ``sea-fmu export-ssp`` writes, as exported.

OMSimulator is ``../shared/tools/omsimulator`` (built from source, see
``../shared/tools/README.md``; every test skips with the reason where it is absent). Two
ways in, each on the same archive with nothing added or changed:

* its **CLI** (``bin/OMSimulator x.ssp --stopTime=T --resultFile=r.csv``), which reads the
  system type and master only from OMSimulator's ``org.openmodelica`` annotation that the
  export now writes;
* its **Python importer** (``OMSimulator.SSP(path).instantiate()``, the package in
  ``lib/x86_64-linux-gnu``), run in a fresh interpreter; it takes the step size from the
  user (``setFixedStepSize(h)``), as fmpy.ssp does.

Archives, each compared with ``sea-fmu run`` of the same scenario with ``coupling:
jacobi`` (OMSimulator's ``oms-ma`` master is Jacobi), on every recorded signal, as a
fraction of the signal's range:

* FMI 2.0 pythonfmu (the default export): the CLI with libpython preloaded
  (``LD_PRELOAD``: a pythonfmu FMU needs it in a C++ host), the importer as it is.
  ``CS_TOL`` = 1e-9 (measured 8.5e-13: the master's and OMSimulator's clocks round the
  times differently, the FMUs are the same);
* FMI 3.0 (``--fmi 3``): every component FMI 3.0 (native copies with the scenario's
  values), ``CS_TOL``; the reference is the scenario with ``native: true`` (the same C);
  also ``--fmi 3`` of the scenario as written (no ``native: true``), in the CLI;
* all native (``--native``), FMI 2.0: nothing preloaded, no ``PYTHON*`` variable, no
  pythonfmu anything in the archive; ``CS_TOL`` against the native run;
* Fig. 9 on SeaPlantME (``load_fixed_sine_me.yaml``) under OMSimulator's CVODE (the
  export puts the ME component in a strongly coupled subsystem with the instance's
  solver settings): ``ME_TOL`` = 1e-8 of range (measured 4.9e-10): both integrate to
  rtol 1e-10 with their own error control and step choice, so they agree to the
  tolerance, not to rounding. This holds at a binary-exact step (h = 2^-10 s): at
  h = 1 ms OMSimulator's ME plant slips one step against its inputs (4e-3 of range,
  ``test_omsimulator_me_time_slip_at_1ms``, docs/other_tools.md).
* SeaPlantME alone, through slack and both end stops (``ME_STOPS``: omega_d a sum of a
  60 rad/s cosine at 0.5 Hz and a table, compiled into the native SignalSource): the CLI
  and the importer under OMSimulator's CVODE against the co-simulation SeaPlant run by
  ``sea-fmu run`` on the same source, within ``ME_STOPS_TOL`` = 1e-6 of range on
  ``tau_L``, ``phi_A``, ``omega_A`` (as tests/fmu/test_me_hosts.py for fmusim and fmpy;
  measured 1.4e-7 on omega_A: CVODE at rtol 1e-10 locating the slack and stop crossings against
  the CS plant's RK4 substeps), and the run passes through ``slack`` 1 and 2 and
  ``at_stop`` 1 and 2; FMI 2.0 ME in both, FMI 3.0 ME (``--fmi 3``) in the importer
  (the same figures), while the CLI refuses FMI 3.0 ME (asserted, docs/other_tools.md
  defect 4). At h = 1 ms the same archive is 2.4e-2 of range off (the defect of
  docs/other_tools.md, no loop needed): ``test_omsimulator_me_slip_without_a_loop_at_1ms``.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from host_tools import OMS, OMS_DIR, OMS_LIB

ROOT = Path(__file__).resolve().parents[2]
STOP = 0.5         # [s]
CS_TOL = 1e-9      # of range (co-simulation)
ME_TOL = 1e-8      # of range (model exchange: two CVODEs at rtol 1e-10)
BINARY_STEP = 2.0 ** -10  # [s] exact in binary: t_n = n h has no rounding
SIGNALS = ("plant.tau_L", "plant.tau_L_meas", "plant.phi_A", "plant.omega_A",
           "controller.omega_d")
#: Exit codes of a signal death at process exit (pythonfmu 0.7's exit-time code).
EXIT_CRASH = (134, 139, -6, -11)

pytestmark = pytest.mark.skipif(
    not OMS.is_file() or not (OMS_LIB / "OMSimulator" / "ssp.py").is_file(),
    reason=f"OMSimulator not found at {OMS_DIR} (see ../shared/tools/README.md)")
pytestmark = [pytestmark, pytest.mark.hosts, pytest.mark.slow]

PY_IMPORTER = textwrap.dedent("""
    import sys
    assert "sea_fmu" not in sys.modules
    from OMSimulator import SSP
    ssp, result, temp, stop, step = sys.argv[1:6]
    model = SSP(ssp, temp_dir=temp)
    inst = model.instantiate()
    inst.setResultFile(result)
    inst.setStopTime(float(stop))
    inst.setFixedStepSize(float(step))
    inst.initialize()
    inst.simulate()
    inst.terminate()
    inst.delete()
""")


# ---------------------------------------------------------------------------- helpers
def _scenario(folder: Path, base: str, name: str, *, native: bool = False,
              step: float | None = None) -> Path:
    """A copy of ``scenarios/<base>.yaml``: Jacobi coupling, STOP, variant two_dof only;
    ``native``: every instance native; ``step``: the step (and the controller's Ts, the
    ME plant's sensor period)."""
    doc = yaml.safe_load((ROOT / "scenarios" / f"{base}.yaml").read_text())
    doc.update(name=name, coupling="jacobi")
    doc["time"]["stop"] = STOP
    doc["variants"] = {"two_dof": doc["variants"]["two_dof"]}
    doc.pop("metrics", None)
    for inst in doc["instances"].values():
        if native and inst["fmu"] != "SeaPlantME":
            inst["native"] = True
    if step is not None:
        doc["time"]["step"] = step
        doc["instances"]["controller"]["parameters"]["Ts"] = step
        if doc["instances"]["plant"]["fmu"] == "SeaPlantME":
            doc["instances"]["plant"]["parameters"]["sensor_period"] = step
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    # generous: an export builds native copies (seconds each) on a loaded machine
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *args], capture_output=True,
                          text=True, timeout=1800, env=env)


def _read(path: Path, prefix: str) -> dict[str, np.ndarray]:
    """A result CSV by signal name; OMSimulator writes some times twice (before and after
    the step's exchange): the last row of each time is kept."""
    with path.open() as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"') for h in rows[0]]
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    t = data[:, 0]
    keep = np.r_[t[1:] != t[:-1], True]
    return {h[len(prefix):] if h.startswith(prefix) else h: data[keep, i]
            for i, h in enumerate(header)}


def _master(scenario: Path, folder: Path) -> dict[str, np.ndarray]:
    out = folder / f"run-{scenario.stem}"
    r = _cli("run", str(scenario), "--out", str(out), "--no-plots")
    assert r.returncode == 0, r.stdout + r.stderr
    return _read(out / "two_dof.csv", "")


def _export(scenario: Path, folder: Path, *flags: str) -> tuple[Path, str]:
    ssp = folder / f"{scenario.stem}{''.join(f.strip('-') for f in flags)}.ssp"
    r = _cli("export-ssp", str(scenario), "-o", str(ssp), *flags)
    assert r.returncode == 0, r.stdout + r.stderr
    return ssp, r.stdout


def _libpython() -> str:
    return str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items()
            if not k.startswith(("PYTHON", "VIRTUAL_ENV", "LD_PRELOAD"))}


def run_cli(ssp: Path, name: str, *, preload: bool = False, stop: float = STOP):
    """OMSimulator's CLI on the archive as exported: (process, signals)."""
    env = _clean_env()
    if preload:
        env["LD_PRELOAD"] = _libpython()
    result = ssp.with_suffix(".cli.csv")
    tmp = ssp.parent / f"oms-{ssp.stem}"
    tmp.mkdir(exist_ok=True)
    # generous: the run takes well under a second; the FMUs are extracted first
    proc = subprocess.run([str(OMS), ssp.name, f"--stopTime={stop}",
                           f"--resultFile={result.name}", f"--tempDir={tmp}"],
                          cwd=ssp.parent, capture_output=True, text=True, timeout=600, env=env)
    signals = _read(result, f"{name}.{name}.") if result.is_file() else None
    return proc, signals


def run_importer(ssp: Path, name: str, step: float, stop: float = STOP):
    """OMSimulator's Python importer in a fresh interpreter: (process, signals)."""
    env = _clean_env()
    env["PYTHONPATH"] = str(OMS_LIB)
    result = ssp.with_suffix(".py.csv")
    tmp = ssp.parent / f"omspy-{ssp.stem}"
    tmp.mkdir(exist_ok=True)
    proc = subprocess.run([sys.executable, "-c", PY_IMPORTER, str(ssp), str(result), str(tmp),
                           repr(stop), repr(step)], cwd=ssp.parent, capture_output=True,
                          text=True, timeout=600, env=env)
    signals = _read(result, f"{name}.") if result.is_file() else None
    return proc, signals


def relative_errors(master: dict, host: dict) -> dict[str, float]:
    assert host is not None, "no result file"
    # OMSimulator prints 12 significant digits: the same grid to that
    assert len(master["time"]) == len(host["time"])
    assert np.allclose(master["time"], host["time"], rtol=0, atol=1e-11)
    return {s: float(np.max(np.abs(master[s] - host[s])) / np.ptp(master[s])) for s in SIGNALS}


def check_run(proc, master, host, tol, *, pythonfmu: bool = False) -> dict[str, float]:
    log = proc.stdout + proc.stderr
    errors = relative_errors(master, host)  # complete results first
    assert max(errors.values()) <= tol, errors
    if pythonfmu and proc.returncode in EXIT_CRASH:
        pytest.xfail(f"complete results, then pythonfmu's exit-time crash (rc "
                     f"{proc.returncode})")
    assert proc.returncode == 0, log
    return errors


def components(ssp: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(ssp) as z:
        return {n: z.read(n) for n in z.namelist() if n.endswith(".fmu")}


def fmi_version(fmu: bytes) -> str:
    import io
    import re

    with zipfile.ZipFile(io.BytesIO(fmu)) as z:
        md = z.read("modelDescription.xml").decode()
    return re.search(r'fmiVersion="([^"]+)"', md).group(1)


def python_inside(fmu: bytes) -> list[str]:
    """What in an FMU is pythonfmu's or needs Python: its files and binaries' imports."""
    import io

    found = []
    with zipfile.ZipFile(io.BytesIO(fmu)) as z:
        for n in z.namelist():
            if n.endswith((".py", ".pyc")) or "pythonfmu" in n.lower():
                found.append(n)
            elif n.startswith("binaries/") and (b"libpython" in z.read(n)
                                                or b"Py_Initialize" in z.read(n)):
                found.append(n)
    return found


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("oms_ssp")


@pytest.fixture(scope="module")
def fig9(folder):
    """The pythonfmu Fig. 9 scenario (Jacobi), its run and its FMI 2.0 archive."""
    sc = _scenario(folder, "load_fixed_sine", "fig9j")
    ssp, out = _export(sc, folder)
    assert "pythonfmu components" in out
    return sc, _master(sc, folder), ssp


@pytest.fixture(scope="module")
def fig9_native(folder):
    """The same with every instance native: its run, --fmi 3 and --native archives."""
    sc = _scenario(folder, "load_fixed_sine", "fig9n", native=True)
    ssp3, out3 = _export(sc, folder, "--fmi", "3")
    ssp2, out2 = _export(sc, folder, "--native")
    for out in (out3, out2):
        assert "no Python in the archive" in out, out
    return sc, _master(sc, folder), ssp3, ssp2


@pytest.fixture(scope="module")
def fig9_me(folder):
    """Fig. 9 on SeaPlantME at the binary-exact step, native controller and source."""
    sc = _scenario(folder, "load_fixed_sine_me", "fig9me", native=True, step=BINARY_STEP)
    ssp, out = _export(sc, folder)
    assert "no Python in the archive" in out, out  # all native: native sources
    return sc, _master(sc, folder), ssp


# ---------------------------------------------------------------------------- FMI 2.0
def test_cli_runs_the_fmi2_pythonfmu_archive_with_libpython_preloaded(fig9):
    _, master, ssp = fig9
    proc, host = run_cli(ssp, "fig9j", preload=True)
    check_run(proc, master, host, CS_TOL, pythonfmu=True)


def test_importer_runs_the_fmi2_pythonfmu_archive(fig9):
    _, master, ssp = fig9
    proc, host = run_importer(ssp, "fig9j", 1e-3)
    check_run(proc, master, host, CS_TOL, pythonfmu=True)


# ---------------------------------------------------------------------------- FMI 3.0
def test_fmi3_archive_has_only_fmi3_components(fig9_native):
    _, _, ssp3, _ = fig9_native
    versions = {n: fmi_version(b) for n, b in components(ssp3).items()}
    assert set(versions) == {"resources/controller.fmu", "resources/plant.fmu",
                             "resources/src_controller_tau_ref.fmu"}
    assert set(versions.values()) == {"3.0"}, versions


@pytest.mark.parametrize("host", ["cli", "importer"])
def test_omsimulator_runs_the_fmi3_archive(fig9_native, host):
    _, master, ssp3, _ = fig9_native
    proc, signals = (run_cli(ssp3, "fig9n") if host == "cli"
                     else run_importer(ssp3, "fig9n", 1e-3))
    check_run(proc, master, signals, CS_TOL)


def test_fmi3_export_of_the_pythonfmu_scenario_is_fmi3_and_runs(fig9, fig9_native):
    """``--fmi 3`` of the scenario as users write it (no ``native: true``): every
    component is FMI 3.0 (it was FMI 2.0 pythonfmu copies before), with nothing of Python,
    and OMSimulator's CLI runs it, nothing preloaded, to CS_TOL of the native run."""
    sc, _, _ = fig9
    _, native_master, _, _ = fig9_native
    ssp3, out = _export(sc, sc.parent, "--fmi", "3")
    assert "no Python in the archive" in out, out
    fmus = components(ssp3)
    assert {fmi_version(b) for b in fmus.values()} == {"3.0"}
    assert {n: python_inside(b) for n, b in fmus.items() if python_inside(b)} == {}
    proc, host = run_cli(ssp3, "fig9j")
    check_run(proc, native_master, host, CS_TOL)


# ---------------------------------------------------------------------------- all native
def test_native_archive_has_no_python_anywhere(fig9_native):
    _, _, ssp3, ssp2 = fig9_native
    for ssp in (ssp3, ssp2):
        fmus = components(ssp)
        assert len(fmus) == 3
        assert {n: python_inside(b) for n, b in fmus.items() if python_inside(b)} == {}
    assert {fmi_version(b) for b in components(ssp2).values()} == {"2.0"}


def test_cli_runs_the_native_archive_with_nothing_preloaded(fig9_native):
    _, master, _, ssp2 = fig9_native
    proc, host = run_cli(ssp2, "fig9n")
    check_run(proc, master, host, CS_TOL)


def test_importer_runs_the_native_archive(fig9_native):
    _, master, _, ssp2 = fig9_native
    proc, host = run_importer(ssp2, "fig9n", 1e-3)
    check_run(proc, master, host, CS_TOL)


# ---------------------------------------------------------------------------- model exchange
@pytest.mark.parametrize("host", ["cli", "importer"])
def test_omsimulator_runs_the_me_plant_under_its_cvode(fig9_me, host):
    _, master, ssp = fig9_me
    proc, signals = (run_cli(ssp, "fig9me") if host == "cli"
                     else run_importer(ssp, "fig9me", BINARY_STEP))
    check_run(proc, master, signals, ME_TOL)
    assert np.ptp(master["plant.tau_L"]) > 0.01  # the loop tracked the 0.033 N.m sine


def test_omsimulator_me_time_slip_at_1ms(folder):
    """The defect documented in docs/other_tools.md, kept measured: at h = 1 ms (not
    exact in binary) OMSimulator's CLI feeds the ME plant its inputs one step late:
    4e-3 of range against the master, 8 orders of magnitude more than at h = 2^-10 s.
    If this fails, OMSimulator has been fixed: update the documentation."""
    sc = _scenario(folder, "load_fixed_sine_me", "fig9me1ms", native=True)
    ssp, _ = _export(sc, folder)
    proc, host = run_cli(ssp, "fig9me1ms")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    errors = relative_errors(_master(sc, folder), host)
    assert errors["plant.tau_L"] > 1e-3, errors


# ---------------------------------------------------------------------------- ME: slack and stops
ME_STOPS_TOL = 1e-6  # of range (see the module docstring)
ME_STOPS_STOP = 2.0  # [s]: the cosine winds to one stop, back through 0 to the other
ME_STOPS = """
name: NAME
time: {start: 0.0, stop: 2.0, step: STEP}
instances:
  plant:
    fmu: PLANT
    parameters: {load_mode: 0, noise_variance: 0.0PERIOD}
SOLVER
sources:
  plant.omega_d:
    kind: sum
    terms:
      - {kind: sine, amplitude: 60.0, frequency: 0.5, phase: 1.5707963267948966}
      - {kind: table, points: [[0.0, 0.0], [1.0, 4.0], [2.0, 0.0]]}
coupling: jacobi
record: [plant.tau_L, plant.phi_A, plant.omega_A, plant.omega_cmd]
variants:
  two_dof: {plant.load_mode: 0}  # the name _master reads
"""
ME_STOPS_SIGNALS = ("plant.tau_L", "plant.phi_A", "plant.omega_A")


def _me_stops(folder: Path, name: str, step: float, me: bool) -> Path:
    text = (ME_STOPS.replace("NAME", name).replace("STEP", repr(step))
            .replace("PLANT", "SeaPlantME" if me else "SeaPlant\n    native: true")
            .replace("PERIOD", f", sensor_period: {step!r}" if me else "")
            .replace("SOLVER", "    solver: {method: cvode, rtol: 1.0e-10}" if me else ""))
    path = folder / f"{name}.yaml"
    path.write_text(text)
    return path


def _stops_errors(cs: dict, host: dict, plant: str) -> dict[str, float]:
    assert host is not None, "no result file"
    assert len(cs["time"]) == len(host["time"])
    assert np.allclose(cs["time"], host["time"], rtol=0, atol=1e-11)
    return {s: float(np.max(np.abs(cs[s] - host[f"{plant}.{s.split('.')[1]}"]))
                     / np.ptp(cs[s])) for s in ME_STOPS_SIGNALS}


@pytest.fixture(scope="module")
def me_stops(folder):
    """The ME archives at h = 2^-10 s (FMI 2.0, and --fmi 3: SeaPlantME as FMI 3.0 Model
    Exchange) and the CS plant's run of the same source."""
    scenario = _me_stops(folder, "mestops", BINARY_STEP, me=True)
    ssp2, out2 = _export(scenario, folder)
    ssp3, out3 = _export(scenario, folder, "--fmi", "3")
    for out in (out2, out3):
        assert "no Python in the archive" in out, out
    cs = _master(_me_stops(folder, "csstops", BINARY_STEP, me=False), folder)
    return {"2": ssp2, "3": ssp3}, cs


def _run_stops(ssp: Path, name: str, host: str, step: float):
    return (run_cli(ssp, name, stop=ME_STOPS_STOP) if host == "cli"
            else run_importer(ssp, name, step, stop=ME_STOPS_STOP))


@pytest.mark.parametrize("host, fmi", [("cli", "2"), ("importer", "2"), ("importer", "3")])
def test_omsimulator_runs_seaplantme_through_slack_and_both_stops(me_stops, host, fmi):
    archives, cs = me_stops
    assert fmi_version(components(archives[fmi])["resources/plant.fmu"]) == f"{fmi}.0"
    proc, signals = _run_stops(archives[fmi], "mestops", host, BINARY_STEP)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    plant = "plant.plant_fmu"  # the ME component inside its solver's subsystem
    errors = _stops_errors(cs, signals, plant)
    print(f"OMSimulator {host}, FMI {fmi} SeaPlantME through slack and stops: {errors}")
    assert max(errors.values()) <= ME_STOPS_TOL, errors
    assert {1.0, 2.0} <= set(signals[f"{plant}.slack"]), "both cables went slack"
    assert {1.0, 2.0} <= set(signals[f"{plant}.at_stop"]), "both springs reached their stop"


def test_omsimulator_cli_refuses_an_fmi3_me_component(me_stops):
    """OMSimulator's defect, kept measured (docs/other_tools.md): its CLI refuses the
    --fmi 3 archive, whose SSD is the FMI 2.0 archive's byte for byte and whose only
    difference is SeaPlantME as FMI 3.0 ME ('[importFromSnapshot] wrong xml schema
    detected: ssd:Component', then an abort); its Python importer runs it (above). If
    this fails, OMSimulator has been fixed: update the documentation."""
    archives, _ = me_stops
    with zipfile.ZipFile(archives["2"]) as a, zipfile.ZipFile(archives["3"]) as b:
        assert a.read("SystemStructure.ssd") == b.read("SystemStructure.ssd")
    proc, signals = _run_stops(archives["3"], "mestops", "cli", BINARY_STEP)
    assert proc.returncode != 0 and signals is None
    assert "wrong xml schema detected: ssd:Component" in proc.stdout + proc.stderr


def test_omsimulator_me_slip_without_a_loop_at_1ms(folder):
    """The minimal reproduction of docs/other_tools.md's time slip: one SignalSource
    driving SeaPlantME, h = 1 ms (not exact in binary): OMSimulator's CLI is more than
    1e-4 of range off the CS plant (measured 2.4e-2), 1e-6 at h = 2^-10 s (above). If this
    fails, OMSimulator has been fixed: update the documentation."""
    ssp, _ = _export(_me_stops(folder, "mestops1ms", 1e-3, me=True), folder)
    cs = _master(_me_stops(folder, "csstops1ms", 1e-3, me=False), folder)
    proc, signals = _run_stops(ssp, "mestops1ms", "cli", 1e-3)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    errors = _stops_errors(cs, signals, "plant.plant_fmu")
    print(f"OMSimulator CLI, SeaPlantME at h = 1 ms: {errors}")  # -rA shows it
    assert errors["plant.tau_L"] > 1e-4, errors
