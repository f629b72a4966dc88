"""Native (C) FMUs: validation, interface, trajectories, state, isolation and rejections.

References
----------
* The trajectories of the paper cases (Fig. 8-10 settings, noise off) are
  compared with the core models driven in Python (``SeaPlantModel``,
  ``SeaControllerModel``, ``HumanArmModel``: what the pythonfmu FMUs run) and
  with the pythonfmu FMUs themselves in the same fmpy loop. The pythonfmu run
  happens in a subprocess: pythonfmu 0.7 was seen to abort the interpreter at
  exit ("corrupted double-linked list") after many instances, which is not what
  this file tests.
* Tolerance: for every recorded signal, ``max |native - reference| <= 1e-6 *
  max |reference|`` (relative to the signal's peak, since a point-wise relative
  error is undefined at zero crossings).
* The C host (``tests/c_host/sea_host.c``, no Python in its process) must write
  the same trajectory as the native FMUs in fmpy.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
)
from fmpy.validation import validate_fmu  # noqa: E402
from native_harness import CASE_BY_NAME, CASES, K_S, Case, H, Slave, _extracted, errors  # noqa: E402

from sea_fmu.core import interface  # noqa: E402
from sea_fmu.core.controller import ControllerConfig, SeaControllerModel  # noqa: E402
from sea_fmu.core.human import HumanArmModel  # noqa: E402
from sea_fmu.core.params import DesignWeights, MechanismParams, PIGains, SeaParams  # noqa: E402
from sea_fmu.core.plant import OUTPUT_NAMES, SeaPlantModel  # noqa: E402
from sea_fmu.fmu.native import (  # noqa: E402
    BUILD_FIXED,
    DESIGN_PARAMETERS,
    NativeSettingsError,
    build_native_fmus,
    header_dir,
    resolve_settings,
)

pytestmark = pytest.mark.slow

if shutil.which(os.environ.get("CC", "cc").split()[0]) is None:
    pytest.skip("no C compiler", allow_module_level=True)

TESTS = Path(__file__).resolve().parents[1]
MODELS = ("SeaPlant", "SeaController", "HumanArm")
COLUMNS = ("time", *(f"plant.{n}" for n in OUTPUT_NAMES), "controller.omega_d",
           "controller.tau_d")
RTOL = 1e-6


# ----------------------------------------------------------------------------- loops
def run_core(case: Case) -> np.ndarray:
    """The closed loop with the core models (what the pythonfmu FMUs run)."""
    pv = {v.name: v.start for v in interface.variables("SeaPlant")} | case.plant
    plant = SeaPlantModel(
        sea=SeaParams(**{n: pv[n] for n in ("J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max",
                                            "r_winch", "T_d")}),
        mech=MechanismParams(**{n: pv[n] for n in (
            "spring_free_length", "spring_max_length", "spring_pretension",
            "stop_stiffness_ratio", "J_L", "b_L", "encoder_resolution")}),
        load_mode=int(pv["load_mode"]), noise_variance=pv["noise_variance"],
        seed=int(pv["seed"]), max_substep=pv["max_substep"])
    plant.reset(pv["phi_A0"], pv["phi_L0"])
    cv = {v.name: v.start for v in interface.variables("SeaController")} | case.controller
    ctrl = SeaControllerModel(ControllerConfig(
        mode=int(cv["mode"]), structure=int(cv["structure"]),
        sea=SeaParams(**{n: cv[n] for n in ("J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max",
                                            "T_d")}),
        pade_order=int(cv["pade_order"]),
        weights=DesignWeights(rho=cv["rho"], lam=cv["lam"], k=cv["k"]),
        gains=PIGains(Kp=cv["Kp"], Ki=cv["Ki"]), Ts=cv["Ts"], I_d=cv["I_d"], B_d=cv["B_d"],
        compensator=bool(cv["compensator"]), compensator_kind=int(cv["compensator_kind"]),
        compensator_cutoff_hz=cv["compensator_cutoff_hz"],
        method=interface.METHOD_CODES[int(cv["method"])], T_f=cv["T_f"]))
    arm = None
    if case.arm is not None:
        av = {v.name: v.start for v in interface.variables("HumanArm")
              if v.causality == "parameter"} | case.arm
        arm = HumanArmModel(**av)
    n = int(round(case.stop / H))
    rows = np.zeros((n + 1, len(COLUMNS)))
    rows[0, 1:8] = [plant.outputs()[k] for k in OUTPUT_NAMES]
    for k in range(n):
        t = k * H
        y = plant.outputs()
        tau_h = arm.tau_h(t, y["phi_L"], y["omega_L"]) if arm else 0.0
        ctrl.step(case.tau_ref(t), 0.0, y["tau_L_meas"], y["phi_L"])
        plant.step(t, H, ctrl.omega_d, case.phi_in(t), tau_h)
        y = plant.outputs()
        rows[k + 1] = [(k + 1) * H, *(y[k2] for k2 in OUTPUT_NAMES), ctrl.omega_d, ctrl.tau_d]
    return rows


def run_fmus(paths: dict, case: Case) -> np.ndarray:
    """The closed loop in fmpy (Gauss-Seidel, controller before plant, h = 1 ms)."""
    plant = Slave(paths["SeaPlant"], "plant", case.plant)
    ctrl = Slave(paths["SeaController"], "controller", case.controller)
    arm = Slave(paths["HumanArm"], "arm", case.arm) if case.arm is not None else None
    p_out = [plant.vr[n] for n in OUTPUT_NAMES]
    c_in = [ctrl.vr[n] for n in ("tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas")]
    c_out = [ctrl.vr["omega_d"], ctrl.vr["tau_d"]]
    p_in = [plant.vr[n] for n in ("omega_d", "phi_L_in", "tau_h")]
    n = int(round(case.stop / H))
    rows = np.zeros((n + 1, len(COLUMNS)))
    y = plant.fmu.getReal(p_out)
    rows[0, 1:8] = y
    for k in range(n):
        t = k * H
        tau_h = 0.0
        if arm:
            arm.fmu.setReal([arm.vr["phi_L"], arm.vr["omega_L"]], [y[4], y[5]])
            tau_h = arm.fmu.getReal([arm.vr["tau_h"]])[0]
        ctrl.fmu.setReal(c_in, [case.tau_ref(t), 0.0, y[1], y[4]])
        ctrl.fmu.doStep(t, H)
        u = ctrl.fmu.getReal(c_out)
        plant.fmu.setReal(p_in, [u[0], case.phi_in(t), tau_h])
        plant.fmu.doStep(t, H)
        if arm:
            arm.fmu.doStep(t, H)
        y = plant.fmu.getReal(p_out)
        rows[k + 1] = [(k + 1) * H, *y, *u]
    for s in (plant, ctrl, arm):
        if s is not None:
            s.free()
    return rows


def assert_close(actual: np.ndarray, reference: np.ndarray, rtol: float = RTOL) -> None:
    assert actual.shape == reference.shape
    peak = np.max(np.abs(reference), axis=0)
    err = np.max(np.abs(actual - reference), axis=0)
    bad = [f"{COLUMNS[i]}: max error {err[i]:.3g} vs peak {peak[i]:.3g}"
           for i in range(len(COLUMNS)) if not err[i] <= rtol * peak[i] + 1e-300]
    assert not bad, "; ".join(bad)


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def native(tmp_path_factory) -> dict:
    return build_native_fmus(tmp_path_factory.mktemp("native"), names=None)


@pytest.fixture(scope="module")
def python_fmus(tmp_path_factory) -> dict:
    from sea_fmu.fmu.build import build_fmus

    return build_fmus(tmp_path_factory.mktemp("pythonfmu"))


@pytest.fixture(scope="module")
def unzipped(native, tmp_path_factory) -> dict:
    out = {}
    for name, path in native.items():
        folder = tmp_path_factory.mktemp(f"unzip_{name}")
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
        os.chmod(folder / "binaries" / "linux64" / f"{name}.so", 0o755)
        out[name] = folder
    return out


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    """The C host, compiled with the system compiler (no Python linked)."""
    exe = tmp_path_factory.mktemp("host") / "sea_host"
    cc = os.environ.get("CC", "cc").split()
    cmd = [*cc, "-std=c99", "-O2", "-Wall", "-I", str(header_dir("2.0")),
           str(TESTS / "c_host" / "sea_host.c"), "-o", str(exe), "-ldl", "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return exe


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize("model", MODELS)
def test_native_fmu_passes_fmpy_validation(native, model):
    assert validate_fmu(str(native[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_native_fmu_ships_sources_and_a_linux_binary(native, model):
    with zipfile.ZipFile(native[model]) as z:
        names = set(z.namelist())
    md = read_model_description(str(native[model]))
    sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert f"binaries/linux64/{model}.so" in names
    assert {f"sources/{s}" for s in sources} <= names
    assert {"sources/fmu_core.h", "sources/model_config.h", "sources/fmi2Functions.h"} <= names


@pytest.mark.parametrize("model", MODELS)
def test_model_variables_equal_the_pythonfmu_ones(native, python_fmus, model):
    ours = read_model_description(str(native[model])).modelVariables
    theirs = read_model_description(str(python_fmus[model])).modelVariables
    assert [v.name for v in ours] == [v.name for v in theirs]
    for a, b in zip(ours, theirs):
        for attr in ("valueReference", "causality", "variability", "type", "start", "unit",
                     "initial"):
            assert getattr(a, attr) == getattr(b, attr), (model, a.name, attr)
        assert a.description == b.description, (model, a.name)


def test_no_parameter_is_fixed_at_build_time(native):
    """The native SeaController designs itself, so every design parameter is an
    ordinary parameter (the interface's variability) and nothing says "build time"."""
    assert BUILD_FIXED == ()
    for model in MODELS:
        md = read_model_description(str(native[model]))
        assert not any("build time" in v.description for v in md.modelVariables), model
    variability = {v.name: v.variability
                   for v in read_model_description(str(native["SeaController"])).modelVariables}
    for name in DESIGN_PARAMETERS:
        assert variability[name] == interface.variable("SeaController", name)[1].variability


def test_fmu_rebuilds_from_its_sources_with_any_c_compiler(native, unzipped, tmp_path):
    """What an importer (or fmpy compile) does: compile sources/ per <SourceFiles>."""
    md = read_model_description(str(native["SeaController"]))
    src = unzipped["SeaController"] / "sources"
    files = [str(src / f) for f in md.buildConfigurations[0].sourceFileSets[0].sourceFiles]
    lib = tmp_path / "SeaController.so"
    cc = os.environ.get("CC", "cc").split()
    run = subprocess.run([*cc, "-shared", "-fPIC", "-I", str(src), *files, "-o", str(lib),
                          "-lm"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    symbols = ctypes.CDLL(str(lib))
    assert symbols.fmi2DoStep and symbols.fmi2SerializeFMUstate


# ----------------------------------------------------------------------------- trajectories
@pytest.fixture(scope="module")
def core_refs() -> dict:
    return {case.name: run_core(case) for case in CASES}


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_native_closed_loop_matches_the_core_models(native, core_refs, case):
    data = run_fmus(native, case)
    assert_close(data, core_refs[case.name])
    assert np.max(np.abs(data[:, 1])) > 1e-3  # the case did something


@pytest.fixture(scope="module")
def pythonfmu_refs(python_fmus, tmp_path_factory) -> dict:
    """The paper cases with the pythonfmu FMUs in the same fmpy loop (in a subprocess)."""
    out = tmp_path_factory.mktemp("pyref") / "ref.npz"
    paths = {k: str(v) for k, v in python_fmus.items()}
    script = textwrap.dedent(f"""
        import os, sys
        import numpy as np
        sys.path[:0] = [{str(Path(__file__).resolve().parent)!r}, {str(TESTS)!r}]
        import test_native as t
        paths = {json.dumps(paths)}
        data = {{c.name: t.run_fmus(paths, c) for c in t.CASES}}
        np.savez({str(out)!r}, **data)
        sys.stdout.flush()
        os._exit(0)  # skip pythonfmu's teardown at interpreter exit (see module notes)
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_native_closed_loop_matches_the_pythonfmu_fmus(native, pythonfmu_refs, case):
    assert_close(run_fmus(native, case), pythonfmu_refs[case.name])


@pytest.mark.parametrize("name", ["sine_2dof", "chirp_2dof", "impedance_1.4Ks_kind1",
                                  "free_handle_arm", "identified_2dof",
                                  "identified_impedance_kind1", "delayed_2dof"])
def test_c_host_writes_the_same_trajectory(native, unzipped, host, core_refs, tmp_path, name):
    case = CASE_BY_NAME[name]
    csv = tmp_path / f"{name}.csv"
    args = [f"plant={unzipped['SeaPlant']}", f"controller={unzipped['SeaController']}",
            *case.host_args(), f"out={csv}"]
    if case.arm is not None:
        args.append(f"arm={unzipped['HumanArm']}")
    run = subprocess.run([str(host), *args], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    header = csv.read_text().splitlines()[0].split(",")
    assert header == ["time", *COLUMNS[1:8], "controller.omega_d", "controller.tau_d"]
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert_close(data, run_fmus(native, case), rtol=1e-12)
    assert_close(data, core_refs[name])


@pytest.mark.skipif(shutil.which("ldd") is None, reason="no ldd")
def test_c_host_and_native_binaries_do_not_link_python(unzipped, host):
    for binary in (host, *(unzipped[m] / "binaries" / "linux64" / f"{m}.so" for m in MODELS)):
        libs = subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
        assert "python" not in libs.lower(), (binary, libs)


def test_c_host_timing_mode_prints_steps_per_second(unzipped, host):
    run = subprocess.run([str(host), f"plant={unzipped['SeaPlant']}",
                          f"controller={unzipped['SeaController']}", "tau_ref=sine",
                          "stop=0.1", "bench=3"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    m = re.search(r"closed-loop steps/s: (\d+)", run.stdout)
    assert m and int(m.group(1)) > 0 and "closed-loop steps: 300" in run.stdout


# ----------------------------------------------------------------------------- state
def _steps(plant: Slave, ctrl: Slave, k0: int, k1: int, case: Case) -> np.ndarray:
    rows = []
    for k in range(k0, k1):
        t = k * H
        y = plant.get(*OUTPUT_NAMES)
        ctrl.fmu.setReal([ctrl.vr[n] for n in ("tau_ref", "tau_meas", "phi_L_meas")],
                         [case.tau_ref(t), y[1], y[4]])
        ctrl.fmu.doStep(t, H)
        plant.fmu.setReal([plant.vr["omega_d"], plant.vr["phi_L_in"]],
                          [ctrl.get("omega_d")[0], case.phi_in(t)])
        plant.fmu.doStep(t, H)
        rows.append([*plant.get(*OUTPUT_NAMES), *ctrl.get("omega_d", "tau_d")])
    return np.array(rows)


def test_get_set_fmu_state_rolls_back_bit_identically(native):
    case = CASE_BY_NAME["impedance_1.4Ks_kind1"]
    plant = Slave(native["SeaPlant"], "p", case.plant)
    ctrl = Slave(native["SeaController"], "c", case.controller)
    _steps(plant, ctrl, 0, 300, case)
    saved = plant.fmu.getFMUstate(), ctrl.fmu.getFMUstate()
    first = _steps(plant, ctrl, 300, 500, case)
    plant.fmu.setFMUstate(saved[0])
    ctrl.fmu.setFMUstate(saved[1])
    again = _steps(plant, ctrl, 300, 500, case)
    assert np.array_equal(first, again)
    # serialised, then restored into fresh instances
    blobs = plant.fmu.serializeFMUstate(saved[0]), ctrl.fmu.serializeFMUstate(saved[1])
    plant2 = Slave(native["SeaPlant"], "p2", case.plant)
    ctrl2 = Slave(native["SeaController"], "c2", case.controller)
    plant2.fmu.setFMUstate(plant2.fmu.deSerializeFMUstate(blobs[0]))
    ctrl2.fmu.setFMUstate(ctrl2.fmu.deSerializeFMUstate(blobs[1]))
    assert np.array_equal(first, _steps(plant2, ctrl2, 300, 500, case))
    for s, state in ((plant, saved[0]), (ctrl, saved[1])):
        s.fmu.freeFMUstate(state)
    for s in (plant, ctrl, plant2, ctrl2):
        s.free()


def test_serialised_state_of_another_model_is_rejected(native):
    plant = Slave(native["SeaPlant"])
    ctrl = Slave(native["SeaController"])
    blob = plant.fmu.serializeFMUstate(plant.fmu.getFMUstate())
    with pytest.raises(FMICallException):
        ctrl.fmu.deSerializeFMUstate(blob)
    assert "not a serialised state" in ctrl.messages[-1][1]
    assert "made by another model or build" in ctrl.messages[-1][1]
    plant.free()
    ctrl.fmu.freeInstance()  # in the error state: fmi2Terminate is not allowed


def test_two_instances_are_independent(native):
    """Interleaved instances with different parameters equal separate runs."""
    a_case, b_case = CASE_BY_NAME["sine_2dof"], CASE_BY_NAME["sine_pi"]
    ref_a = run_fmus(native, a_case)[1:301, 1:]
    ref_b = run_fmus(native, b_case)[1:301, 1:]
    pa, ca = Slave(native["SeaPlant"], "pa"), Slave(native["SeaController"], "ca",
                                                    a_case.controller)
    pb, cb = Slave(native["SeaPlant"], "pb"), Slave(native["SeaController"], "cb",
                                                    b_case.controller)
    rows_a, rows_b = [], []
    for k in range(300):
        rows_a.append(_steps(pa, ca, k, k + 1, a_case)[0])
        rows_b.append(_steps(pb, cb, k, k + 1, b_case)[0])
    assert np.array_equal(np.array(rows_a), ref_a)
    assert np.array_equal(np.array(rows_b), ref_b)
    for s in (pa, ca, pb, cb):
        s.free()


def test_reset_gives_a_fresh_instance(native):
    case = CASE_BY_NAME["sine_2dof"]
    plant = Slave(native["SeaPlant"], "p")
    ctrl = Slave(native["SeaController"], "c", case.controller)
    first = _steps(plant, ctrl, 0, 100, case)
    for s, params in ((plant, {}), (ctrl, case.controller)):
        s.fmu.reset()
        s.set(params)
        s.initialise()
    assert np.array_equal(first, _steps(plant, ctrl, 0, 100, case))
    plant.free()
    ctrl.free()


def _noise(native, seed: int, n: int = 4000) -> np.ndarray:
    """tau_L_meas - tau_L at rest (load fixed, no command): the sensor noise alone."""
    s = Slave(native["SeaPlant"], params={"noise_variance": 0.01, "seed": seed})
    out = []
    for k in range(n):
        s.fmu.doStep(k * H, H)
        meas, true = s.get("tau_L_meas", "tau_L")
        out.append(meas - true)
    s.free()
    return np.array(out)


def test_sensor_noise_is_seeded_with_the_paper_variance(native):
    """Paper Fig. 9: white Gaussian noise of variance 0.01 on the torque feedback."""
    a, b, c = _noise(native, 1), _noise(native, 1), _noise(native, 2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # sample variance within 4 standard errors (sqrt(2/n) relative) of 0.01
    assert abs(np.var(a) / 0.01 - 1.0) < 4 * math.sqrt(2 / a.size)
    assert abs(np.mean(a)) < 4 * 0.1 / math.sqrt(a.size)
    assert abs(np.corrcoef(a[:-1], a[1:])[0, 1]) < 4 / math.sqrt(a.size)


# ----------------------------------------------------------------------------- rejections
@pytest.mark.parametrize("model, params, words", [
    ("SeaPlant", {"K_s": -1.0}, ["bad parameter", "K_s", "must be > 0"]),
    ("SeaPlant", {"load_mode": 7}, ["load_mode", "must be 0 (fixed)"]),
    ("SeaPlant", {"spring_max_length": 0.05}, ["spring_max_length"]),
    ("SeaController", {"structure": 3}, ["structure", "got 3"]),
    ("SeaController", {"I_d": -0.1}, ["I_d", ">= 0"]),
    ("HumanArm", {"K_h": -1.0}, ["K_h", ">= 0"]),
])
def test_bad_parameter_fails_initialisation_with_a_message(native, model, params, words):
    s = Slave(native[model], params=params, initialise=False)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    assert all(w in errors(s)[-1] for w in words), s.messages
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, H)
    s.fmu.freeInstance()


@pytest.mark.parametrize("name, value", [("K_s", 0.05), ("rho", 0.001), ("method", 1),
                                         ("compensator_cutoff_hz", 50.0), ("T_f", 5e-3)])
def test_a_design_parameter_set_by_the_host_gives_the_core_design(native, name, value):
    """Set in the host, a design parameter changes the design as in the core."""
    kind = 1 if name == "compensator_cutoff_hz" else 0
    base = {"mode": 1, "I_d": 1.4 * K_S, "B_d": 2e-4, "compensator_kind": kind}
    case = Case("x", controller=base | {name: value}, plant={"load_mode": 1},
                phi=("sine", 1.0, 2.0), stop=0.3)
    default = Case("d", controller=base, plant={"load_mode": 1}, phi=("sine", 1.0, 2.0),
                   stop=0.3)
    ours = run_fmus(native, case)
    assert_close(ours, run_core(case))
    assert np.max(np.abs(ours[:, -2] - run_core(default)[:, -2])) > 1e-3  # it did change


def test_every_initialisation_problem_is_reported_at_once(native):
    s = Slave(native["SeaController"], params={"Ts": -1.0, "T_f": 0.0, "I_d": -1.0,
                                               "mode": 5}, initialise=False)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    text = " | ".join(errors(s))
    for word in ("Ts: must be > 0, got -1", "T_f: must be > 0, got 0", "I_d: must be >= 0",
                 "mode: must be one of"):
        assert word in text, text
    s.fmu.freeInstance()


def test_run_time_parameters_of_the_controller_stay_changeable(native):
    case = Case("x", controller={"mode": 1, "structure": 1, "I_d": 0.3 * K_S, "B_d": 1e-4,
                                 "compensator": False, "compensator_kind": 1,
                                 "omega_max": 20.0}, plant={"load_mode": 1},
                phi=("sine", 1.0, 2.0), stop=0.3)
    assert_close(run_fmus(native, case), run_core(case))


@pytest.mark.parametrize("model, name", [("SeaController", "tau_meas"),
                                         ("SeaController", "phi_L_ref"),
                                         ("SeaPlant", "omega_d"), ("HumanArm", "omega_L")])
def test_nan_input_is_an_error_naming_the_variable(native, model, name):
    s = Slave(native[model])
    s.fmu.setReal([s.vr[name]], [float("nan")])
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, H)
    assert f"input {name} must be finite" in errors(s)[-1]
    s.fmu.freeInstance()


def test_wrong_communication_point_and_step_size_are_rejected(native):
    """A refused doStep puts the instance in the error state; a saved state resumes it."""
    ctrl = Slave(native["SeaController"])
    ctrl.fmu.doStep(0.0, H)
    saved = ctrl.fmu.getFMUstate()
    with pytest.raises(FMICallException):
        ctrl.fmu.doStep(0.001, 1.5e-3)
    assert "communication step size 0.0015 s is not a whole number of samples " \
           "Ts = 0.001 s (h/Ts = 1.5" in errors(ctrl)[-1]
    with pytest.raises(FMICallException):
        ctrl.fmu.doStep(0.001, H)
    assert "must not be called in the error state, which the instance entered after: " \
           "communication step size 0.0015 s" in errors(ctrl)[-1]
    ctrl.fmu.setFMUstate(saved)          # FMI 2.0: restart from a state saved before
    ctrl.fmu.doStep(0.001, H)
    with pytest.raises(FMICallException):
        ctrl.fmu.doStep(0.005, H)
    assert "currentCommunicationPoint = 0.005 s, but the FMU is at t = 0.002 s" \
        in errors(ctrl)[-1]
    ctrl.fmu.freeFMUstate(saved)
    ctrl.fmu.freeInstance()
    plant = Slave(native["SeaPlant"])
    for k in range(3):        # variable step sizes: t = t_base + n h
        plant.fmu.doStep(k * 1e-3, 1e-3)
    plant.fmu.doStep(3e-3, 2.5e-3)
    plant.fmu.doStep(5.5e-3, 2.5e-3)
    with pytest.raises(FMICallException):
        plant.fmu.doStep(7e-3, 1e-3)
    assert "but the FMU is at t = 0.008 s" in errors(plant)[-1]
    plant.fmu.freeInstance()


@pytest.mark.parametrize("name, message", [("K_s", "K_s is a fixed parameter"),
                                           ("tau_L", "tau_L is an output and cannot be set")])
def test_fixed_parameter_cannot_change_after_initialisation(native, name, message):
    s = Slave(native["SeaPlant"])
    with pytest.raises(FMICallException):
        s.fmu.setReal([s.vr[name]], [0.05])
    assert message in errors(s)[-1]
    s.fmu.freeInstance()


def test_wrong_guid_is_refused(native):
    md, unzipped = _extracted(native["SeaPlant"])
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzipped,
                    modelIdentifier="SeaPlant", instanceName="g")
    with pytest.raises(Exception, match="instantiate"):
        fmu.instantiate()


# ----------------------------------------------------------------------------- settings
def test_invalid_settings_are_all_reported():
    with pytest.raises(NativeSettingsError) as info:
        resolve_settings({"Ts": -1, "bogus": 1, "rho": "x", "method": 5})
    text = str(info.value)
    assert "bogus" in text and "rho: expected a number" in text
    with pytest.raises(NativeSettingsError) as info:
        resolve_settings({"Ts": -1, "method": 5, "K_s": 0.0})
    assert {p.split(":")[0] for p in info.value.problems} == {"Ts", "method", "K_s"}


def test_the_interface_defaults_design_without_a_problem():
    """resolve_settings designs what a user sets, not the defaults (Table 1): this is the
    check of those, for both structures, as the native FMU's initialisation designs them."""
    from sea_fmu.fmu import builder

    defaults = builder._defaults()
    assert resolve_settings(None) == defaults == resolve_settings(dict(defaults))
    assert builder._design_problems(defaults) == []
    # a setting the design refuses (its range accepts it) is still refused, by the design
    with pytest.raises(NativeSettingsError, match="T_d: the order-2 Pade approximant"):
        resolve_settings({"T_d": 0.05})


def test_settings_choose_the_default_design_parameters(tmp_path):
    paths = build_native_fmus(tmp_path, names=["SeaPlant", "SeaController"],
                              settings={"Ts": "5e-4", "method": "zoh", "rho": 0.001})
    md = read_model_description(str(paths["SeaController"]))
    starts = {v.name: v.start for v in md.modelVariables}
    assert (starts["Ts"], starts["method"], starts["rho"]) == ("0.0005", "1", "0.001")
    ctrl = Slave(paths["SeaController"], params={"Ts": 5e-4})
    ctrl.fmu.doStep(0.0, 5e-4)
    ctrl.free()
    again = build_native_fmus(tmp_path, names=["SeaController"],
                              settings={"Ts": 5e-4, "method": 1, "rho": 0.001})
    assert again["SeaController"].stat().st_mtime_ns == paths["SeaController"].stat().st_mtime_ns


def test_sea_fmu_run_native_matches_pythonfmu():
    """``run(..., native=True)`` (``sea-fmu run --native``) gives the pythonfmu trajectories.

    The impedance scenario has no sensor noise (whose generators differ by design), so
    the two runs must agree to rounding: same equations, same discretised design.
    """
    from sea_fmu.cosim.runner import run

    path = Path(__file__).resolve().parents[2] / "scenarios" / "impedance.yaml"
    kw = {"stop_time": 0.4, "write": False, "progress": False,
          "variants": ["inverse-Id_1.4Ks", "compensated-Id_0.2Ks"]}
    py, nat = run(path, **kw), run(path, native=True, **kw)
    for name in kw["variants"]:
        a, b = py[name].data, nat[name].data
        for col in a.dtype.names:
            scale = max(np.max(np.abs(a[col])), 1e-12)
            assert np.max(np.abs(a[col] - b[col])) <= 1e-6 * scale, (name, col)
