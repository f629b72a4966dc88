"""The three FMUs: build, interface, validation and standalone simulation.

The shared helpers (:func:`session_fmus`, :class:`Slave`) are in ``fmu_harness.py``.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
import waits
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_harness import MODELS, BuiltFmu, Slave, session_fmus

import sea_fmu
from sea_fmu.core import interface
from sea_fmu.fmu.build import (
    RECIPES,
    BuildError,
    build_fmus,
    bundle_tag,
    default_cache_dir,
    fingerprint,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict[str, BuiltFmu]:
    return session_fmus(tmp_path_factory)


# The released interface: value reference = position. Append-only (sea_fmu/core/interface.py):
# a change here means users' wiring breaks.
RELEASED = {
    "SeaPlant": [
        "sea_fmu_version", "J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max", "r_winch",
        "load_mode", "J_L", "b_L", "spring_free_length", "spring_max_length",
        "spring_pretension", "stop_stiffness_ratio", "encoder_resolution", "noise_variance",
        "seed", "max_substep", "phi_A0", "phi_L0", "omega_d", "phi_L_in", "tau_h", "tau_L",
        "tau_L_meas", "phi_A", "omega_A", "phi_L", "omega_L", "omega_cmd", "slack", "at_stop"],
    "SeaController": [
        "sea_fmu_version", "mode", "structure", "rho", "lam", "k", "Kp", "Ki", "J_A", "b_f",
        "K_s", "K_pv", "K_iv", "omega_max", "Ts", "I_d", "B_d", "compensator",
        "compensator_kind", "compensator_cutoff_hz", "method", "T_f", "tau_ref", "phi_L_ref",
        "tau_meas", "phi_L_meas", "omega_d", "tau_d"],
    "HumanArm": [
        "sea_fmu_version", "K_h", "B_h", "amplitude", "frequency", "offset", "pulse_time",
        "pulse_amplitude", "pulse_duration", "phi_L", "omega_L", "tau_h"],
}

# docs/fmu_interface.md: inputs and outputs by causality (the public API).
DESIGN_IO = {
    "SeaPlant": ({"omega_d", "phi_L_in", "tau_h"},
                 {"tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L", "omega_L", "omega_cmd"}),
    "SeaController": ({"tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas"}, {"omega_d", "tau_d"}),
    "HumanArm": ({"phi_L", "omega_L"}, {"tau_h"}),
}


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_reports_no_problems(built_fmus, model):
    assert validate_fmu(str(built_fmus[model].path)) == []


@pytest.mark.parametrize("model", MODELS)
def test_value_references_are_append_only(model):
    names = [v.name for v in interface.variables(model)]
    assert names[:len(RELEASED[model])] == RELEASED[model]


@pytest.mark.parametrize("model", MODELS)
def test_model_description_is_the_interface_table(built_fmus, model):
    md = built_fmus[model].md
    table = interface.variables(model)
    assert md.coSimulation.modelIdentifier == model
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.version == sea_fmu.__version__
    assert len(md.modelVariables) == len(table)
    for vr, (sv, v) in enumerate(zip(md.modelVariables, table, strict=True)):
        assert (sv.name, sv.valueReference, sv.causality, sv.variability, sv.type) == \
            (v.name, vr, v.causality, v.variability, v.type)
        assert sv.description == v.description and sv.description.endswith("]")
        if sv.type == "Real":
            assert sv.unit == v.unit and sv.description.endswith(f"[{sv.unit}]")
        else:
            assert sv.unit is None and sv.description.endswith("[1]")
        if sv.causality == "output":
            assert sv.initial == "exact"
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert (inputs, outputs) == DESIGN_IO[model]


@pytest.mark.parametrize("model", MODELS)
def test_model_structure_declares_the_direct_feedthrough(built_fmus, model):
    """Only HumanArm's tau_h depends on inputs at the same instant; the others need doStep."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(built_fmus[model].path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    names = [sv.get("name") for sv in root.iter("ScalarVariable")]
    unknowns = root.findall("ModelStructure/Outputs/Unknown")
    assert [names[int(u.get("index")) - 1] for u in unknowns] == sorted(
        DESIGN_IO[model][1], key=names.index)
    for u in unknowns:
        output = names[int(u.get("index")) - 1]
        deps = {names[int(i) - 1] for i in u.get("dependencies").split()}
        assert deps == set(interface.MODELS[model].feedthrough.get(output, ())), output


