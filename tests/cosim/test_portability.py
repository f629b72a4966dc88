"""The FMUs outside sea-fmu: any combination, any load order, any host, own code only.

Every host here is a fresh interpreter started with ``-I`` (no working
directory or user site on ``sys.path``) that never imports sea_fmu: it loads
the FMUs with fmpy alone, runs each for a few steps and reports what it
computed and which modules it loaded. A pythonfmu FMU runs inside the host's
Python, where ``sys.modules`` is shared, so the checks are

* every FMU alone gives a reference result;
* all five kinds in one host, in every one of the 120 load orders, give the
  same results bit for bit;
* two builds of SeaPlant that differ (a changed default spring stiffness, so a
  different fingerprint) each run their own code side by side;
* a host that has imported a decoy ``sea_fmu`` and a decoy ``pythonfmu`` first
  (whose plant is twice as stiff, whose Fmi2Slave raises) gets the
  same results, and the FMUs' modules all come from their own resources;
* a virtual environment with nothing but fmpy, numpy and scipy runs them.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import textwrap
import venv
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import waits

from sea_fmu.core.plant import SeaPlantModel
from sea_fmu.fmu import build
from sea_fmu.hil.rig import VirtualRig

pytestmark = pytest.mark.slow

KINDS = ("SeaPlant", "SeaController", "HumanArm", "SeaPlantBridge", "SignalSource")
STEPS = 60
H = 1e-3

#: Per kind: parameters and constant inputs of the short run, and the output compared.
RUNS = {
    "SeaPlant": ({"noise_variance": 0.01, "seed": 3}, {"omega_d": 2.0}, "tau_L_meas"),
    "SeaController": ({}, {"tau_ref": 0.01, "tau_meas": 0.002}, "omega_d"),
    "HumanArm": ({"amplitude": 0.1, "frequency": 2.0}, {"phi_L": 0.05, "omega_L": 0.3}, "tau_h"),
    "SeaPlantBridge": ({}, {"omega_d": 2.0}, "tau_L_meas"),
    "SignalSource": ({"kind": 3, "amplitude": 0.033, "frequency": 2.0}, {}, "y"),
}

HOST = r"""
import json, os, sys
spec = json.loads(sys.argv[1])
for folder in spec.get("decoys", []):
    sys.path.insert(0, folder)
    import sea_fmu, pythonfmu  # noqa: F401  (the decoys, imported first)
    assert sea_fmu.__file__.startswith(folder), sea_fmu.__file__
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

insts = []
for k, item in enumerate(spec["fmus"]):
    md = read_model_description(item["path"])
    vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    d = extract(item["path"], unzipdir=os.path.join(spec["tmp"], f"u{k}"))
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"i{k}")
    f.instantiate(loggingOn=False)
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    for name, value in item["parameters"].items():
        ref, typ = vr[name]
        if typ == "Real":
            f.setReal([ref], [float(value)])
        elif typ == "String":
            f.setString([ref], [str(value)])
        else:
            f.setInteger([ref], [int(value)])
    f.exitInitializationMode()
    insts.append((f, vr, item, d))
out = {item["label"]: [] for _, _, item, _ in insts}
for n in range(spec["steps"]):
    for f, vr, item, _ in insts:
        for name, value in item["inputs"].items():
            f.setReal([vr[name][0]], [float(value)])
        f.doStep(n * spec["h"], spec["h"])
        out[item["label"]].append(f.getReal([vr[item["output"]][0]])[0])
modules = {}
for name, mod in list(sys.modules.items()):
    file = getattr(mod, "__file__", None) or ""
    if name.split(".")[0] in ("sea_fmu", "pythonfmu") or name.startswith("seafmu"):
        modules[name] = file
for f, _, _, _ in insts:
    f.terminate()
    f.freeInstance()
print(json.dumps({"results": out, "modules": modules,
                  "folders": {item["label"]: str(d) for _, _, item, d in insts}}))
sys.stdout.flush()
os._exit(0)
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("portable")
    paths = build.build_fmus(folder / "fmus", names=KINDS)
    return paths


STIFF = ("K_s: float = 2 * 0.0242", "K_s: float = 4 * 0.0242")


