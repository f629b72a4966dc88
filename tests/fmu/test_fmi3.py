"""FMI 3.0 co-simulation FMUs (sea_fmu.fmu.native3) against the FMI 2.0 FMUs.

Reference: the FMI 2.0 native FMUs of sea_fmu.fmu.native, whose model code and
glue the FMI 3.0 FMUs compile unchanged; the same calls must give the same
numbers, bit for bit (noise on: the same seeded C generator).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import waits
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from sea_fmu.core import interface
from sea_fmu.fmu import native, native3

pytestmark = pytest.mark.slow

K_S = interface.variable("SeaPlant", "K_s")[1].start
FIG9 = {"controller": {"mode": 0, "Ts": 1e-3},
        "plant": {"load_mode": 0, "noise_variance": 0.01, "seed": 1}}
IMPEDANCE = {"controller": {"mode": 1, "structure": 0, "B_d": 0.0, "Ts": 1e-3, "I_d": 1.0 * K_S,
                            "compensator": True, "compensator_kind": 0},
             "plant": {"load_mode": 1}}
#: (case, parameters, sources): Fig. 9 (both structures) and the 1.0 K_s impedance task of
#: scenarios/load_fixed_sine.yaml and scenarios/impedance.yaml.
CASES = [
    ("fig9_two_dof", {**FIG9, "controller": {**FIG9["controller"], "structure": 0}},
     {("controller", "tau_ref"): lambda t: 0.033 * math.sin(2 * math.pi * 2.0 * t)}),
    ("fig9_pi", {**FIG9, "controller": {**FIG9["controller"], "structure": 1, "Kp": 204.0,
                                        "Ki": 111.0}},
     {("controller", "tau_ref"): lambda t: 0.033 * math.sin(2 * math.pi * 2.0 * t)}),
    ("impedance_1.0Ks", IMPEDANCE,
     {("plant", "phi_L_in"): lambda t: 1.3793 * math.sin(2 * math.pi * 2.0 * t)}),
]
WIRES = [(("controller", "omega_d"), ("plant", "omega_d")),
         (("plant", "tau_L_meas"), ("controller", "tau_meas")),
         (("plant", "phi_L"), ("controller", "phi_L_meas"))]
RECORD = [("plant", n) for n in ("tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L",
                                 "omega_cmd")] + [("controller", "omega_d"),
                                                  ("controller", "tau_d")]
MODELS = {"controller": "SeaController", "plant": "SeaPlant"}


@pytest.fixture(scope="module")
def fmus():
    # the default (shared, stamped) cache folders: built once per version of the sources
    return {"2.0": native.build_native_fmus(names=None), "3.0": native3.build_fmi3_fmus()}


class _Slave:
    """One instance of an FMI 2.0 or 3.0 co-simulation FMU, with the calls the loop uses."""

    def __init__(self, path, name):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.version = self.md.fmiVersion
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        cls = FMU2Slave if self.version == "2.0" else FMU3Slave
        token = self.md.guid if self.version == "2.0" else self.md.instantiationToken
        self.fmu = cls(guid=token, unzipDirectory=self.dir, instanceName=name,
                       modelIdentifier=self.md.coSimulation.modelIdentifier)
        self.fmu.instantiate()

    def set(self, name, value):
        vr, kind = [self.vr[name]], self.types[name]
        if kind in ("Real", "Float64"):
            (self.fmu.setReal if self.version == "2.0" else self.fmu.setFloat64)(vr, [value])
        elif kind in ("Integer", "Int32"):
            (self.fmu.setInteger if self.version == "2.0" else self.fmu.setInt32)(vr, [value])
        else:
            self.fmu.setBoolean(vr, [bool(value)])

    def get(self, name):
        vr = [self.vr[name]]
        return (self.fmu.getReal if self.version == "2.0" else self.fmu.getFloat64)(vr)[0]

    def init(self, t0):
        if self.version == "2.0":
            self.fmu.setupExperiment(startTime=t0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=t0)
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def cosimulate(paths, parameters, sources, n_steps, h=1e-3):
    """Gauss-Seidel loop of the scenarios (controller first), recording RECORD per step."""
    slaves = {inst: _Slave(paths[model], inst) for inst, model in MODELS.items()}
    for inst, values in parameters.items():
        for name, value in values.items():
            slaves[inst].set(name, value)
    for s in slaves.values():
        s.init(0.0)
    rows = []
    for n in range(n_steps):
        t = n * h
        rows.append([slaves[i].get(v) for i, v in RECORD])
        for inst in ("controller", "plant"):
            for (si, sv), (di, dv) in WIRES:
                if di == inst:
                    slaves[di].set(dv, slaves[si].get(sv))
            for (i, v), f in sources.items():
                if i == inst:
                    slaves[i].set(v, f(t))
            slaves[inst].step(t, h)
    rows.append([slaves[i].get(v) for i, v in RECORD])
    for s in slaves.values():
        s.close()
    return np.array(rows)


@pytest.mark.parametrize("model", native3.FMI3_MODELS)
def test_fmi3_fmus_validate(fmus, model):
    assert validate_fmu(str(fmus["3.0"][model])) == []


@pytest.mark.parametrize("model", native3.FMI3_MODELS)
def test_same_interface_as_fmi2(fmus, model):
    """Same names, value references, causality, variability and starts as the FMI 2.0 FMU."""
    def table(path):
        md = read_model_description(str(path))
        return [(v.name, v.valueReference, v.causality, v.variability, v.start)
                for v in md.modelVariables if v.causality != "independent"]
    assert table(fmus["3.0"][model]) == table(fmus["2.0"][model])


def test_fmi3_types_and_capabilities(fmus):
    md = read_model_description(str(fmus["3.0"]["SeaController"]))
    types = {v.name: v.type for v in md.modelVariables}
    assert (types["K_s"], types["structure"], types["compensator"]) == \
        ("Float64", "Int32", "Boolean")
    cs = md.coSimulation
    assert float(cs.fixedInternalStepSize) == interface.variable("SeaController", "Ts")[1].start
    assert not cs.hasEventMode and not cs.canReturnEarlyAfterIntermediateUpdate
    assert md.variableNamingConvention == "structured"


@pytest.mark.parametrize("case, parameters, sources", CASES, ids=[c[0] for c in CASES])
def test_fmi2_and_fmi3_trajectories_identical(fmus, case, parameters, sources):
    a = cosimulate(fmus["2.0"], parameters, sources, 600)
    b = cosimulate(fmus["3.0"], parameters, sources, 600)
    assert np.all(np.isfinite(a)) and np.ptp(a[:, 0]) > 0.0
    assert np.array_equal(a, b), case


def test_fmi3_controller_refuses_a_step_that_is_not_whole_samples(fmus):
    s = _Slave(fmus["3.0"]["SeaController"], "c")
    s.init(0.0)
    with pytest.raises(Exception, match="3"):
        s.step(0.0, 1.5e-3)
    s.fmu.freeInstance()


def test_fmi3_state_save_restore_and_serialisation(fmus):
    """A state saved at 0.2 s, restored (directly and through bytes) replays the same 0.1 s."""
    s = _Slave(fmus["3.0"]["SeaPlant"], "p")
    s.set("noise_variance", 0.01)
    s.set("load_mode", 2)
    s.init(0.0)
    h, t = 1e-3, 0.0

    def run(n, t):
        out = []
        for _ in range(n):
            s.set("omega_d", 5.0 * math.sin(7.0 * t))
            s.set("tau_h", 0.01)
            s.step(t, h)
            t = round(t + h, 12)
            out.append([s.get("tau_L_meas"), s.get("phi_L"), s.get("phi_A")])
        return np.array(out), t

    _, t = run(200, t)
    state = s.fmu.getFMUState()
    blob = s.fmu.serializeFMUState(state)
    first, t_end = run(100, t)
    s.fmu.setFMUState(state)
    again, _ = run(100, t)
    restored = s.fmu.deserializeFMUState(blob)
    s.fmu.setFMUState(restored)
    third, _ = run(100, t)
    assert np.array_equal(first, again) and np.array_equal(first, third)
    corrupt = bytearray(blob)
    corrupt[-1] ^= 0xFF
    with pytest.raises(Exception):
        s.fmu.deserializeFMUState(bytes(corrupt))
    s.fmu.freeInstance()


# ---------------------------------------------------------------------------- the C host
HOST_SRC = Path(__file__).parents[1] / "fmi3_host" / "fmi3_host.c"


@pytest.fixture(scope="module")
def c_host(tmp_path_factory, fmus):
    """tests/fmi3_host/fmi3_host.c built with the system C compiler, and the extracted
    FMI 3.0 controller, plant and ME plant."""
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("no C compiler")
    out = tmp_path_factory.mktemp("fmi3_host")
    exe = out / "fmi3_host"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Werror", "-I",
                    str(native.header_dir("3.0")), str(HOST_SRC), "-o", str(exe),
                    "-ldl", "-lm"], check=True, capture_output=True, text=True)
    dirs = {}
    for key, path in (("controller", fmus["3.0"]["SeaController"]),
                      ("plant", fmus["3.0"]["SeaPlant"]),
                      ("me", native3.build_me_fmus(versions=["3.0"])["3.0"])):
        dirs[key] = out / key
        with zipfile.ZipFile(path) as z:
            z.extractall(dirs[key])
    return exe, dirs


def run_host(c_host, plant, *args):
    exe, dirs = c_host
    csv = dirs["controller"].parent / f"run-{plant}-{abs(hash(args))}.csv"
    subprocess.run([str(exe), f"plant={dirs[plant]}", f"controller={dirs['controller']}",
                    f"out={csv}", *args], check=True, capture_output=True, text=True,
                   timeout=waits.SUBPROCESS)
    return np.loadtxt(csv, delimiter=",", skiprows=1)


def test_c_host_fmi3_cs_equals_fmpy_fmi2(fmus, c_host):
    """Fig. 9 (2-DOF, noise on) in the C host with the FMI 3.0 FMUs: bit-identical to the
    FMI 2.0 FMUs driven from Python."""
    case, parameters, sources = CASES[0]
    ref = cosimulate(fmus["2.0"], parameters, sources, 600)
    host = run_host(c_host, "plant", "stop=0.6", "c.mode=0", "c.structure=0",
                    "p.noise_variance=0.01", "p.seed=1")
    assert np.array_equal(host[:, 1], ref[:, 0])   # plant.tau_L
    assert np.array_equal(host[:, 4], ref[:, 6])   # controller.omega_d


@pytest.mark.parametrize("tau_amp, tau_f, tol", [(0.033, 2.0, 1e-12), (0.8, 0.5, 1e-5)],
                         ids=["fig9", "into_slack_and_stop"])
def test_c_host_integrates_the_me_plant(c_host, tau_amp, tau_f, tol):
    """The C host integrates SeaPlantME (RK4, 10 substeps, events at the substep end):
    within tol [N.m] of the CS plant, the slack flag equal at every step."""
    args = ("stop=1.0", "p.noise_variance=0", f"tau_amp={tau_amp}", f"tau_f={tau_f}")
    cs = run_host(c_host, "plant", *args)
    me = run_host(c_host, "me", *args)
    assert np.max(np.abs(me[:, 1] - cs[:, 1])) <= tol
    assert np.array_equal(me[:, 3], cs[:, 3])
    assert (tau_amp < 0.1) == (not np.any(cs[:, 3] > 0))  # the big reference reaches slack


# ---------------------------------------------------------------------------- win64
def _exports_so(data: bytes, tmp: Path) -> set[str]:
    lib = tmp / "lib.so"
    lib.write_bytes(data)
    out = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True,
                         text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if " T " in line}


def _exports_dll(data: bytes, tmp: Path) -> set[str]:
    lib = tmp / "lib.dll"
    lib.write_bytes(data)
    out = subprocess.run(["objdump", "-p", str(lib)], capture_output=True, text=True,
                         check=True).stdout
    table = out.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    return {line.split()[-1] for line in table.splitlines() if line.strip().startswith("[")}


@pytest.mark.parametrize("which", [*native3.FMI3_MODELS, "ME 2.0", "ME 3.0"])
def test_windows_binary_exports_the_same_fmi_api(fmus, which, tmp_path):
    """With a MinGW-w64 cross compiler (sea_fmu.fmu.crossbuild) every new FMU carries a
    Windows DLL (binaries/x86_64-windows for FMI 3.0, win64 for FMI 2.0) exporting exactly
    the FMI functions of the Linux library."""
    from sea_fmu.fmu import crossbuild

    if "win64" not in crossbuild.available() or not shutil.which("objdump") \
            or not shutil.which("nm"):
        pytest.skip("no win64 cross compiler, nm or objdump: " + "; ".join(crossbuild.notes()))
    if which.startswith("ME"):
        version = which.split()[1]
        path, ident = native3.build_me_fmus(versions=[version])[version], native3.ME_MODEL
    else:
        path, ident, version = fmus["3.0"][which], which, "3.0"
    linux, windows = ("x86_64-linux", "x86_64-windows") if version == "3.0" \
        else ("linux64", "win64")
    with zipfile.ZipFile(path) as z:
        so = z.read(f"binaries/{linux}/{ident}.so")
        dll = z.read(f"binaries/{windows}/{ident}.dll")
    exports = _exports_so(so, tmp_path)
    assert exports == _exports_dll(dll, tmp_path)
    prefix = "fmi3" if version == "3.0" else "fmi2"
    assert exports and all(name.startswith(prefix) for name in exports)