def test_integer_codes_are_documented():
    for model, name, codes in (("SeaPlant", "load_mode", ("0 fixed", "1 prescribed", "2 free")),
                               ("SeaController", "mode", ("0 torque", "1 impedance")),
                               ("SeaController", "structure", ("0 2-DOF", "1 PI")),
                               ("SeaController", "method", ("0 Tustin", "1 zero-order hold")),
                               ("SeaController", "compensator_kind", ("0 the paper", "1 inverse"))):
        _, v = interface.variable(model, name)
        for code in codes:
            assert code in v.description, (name, code)


def test_interface_markdown_lists_every_variable():
    md = interface.interface_markdown()
    for model in MODELS:
        assert f"### {model}" in md
        for vr, v in enumerate(interface.variables(model)):
            assert f"| {vr} | `{v.name}` |" in md


@pytest.mark.parametrize("model", MODELS)
def test_simulates_standalone_with_defaults(built_fmus, model):
    result = fmpy.simulate_fmu(str(built_fmus[model].path))
    assert result["time"][0] == 0.0 and result["time"][-1] == pytest.approx(1.0)
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name])), name


@pytest.mark.parametrize("model", MODELS)
def test_bundle_carries_its_code_under_names_of_its_own(built_fmus, model):
    """resources/ holds the script, a package named after the build, requirements.txt."""
    tag = bundle_tag(fingerprint(model))
    with zipfile.ZipFile(built_fmus[model].path) as z:
        names = set(z.namelist())
        reqs = z.read("resources/requirements.txt").decode().split()
        top = z.read("resources/slavemodule.txt").decode()
    assert {r.split(">=")[0] for r in reqs} == {"numpy", "scipy"}
    assert top == f"{RECIPES[model].script.removesuffix('.py')}_{tag}"
    assert f"resources/{top}.py" in names
    for mod in ("__init__", "params", "controller", "plant", "human", "interface"):
        assert f"resources/seafmu_{tag}/core/{mod}.py" in names
    assert f"resources/seafmu_{tag}/slave_base.py" in names
    assert f"resources/seafmu_{tag}/_pythonfmu/fmi2slave.py" in names
    shared = [n for n in names if n.startswith("resources/")
              and n.split("/")[1] not in (f"{top}.py", f"seafmu_{tag}", "requirements.txt",
                                          "slavemodule.txt")]
    assert shared == []  # no resources/sea_fmu, resources/pythonfmu or shared helper


def test_rebuild_is_byte_identical(built_fmus, tmp_path):
    again = build_fmus(tmp_path, force=True)
    for model in MODELS:
        assert again[model].read_bytes() == built_fmus[model].path.read_bytes(), model


def test_up_to_date_fmus_are_reused_and_stale_ones_rebuilt(tmp_path):
    first = build_fmus(tmp_path, names=["HumanArm"])["HumanArm"]
    mtime = first.stat().st_mtime_ns
    assert (tmp_path / "HumanArm.stamp").read_text() == fingerprint("HumanArm")
    assert build_fmus(tmp_path, names=["HumanArm"])["HumanArm"].stat().st_mtime_ns == mtime
    (tmp_path / "HumanArm.stamp").write_text("stale")
    build_fmus(tmp_path, names=["HumanArm"])
    assert (tmp_path / "HumanArm.stamp").read_text() == fingerprint("HumanArm")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["HumanArm.fmu", "HumanArm.stamp"]


def test_build_rejects_unknown_names_and_unwritable_folders(tmp_path):
    with pytest.raises(BuildError, match="unknown FMU 'Plant'"):
        build_fmus(tmp_path, names=["Plant"])
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(BuildError, match="cannot create the FMU folder"):
        build_fmus(blocker / "sub")