@pytest.fixture(scope="module")
def stiffer_plant(tmp_path_factory) -> Path:
    """A second SeaPlant build whose core says K_s = 4 x 0.0242 N.m/rad by default."""
    folder = tmp_path_factory.mktemp("stiffer")
    original, before = build._inputs, build.fingerprint("SeaPlant")

    def inputs(name):
        files = dict(original(name))
        text = files["core/params.py"].decode()
        assert STIFF[0] in text
        files["core/params.py"] = text.replace(*STIFF).encode()
        return files

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(build, "_inputs", inputs)
        assert build.fingerprint("SeaPlant") != before
        return build.build_fmus(folder, names=["SeaPlant"])["SeaPlant"]


@pytest.fixture(scope="module")
def decoy(tmp_path_factory) -> Path:
    """A ``sea_fmu`` whose plant is twice as stiff and a ``pythonfmu`` that breaks if used."""
    folder = tmp_path_factory.mktemp("decoy")
    pkg = folder / "sea_fmu"
    real = Path(build.__file__).resolve().parents[1]
    (pkg / "core").mkdir(parents=True)
    (pkg / "__init__.py").write_text('__version__ = "99.0-decoy"\n')
    for src in (real / "core").glob("*.py"):
        text = src.read_text()
        if src.name == "params.py":  # a silently different plant, as a modified copy would be
            assert STIFF[0] in text
            text = text.replace(*STIFF)
        (pkg / "core" / src.name).write_text(text)
    (folder / "pythonfmu").mkdir()
    (folder / "pythonfmu" / "__init__.py").write_text(
        "class Fmi2Slave:\n    def __init__(self, *a, **k):\n"
        "        raise RuntimeError('decoy pythonfmu used')\n")
    return folder


def _rig() -> VirtualRig:
    """A rig for one host's bridge. Its session starts at the bridge's HELLO, and its
    first step comes after the host has loaded every FMU ordered after the bridge: on a
    busy machine that took over 5 s, so its watchdog and its wait for the HELLO are as
    long as the host may run (waits.RIG_WATCHDOG); the session ends at the bridge's STOP."""
    return VirtualRig(SeaPlantModel(noise_variance=0.01, seed=3), timeout=waits.RIG_WATCHDOG,
                      wait=waits.RIG_FIRST_HELLO).start()


def _host(items: list[dict], tmp: Path, python: str = sys.executable,
          decoys: tuple[Path, ...] = ()) -> dict:
    """Run the host on ``items`` (a virtual rig is started for each bridge)."""
    rigs = []
    for item in items:
        if item["kind"] == "SeaPlantBridge":
            rig = _rig()
            rigs.append(rig)
            # a reply missed would hold the bridge's outputs and change its result
            item["parameters"] = {**item["parameters"], "port": rig.port,
                                  "timeout": waits.REPLY_TIMEOUT}
    spec = {"fmus": items, "steps": STEPS, "h": H, "tmp": str(tmp),
            "decoys": [str(d) for d in decoys]}
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        proc = subprocess.run([python, "-I", "-c", textwrap.dedent(HOST), json.dumps(spec)],
                              capture_output=True, text=True, timeout=waits.SUBPROCESS,
                              cwd=tmp)
    finally:
        for rig in rigs:  # ended by the bridge's STOP; stopped here if the host died first
            rig.stop()
            rig.join(waits.JOIN)
            rig.close()
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _item(kind: str, path: Path, label: str | None = None) -> dict:
    params, inputs, output = RUNS[kind]
    return {"kind": kind, "label": label or kind, "path": str(path), "parameters": dict(params),
            "inputs": inputs, "output": output}


@pytest.fixture(scope="module")
def alone(fmus, tmp_path_factory) -> dict[str, list[float]]:
    """Each kind's result in a host of its own."""
    tmp = tmp_path_factory.mktemp("alone")
    out = {}
    for kind in KINDS:
        res = _host([_item(kind, fmus[kind])], tmp / kind)
        out[kind] = res["results"][kind]
        assert any(v != 0.0 for v in out[kind]), kind  # the run did something
    return out


def _own_modules(res: dict) -> None:
    """Every FMU module comes from the resources of the FMU that loaded it; nothing shared."""
    folders = {Path(d).resolve() / "resources" for d in res["folders"].values()}
    for name, file in res["modules"].items():
        assert name.startswith("seafmu"), f"the host loaded {name} ({file})"
        assert any(Path(file).resolve().is_relative_to(f) for f in folders), (name, file)


