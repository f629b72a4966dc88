"""The Model Exchange plant in the co-simulation layer: fmi.py reads and
instantiates an ME FMU, the compiled loop refuses it (the Python master integrates it),
scenarios name ``fmu: SeaPlantME`` with a ``solver:``, and ``sea-fmu run`` on
scenarios/load_fixed_sine_me.yaml reproduces the co-simulation plant's Fig. 9 run.

Tolerance: max |tau_L difference| <= 1e-6 N.m for CVODE at rtol 1e-10, the one stated
for the ME plant in docs/fmi3_and_me.md and tests/fmu/test_model_exchange.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from sea_fmu.cosim import fmi, me, runner
from sea_fmu.cosim.compiled import CompiledLoopUnsupported, compiled_plan
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.plan import InstanceConfig
from sea_fmu.cosim.scenario.checks import validate_against_fmus
from sea_fmu.cosim.scenario.load import load_scenario
from sea_fmu.cosim.scenario.schema import ScenarioError
from sea_fmu.fmu import native3

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ME_SCENARIO = ROOT / "scenarios" / "load_fixed_sine_me.yaml"
#: max |tau_L(ME, CVODE rtol 1e-10) - tau_L(CS, RK4 substeps)| [N.m]
TOL_CVODE = 1e-6
#: The run compared: the metrics' window (after 1 s) and half a period more [s].
STOP = 1.5


@pytest.fixture(scope="module")
def me_fmus():
    return native3.build_me_fmus()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_model_info_reads_and_instantiate_makes_a_me_slave(me_fmus, version):
    info = fmi.model_info(me_fmus[version])
    assert fmi.is_model_exchange(info) and "tau_L" in info.variables
    inst = fmi.instantiate(info, "plant", me.MeSettings("rk4", substeps=4))
    try:
        assert isinstance(inst, me.MeSlave) and inst.settings.solver == "rk4"
        raw = fmi.raw_functions(inst)
        assert raw.component == inst.component
    finally:
        inst.freeInstance()


@pytest.fixture(scope="module")
def cs_fmus():
    from sea_fmu.fmu import native

    return {"2.0": native.build_native_fmus(), "3.0": native3.build_fmi3_fmus()}


def _fig9_master(paths, structure: int, stop: float = 0.5) -> Master:
    from sea_fmu.core.sources import Sine
    from sea_fmu.cosim.plan import Connection

    ctrl = {"mode": 0, "structure": structure, **({"Kp": 204.0, "Ki": 111.0}
                                                   if structure else {})}
    conns = [Connection(("controller", "omega_d"), ("plant", "omega_d")),
             Connection(("plant", "tau_L_meas"), ("controller", "tau_meas")),
             Connection(("plant", "phi_L"), ("controller", "phi_L_meas"))]
    return Master([InstanceConfig("controller", paths["SeaController"], ctrl),
                   InstanceConfig("plant", paths["SeaPlant"],
                                  {"load_mode": 0, "noise_variance": 0.01, "seed": 1})],
                  conns, sources={("controller", "tau_ref"): Sine(0.033, 2.0)},
                  record=[("plant", "tau_L"), ("plant", "tau_L_meas"),
                          ("controller", "omega_d"), ("plant", "slack")],
                  start=0.0, stop=stop, step=1e-3)


@pytest.mark.parametrize("structure", [0, 1], ids=["two_dof", "pi"])
def test_master_runs_fig9_on_the_fmi3_fmus_as_on_the_fmi2_ones(cs_fmus, structure):
    """FMI 3.0 co-simulation controller and plant (noise on): the same record, bit for
    bit, as the FMI 2.0 FMUs (same model code, fixedInternalStepSize = Ts)."""
    ref = _fig9_master(cs_fmus["2.0"], structure).run()
    m3 = _fig9_master(cs_fmus["3.0"], structure)
    with pytest.raises(CompiledLoopUnsupported, match="FMI 3.0 FMU"):
        compiled_plan(m3)
    got = m3.run()
    assert np.max(np.abs(ref["plant.tau_L"])) > 0.02
    for name in ref.dtype.names:
        assert np.array_equal(got[name], ref[name]), name


def test_the_compiled_loop_refuses_a_me_plant(me_fmus):
    m = Master([InstanceConfig("plant", me_fmus["2.0"], {})], stop=0.01)
    with pytest.raises(CompiledLoopUnsupported, match="'plant'.*Model Exchange"):
        compiled_plan(m)


def _cs_twin(tmp_path: Path) -> Path:
    """load_fixed_sine_me.yaml with the co-simulation SeaPlant (noise off as well)."""
    doc = yaml.safe_load(ME_SCENARIO.read_text())
    doc["name"] = "load_fixed_sine_cs_twin"
    doc["instances"]["plant"]["fmu"] = "SeaPlant"
    del doc["instances"]["plant"]["solver"]
    path = tmp_path / "cs.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_run_me_scenario_reproduces_the_co_simulation_plant(tmp_path):
    """Fig. 9 (2-DOF and PI), native controller: SeaPlantME (CVODE) against SeaPlant."""
    kw = {"stop_time": STOP, "plots": False, "progress": False, "native": True}
    got = runner.run(ME_SCENARIO, out_dir=tmp_path / "me", **kw)
    ref = runner.run(_cs_twin(tmp_path), out_dir=tmp_path / "cs", **kw)
    assert sorted(got.variants) == sorted(ref.variants) == ["pi", "two_dof"]
    for name, v in got.variants.items():
        assert v.engine == "python"      # the compiled loop refuses the ME plant
        r = ref.variants[name]
        assert np.max(np.abs(r.data["plant.tau_L"])) > 0.02
        assert np.max(np.abs(v.data["plant.tau_L"] - r.data["plant.tau_L"])) <= TOL_CVODE
        rms = v.metrics["tracking"]["rms_error"]
        assert rms == pytest.approx(r.metrics["tracking"]["rms_error"], rel=1e-4)


def _write(tmp_path: Path, plant: dict) -> Path:
    doc = yaml.safe_load(ME_SCENARIO.read_text())
    doc["instances"]["plant"] = plant
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


ME = {"fmu": "SeaPlantME", "parameters": {"load_mode": 0, "noise_variance": 0.0}}
BAD = [
    ({**ME, "solver": {"method": "bdf"}}, "solver", "instances.plant.solver",
     "method: must be one of"),
    ({**ME, "solver": {"rtol": 2.0}}, "solver", "instances.plant.solver",
     "rtol: must be in (0, 1)"),
    ({**ME, "solver": {"method": "rk4", "substeps": 0}}, "solver", "instances.plant.solver",
     "substeps: must be a whole number >= 1"),
    ({**ME, "solver": {"order": 2}}, "order", "instances.plant.solver.order",
     "unknown key 'order'"),
]


@pytest.mark.parametrize("plant, key, path, message", BAD,
                         ids=["method", "rtol", "substeps", "unknown-key"])
def test_a_bad_solver_is_named_with_its_line(tmp_path, plant, key, path, message):
    f = _write(tmp_path, plant)
    with pytest.raises(ScenarioError) as err:
        load_scenario(f)
    line = next(i for i, t in enumerate(f.read_text().splitlines(), 1)
                if t.strip().startswith(f"{key}:"))
    assert [p for p in err.value.problems
            if p.startswith(f"{f}:{line}: {path}: ") and message in p
            and "did you mean" not in p], err.value.problems


REFUSED = [
    ({"fmu": "SeaPlant", "parameters": {"load_mode": 0}, "solver": {"method": "rk4"}},
     "instances.plant.solver", "a solver is for a Model Exchange FMU"),
    ({"fmu": "SeaPlantME", "parameters": {"load_mode": 0, "T_d": 0.002}},
     "instances.plant.parameters.T_d", "no input delay"),
    ({"fmu": "SeaPlantME", "parameters": {"load_mode": 0, "K_s": -1.0}},
     "instances.plant.parameters.K_s", "K_s"),
]


@pytest.mark.parametrize("plant, path, message", REFUSED,
                         ids=["solver-on-cs", "T_d-on-me", "shared-parameter"])
def test_validate_refuses_what_the_me_plant_refuses(tmp_path, plant, path, message):
    with pytest.raises(ScenarioError) as err:
        validate_against_fmus(load_scenario(_write(tmp_path, plant)))
    assert any(path in p and message in p for p in err.value.problems), err.value.problems


def test_the_solver_reaches_the_master(tmp_path):
    """An euler solver of 2 substeps is what the instance integrates with (its result
    differs from CVODE's by more than the CVODE tolerance)."""
    plant = {**ME, "solver": {"method": "euler", "substeps": 2}}
    kw = {"stop_time": 0.3, "plots": False, "progress": False, "native": True,
          "variants": ["two_dof"]}
    euler = runner.run(_write(tmp_path, plant), out_dir=tmp_path / "e", **kw)
    cvode = runner.run(ME_SCENARIO, out_dir=tmp_path / "c", **kw)
    d = euler.variants["two_dof"].data["plant.tau_L"] - cvode.variants["two_dof"].data[
        "plant.tau_L"]
    assert np.max(np.abs(d)) > 10 * TOL_CVODE


# ---------------------------------------------------------------------------- sea-fmu build
def test_build_native_fmi_both_gives_fmus_that_validate(cli, tmp_path):
    """``sea-fmu build --native --fmi both SeaPlant SeaPlantME``: the FMI 2.0 and 3.0
    co-simulation plant and the ME plant in both versions, each clean in fmpy."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from sea_fmu.cli.app import app

    r = cli.invoke(app, ["build", "--native", "--fmi", "both", "SeaPlant", "SeaPlantME",
                         "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    paths = dict(line.split(": ", 1) for line in r.output.splitlines()
                 if not line.startswith("sea-fmu: "))  # notes (no win64 compiler...)
    want = {"SeaPlant": ("2.0", "cs", tmp_path / "SeaPlant.fmu"),
            "SeaPlant (FMI 3.0)": ("3.0", "cs", tmp_path / "fmi3" / "SeaPlant.fmu"),
            "SeaPlantME (FMI 2.0 ME)": ("2.0", "me", tmp_path / "me" / "fmi2" / "SeaPlantME.fmu"),
            "SeaPlantME (FMI 3.0 ME)": ("3.0", "me", tmp_path / "me" / "fmi3" / "SeaPlantME.fmu")}
    assert sorted(paths) == sorted(want)
    for label, (version, kind, path) in want.items():
        assert Path(paths[label]) == path
        md = read_model_description(str(path))
        assert md.fmiVersion == version
        assert (md.coSimulation is not None, md.modelExchange is not None) == \
            ((True, False) if kind == "cs" else (False, True)), label
        assert validate_fmu(str(path)) == [], label


@pytest.mark.parametrize("args, culprit", [
    (["--fmi", "3"], "--fmi 3: only the native FMUs"),
    (["--native", "--fmi", "4"], "--fmi 4: expected 2, 3 or both"),
    (["SeaPlantME"], "SeaPlantME: the Model Exchange plant is a native C FMU only"),
], ids=["not-native", "bad-version", "me-not-native"])
def test_build_refuses_a_bad_fmi_switch(cli, tmp_path, args, culprit):
    from sea_fmu.cli.app import app

    r = cli.invoke(app, ["build", *args, "--out", str(tmp_path)])
    assert r.exit_code == 2 and culprit in r.output, r.output
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------- the 1.0 K_s task
def _impedance_1ks(tmp_path: Path, name: str, controller: str, plant: str,
                   solver: dict | None = None) -> Path:
    """scenarios/impedance.yaml, compensated, I_d = 1.0 K_s only, on the given FMUs."""
    doc = yaml.safe_load((ROOT / "scenarios" / "impedance.yaml").read_text())
    doc["name"] = name
    doc["instances"]["controller"]["fmu"] = str(controller)
    doc["instances"]["plant"]["fmu"] = str(plant)
    if solver is not None:
        doc["instances"]["plant"]["solver"] = solver
    doc["variants"] = {"compensated": doc["variants"]["compensated"]}
    sweep = doc["grid"][0]
    k = sweep["labels"].index("Id_1.0Ks")
    sweep["values"], sweep["labels"] = [sweep["values"][k]], [sweep["labels"][k]]
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_run_impedance_1ks_on_fmi3_and_me_fmus(tmp_path, cs_fmus, me_fmus):
    """``sea-fmu run``'s runner on the 1.0 K_s impedance task: the FMI 3.0 co-simulation
    FMUs give the FMI 2.0 record bit for bit; the FMI 3.0 ME plant (CVODE) is within
    TOL_CVODE of it, and renders the same stiffness to 1e-4."""
    cs2, cs3 = cs_fmus["2.0"], cs_fmus["3.0"]
    kw = {"stop_time": STOP, "plots": False, "progress": False}
    runs = {}
    for name, ctl, plant, solver in [
            ("fmi2", cs2["SeaController"], cs2["SeaPlant"], None),
            ("fmi3", cs3["SeaController"], cs3["SeaPlant"], None),
            ("me3", cs2["SeaController"], me_fmus["3.0"], {"method": "cvode"})]:
        res = runner.run(_impedance_1ks(tmp_path, name, ctl, plant, solver),
                         out_dir=tmp_path / name, **kw)
        (runs[name],) = res.variants.values()
    ref = runs["fmi2"]
    assert ref.engine == "compiled" and runs["fmi3"].engine == runs["me3"].engine == "python"
    assert np.max(np.abs(ref.data["plant.tau_L"])) > 0.02
    for col in ref.data.dtype.names:
        assert np.array_equal(runs["fmi3"].data[col], ref.data[col]), col
    me_run = runs["me3"]
    assert np.max(np.abs(me_run.data["plant.tau_L"] - ref.data["plant.tau_L"])) <= TOL_CVODE
    assert me_run.metrics["stiffness"]["ratio"] == pytest.approx(
        ref.metrics["stiffness"]["ratio"], rel=1e-4)


@pytest.mark.parametrize("kind", ["cs3", "me3"])
def test_an_fmi3_fmu_s_error_reaches_the_master_by_name(cs_fmus, me_fmus, kind):
    """A refused parameter: the FMU's own message, routed to the run by instance name."""
    from sea_fmu.cosim.plan import SimulationError

    path = cs_fmus["3.0"]["SeaPlant"] if kind == "cs3" else me_fmus["3.0"]
    m = Master([InstanceConfig("plant", path, {"T_d": -1.0})], stop=0.01)
    with pytest.raises(SimulationError, match="T_d") as err:
        m.run()
    assert err.value.instance == "plant"
    assert any(i == "plant" and "T_d" in msg for i, _, _, msg in m.log), m.log


# ---------------------------------------------------------------------------- sea-fmu export-ssp
def test_export_ssp_fmi3_packs_the_fmi3_builds(cli, tmp_path):
    """``sea-fmu export-ssp --fmi 3``: the native controller as FMI 3.0 co-simulation,
    SeaPlantME as FMI 3.0 Model Exchange, the source as the native FMI 3.0 SignalSource
    (each clean in fmpy; --fmi 3 makes every component with a native build FMI
    3.0), SSP 1.0 connector types."""
    import io
    import zipfile

    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from sea_fmu.cli.app import app

    doc = {"name": "fig9_fmi3", "description": "Fig. 9 loop, exported as FMI 3.0",
           "time": {"start": 0.0, "stop": 1.0, "step": 0.001},
           "instances": {"controller": {"fmu": "SeaController", "native": True},
                         "plant": {"fmu": "SeaPlantME"}},
           "connections": [{"from": "controller.omega_d", "to": "plant.omega_d"},
                           {"from": "plant.tau_L_meas", "to": "controller.tau_meas"},
                           {"from": "plant.phi_L", "to": "controller.phi_L_meas"}],
           "sources": {"controller.tau_ref": {"kind": "sine", "amplitude": 0.033,
                                              "frequency": 2.0}}}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / "s.ssp"
    r = cli.invoke(app, ["export-ssp", str(path), "-o", str(out), "--fmi", "3"])
    assert r.exit_code == 0, r.output
    assert "no Python in the archive" in r.output and "FMI 2.0 components" not in r.output
    with zipfile.ZipFile(out) as z:
        ssd = z.read("SystemStructure.ssd").decode()
        fmus = {n: z.read(n) for n in z.namelist() if n.endswith(".fmu")}
    want = {"resources/controller.fmu": ("3.0", "cs"), "resources/plant.fmu": ("3.0", "me"),
            "resources/src_controller_tau_ref.fmu": ("3.0", "cs")}
    assert sorted(fmus) == sorted(want)
    for name, (version, kind) in want.items():
        f = tmp_path / name.replace("/", "_")
        f.write_bytes(fmus[name])
        md = read_model_description(str(f))
        assert md.fmiVersion == version and (md.modelExchange is not None) == (kind == "me")
        if version == "3.0":
            assert validate_fmu(str(f)) == [], name
    assert "Float64" not in ssd and "ssc:Real" in ssd
    assert zipfile.ZipFile(io.BytesIO(fmus["resources/plant.fmu"])).testzip() is None


def test_export_ssp_refuses_an_unknown_fmi_version(cli, tmp_path):
    from sea_fmu.cli.app import app

    r = cli.invoke(app, ["export-ssp", str(ME_SCENARIO), "-o", str(tmp_path / "x.ssp"),
                         "--variant", "two_dof", "--fmi", "4"])
    assert r.exit_code == 2 and "fmi: '4' is not an FMI version" in r.output, r.output


def test_export_ssp_carries_parameters_on_the_me_plant(cli, tmp_path):
    """The ME plant's parameters are the start values of a native copy built
    with them (declared in its model description and compiled in)."""
    import io
    import zipfile
    from xml.etree import ElementTree as ET

    from sea_fmu.cli.app import app

    doc = yaml.safe_load(ME_SCENARIO.read_text())
    doc["instances"]["plant"]["parameters"]["J_A"] = 7.0e-4  # not the default 6.9e-4
    scenario = tmp_path / "me.yaml"
    scenario.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / "x.ssp"
    r = cli.invoke(app, ["export-ssp", str(scenario), "-o", str(out), "--variant", "two_dof"])
    assert r.exit_code == 0, r.output
    with zipfile.ZipFile(out) as z, zipfile.ZipFile(io.BytesIO(z.read("resources/plant.fmu"))) as f:
        root = ET.fromstring(f.read("modelDescription.xml"))
        table = f.read("sources/model_variables.c").decode()
    starts = {sv.get("name"): sv[0].get("start") for sv in root.iter("ScalarVariable")}
    assert float(starts["J_A"]) == 7.0e-4 and starts["load_mode"] == "0"
    assert '"J_A", TYPE_REAL, CAUSALITY_PARAMETER, VARIABILITY_FIXED, 0.0007,' in table


def test_sea_fmu_run_accepts_fmi3_paths(cli, tmp_path, cs_fmus, me_fmus):
    """The CLI: a scenario naming the FMI 3.0 controller and the FMI 3.0 ME plant by path."""
    from sea_fmu.cli.app import app

    path = _impedance_1ks(tmp_path, "cli3", cs_fmus["3.0"]["SeaController"], me_fmus["3.0"],
                          {"method": "rk4", "substeps": 10})
    v = cli.invoke(app, ["validate", str(path)])
    assert v.exit_code == 0 and v.output.startswith(f"ok: {path}"), v.output
    r = cli.invoke(app, ["run", str(path), "--stop-time", "1.2", "--out", str(tmp_path / "o"),
                         "--no-plots"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o" / "compensated-Id_1.0Ks.csv").is_file()