def test_default_cache_is_per_version_and_overridable(monkeypatch, tmp_path):
    monkeypatch.setenv("SEA_FMU_CACHE", str(tmp_path))
    assert default_cache_dir() == tmp_path / sea_fmu.__version__ / "fmus"
    monkeypatch.delenv("SEA_FMU_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    if sys.platform != "win32":
        assert default_cache_dir() == tmp_path / "xdg" / "sea-fmu" / sea_fmu.__version__ / "fmus"


def test_cli_build_prints_the_paths(built_fmus, tmp_path):
    from typer.testing import CliRunner

    from sea_fmu.cli.app import app

    out = built_fmus["SeaPlant"].path.parent
    result = CliRunner().invoke(app, ["build", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for model in MODELS:
        assert f"{model}: {out / (model + '.fmu')}" in result.output
    blocker = tmp_path / "file"
    blocker.write_text("x")
    bad = CliRunner().invoke(app, ["build", "--out", str(blocker / "sub")])
    assert bad.exit_code == 2
    assert "Traceback" not in bad.output and len(bad.output.strip().splitlines()) == 1


def test_fmu_runs_its_bundled_core_without_sea_fmu_imported(built_fmus, tmp_path):
    """In a fresh host that has not imported sea_fmu, the FMU imports its own copy.

    The host also exits cleanly (status 0): see ``_guard_exit`` in seafmu_slave_base.
    """
    tag = bundle_tag(fingerprint("SeaController"))
    script = textwrap.dedent(f"""
        import sys
        from fmpy import read_model_description, extract
        from fmpy.fmi2 import FMU2Slave
        assert "sea_fmu" not in sys.modules
        path = {str(built_fmus["SeaController"].path)!r}
        md = read_model_description(path)
        d = extract(path, unzipdir={str(tmp_path / "unzip")!r})
        f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="SeaController",
                      instanceName="c")
        f.instantiate(loggingOn=True)
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        f.setReal([22], [0.01])
        f.doStep(0.0, 1e-3)
        print(f.getReal([26])[0])
        loaded = [m for m in sys.modules if m.startswith(("sea_fmu", "seafmu", "pythonfmu"))]
        print(";".join(f"{{m}}={{getattr(sys.modules[m], '__file__', None)}}" for m in loaded))
        print(len(sys.modules["seafmu_{tag}.slave_base"]._EXIT_GUARDED))
        f.terminate()
        f.freeInstance()
    """)
    assert interface.variable("SeaController", "tau_ref")[0] == 22
    assert interface.variable("SeaController", "omega_d")[0] == 26
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=tmp_path, timeout=waits.SUBPROCESS)
    assert run.returncode == 0, run.stderr
    omega, loaded, guarded = run.stdout.split()
    assert float(omega) > 0.0
    assert guarded == "1"  # the exit-time workaround of the bundle's slave_base is armed
    resources = (tmp_path / "unzip" / "resources").resolve()
    modules = dict(item.split("=", 1) for item in loaded.split(";"))
    assert f"seafmu_{tag}.core.controller" in modules
    assert f"seafmu_{tag}.slave_base" in modules and f"seafmu_{tag}._pythonfmu" in modules
    for name, file in modules.items():
        assert name.startswith((f"seafmu_{tag}", f"seafmu_controller_{tag}")), name
        assert Path(file).resolve().is_relative_to(resources), (name, file)


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_exposes_the_version_it_was_built_from(built_fmus, model):
    s = Slave(built_fmus[model])
    assert s.get("sea_fmu_version") == sea_fmu.__version__
    s.free()


def test_read_model_description_of_every_fmu(built_fmus):
    for model in MODELS:
        md = read_model_description(str(built_fmus[model].path), validate=True)
        assert md.defaultExperiment.stopTime == "1.0"


def test_every_model_of_the_interface_has_a_recipe():
    """The models and their capabilities are listed once, in sea_fmu.core.interface."""
    from sea_fmu.fmu.native import NATIVE_MODELS

    assert tuple(RECIPES) == tuple(interface.MODELS)
    assert interface.DEFAULT_BUILD == MODELS
    assert tuple(NATIVE_MODELS) == interface.NATIVE