ORDERS = list(itertools.permutations(KINDS))


def test_every_load_order_gives_each_fmu_its_own_result(fmus, alone, tmp_path):
    """All 120 orders of the five kinds in one host each (two hosts at a time)."""
    def one(k_order):
        k, order = k_order
        res = _host([_item(kind, fmus[kind]) for kind in order], tmp_path / f"o{k}")
        return order, res

    with ThreadPoolExecutor(max_workers=2) as pool:
        for order, res in pool.map(one, enumerate(ORDERS)):
            for kind in KINDS:
                assert res["results"][kind] == alone[kind], (order, kind)
            _own_modules(res)
    assert len(ORDERS) == 120


def test_two_builds_of_the_plant_run_side_by_side(fmus, stiffer_plant, alone, tmp_path):
    stiff_alone = _host([_item("SeaPlant", stiffer_plant, "stiff")], tmp_path / "a")
    assert stiff_alone["results"]["stiff"] != alone["SeaPlant"]  # it is another plant
    for order in (("SeaPlant", "stiff"), ("stiff", "SeaPlant")):
        items = [_item("SeaPlant", fmus["SeaPlant"] if label == "SeaPlant" else stiffer_plant,
                       label) for label in order]
        res = _host(items, tmp_path / "-".join(order))
        assert res["results"]["SeaPlant"] == alone["SeaPlant"], order
        assert res["results"]["stiff"] == stiff_alone["results"]["stiff"], order
        _own_modules(res)
        tags = {name.split(".")[0] for name in res["modules"]}
        assert len({t.rsplit("_", 1)[-1] for t in tags}) == 2  # two bundles, no shared name


def test_a_decoy_sea_fmu_in_the_host_changes_nothing(fmus, alone, decoy, tmp_path):
    res = _host([_item(kind, fmus[kind]) for kind in KINDS], tmp_path, decoys=(decoy,))
    for kind in KINDS:
        assert res["results"][kind] == alone[kind], kind
    foreign = {n: f for n, f in res["modules"].items() if not n.startswith("seafmu")}
    assert set(foreign) >= {"sea_fmu", "pythonfmu"}  # the host did import the decoys
    assert all(Path(f).resolve().is_relative_to(decoy.resolve()) for f in foreign.values())
    _own_modules({**res, "modules": {n: f for n, f in res["modules"].items()
                                     if n.startswith("seafmu")}})


@pytest.fixture(scope="module")
def bare_python(tmp_path_factory) -> str:
    """A virtual environment with fmpy, numpy and scipy only (no sea-fmu, no pythonfmu)."""
    folder = tmp_path_factory.mktemp("bare-venv")
    venv.EnvBuilder(with_pip=True).create(folder)
    python = folder / "bin" / "python"
    proc = subprocess.run([str(python), "-m", "pip", "install", "-q", "fmpy", "numpy", "scipy"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    check = subprocess.run([str(python), "-I", "-c", "import importlib.util as u; "
                            "print(u.find_spec('sea_fmu'), u.find_spec('pythonfmu'))"],
                           capture_output=True, text=True, timeout=waits.SUBPROCESS,
                           cwd=folder)
    assert check.stdout.split() == ["None", "None"], check.stdout
    return str(python)


def _agree(got: list[float], want: list[float]) -> bool:
    """Equal to 1e-12 of the reference's range: what two builds of numpy and scipy may
    differ by (the last digits of a LAPACK or libm result), far below any other plant
    (the decoy's, twice as stiff, differs by order one)."""
    want_a, got_a = np.asarray(want), np.asarray(got)
    return got_a.shape == want_a.shape and bool(
        np.all(np.abs(got_a - want_a) <= 1e-12 * max(np.ptp(want_a), np.abs(want_a).max())))


def test_a_python_with_only_fmpy_numpy_scipy_runs_every_fmu(fmus, alone, bare_python, tmp_path):
    """The bare environment installs the newest numpy and scipy, not necessarily those
    of the environment that computed ``alone``: the results agree to a tolerance, not
    bit for bit (the other tests here compare runs of one interpreter, bit for bit)."""
    res = _host([_item(kind, fmus[kind]) for kind in KINDS], tmp_path, python=bare_python)
    for kind in KINDS:
        assert _agree(res["results"][kind], alone[kind]), (kind, res["results"][kind],
                                                           alone[kind])
    _own_modules(res)
