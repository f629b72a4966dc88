"""Parameter files (sea-fmu-params JSON): read back as written, refused with file and key,
accepted by ``sea-fmu design``, ``sea-fmu build --native`` and scenarios."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from sea_fmu.core.params import (
    PARAM_FILE_NAMES,
    ParameterFileError,
    SeaParams,
    load_param_file,
)

ROOT = Path(__file__).resolve().parents[2]

#: What ``sea-fmu identify`` writes for the report's rig: a rig with J_A +30 %, b_f -40 %,
#: K_pv +15 % and a 1.5 ms delay.
ESTIMATE = {"J_A": 6.90e-4 * 1.3, "b_f": 0.0059 * 0.6, "K_pv": 0.0457 * 1.15,
            "K_iv": 1.3455, "K_s": 0.0484, "T_d": 1.5e-3}


def write(path: Path, doc) -> Path:
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def doc(parameters=None, **top):
    return {"format": "sea-fmu-params", "version": 1,
            "parameters": dict(ESTIMATE) if parameters is None else parameters,
            "intervals": {k: [0.99 * v, 1.01 * v] for k, v in ESTIMATE.items()},
            "source": {"data": "run.csv", "tool": "sea-fmu identify"}, **top}


def test_round_trip(tmp_path):
    got = load_param_file(write(tmp_path / "params.json", doc()))
    assert got == ESTIMATE  # floats through JSON: exact
    assert set(got) == set(PARAM_FILE_NAMES)
    SeaParams(**got)  # a plant


def test_the_identification_writes_what_the_reader_reads(tmp_path):
    """sea_fmu.ident's writer (sea-fmu identify's params.json) against this reader."""
    from sea_fmu.ident import write_param_file

    intervals = {k: (0.99 * v, 1.01 * v) for k, v in ESTIMATE.items()}
    path = write_param_file(tmp_path / "params.json", ESTIMATE, intervals, {"data": "x.csv"})
    assert load_param_file(path) == ESTIMATE


def test_a_subset_is_read_as_given(tmp_path):
    assert load_param_file(write(tmp_path / "p.json", doc({"T_d": 0.002}))) == {"T_d": 0.002}


@pytest.mark.parametrize("content, key, words", [
    (doc(format="other"), "format", "not a sea-fmu parameter file"),
    ({k: v for k, v in doc().items() if k != "format"}, "format", "expected 'sea-fmu-params'"),
    (doc(version=2), "version", "another version"),
    (doc(version=True), "version", "expected 1"),
    (doc(version="1"), "version", "expected 1"),
    (doc({**ESTIMATE, "J_L": 1e-5}), "parameters.J_L", "unknown parameter"),
    (doc({**ESTIMATE, "J_A": -1.0}), "parameters.J_A", "must be > 0"),
    (doc({**ESTIMATE, "T_d": 1.0}), "parameters.T_d", "must be <="),
    (doc({**ESTIMATE, "b_f": "0.003"}), "parameters.b_f", "expected a number"),
    (doc({**ESTIMATE, "K_pv": None}), "parameters.K_pv", "expected a number"),
    (json.dumps(doc()).replace('"K_iv": 1.3455', '"K_iv": NaN'), "", "NaN is not a number"),
    (json.dumps(doc()).replace('"K_iv": 1.3455', '"K_iv": Infinity'), "", "Infinity"),
    (json.dumps(doc()).replace('"K_iv": 1.3455', '"K_iv": 1e999'), "parameters.K_iv",
     "must be finite"),
    (doc({}), "parameters", "non-empty object"),
    (doc([1, 2]), "parameters", "non-empty object"),
    (doc(extra=1), "extra", "unknown key"),
    (doc(intervals=[1]), "intervals", "expected an object"),
    ("[1, 2]", "", "expected a JSON object"),
    ("{not json", "", "is not JSON"),
])
def test_bad_files_are_refused_naming_file_and_key(tmp_path, content, key, words):
    path = write(tmp_path / "params.json", content)
    with pytest.raises(ParameterFileError, match=words) as info:
        load_param_file(path)
    # the file, then its line where the parser knows it (``path:1:``), then the key
    assert re.match(re.escape(str(path)) + r"(:\d+)?: " + (re.escape(f"{key}: ") if key else ""),
                    str(info.value))
    assert info.value.key == key and info.value.path == str(path)
    assert isinstance(info.value, ValueError)


def test_a_missing_file_is_refused_naming_it(tmp_path):
    with pytest.raises(ParameterFileError, match="missing.json: cannot be read"):
        load_param_file(tmp_path / "missing.json")


# ------------------------------------------------------------------ where files are accepted
def cli(*args):
    from typer.testing import CliRunner

    from sea_fmu.cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])


def test_design_takes_the_file_as_the_plant_to_design_for(tmp_path):
    path = write(tmp_path / "p.json", doc({k: v for k, v in ESTIMATE.items() if k != "T_d"}
                                          | {"T_d": 0.0}))
    result = cli("design", "--params", path, "--json")
    assert result.exit_code == 0, result.output
    fig = json.loads(result.output)
    for name in ("J_A", "b_f", "K_pv", "K_iv", "K_s"):
        assert fig["parameters"][name] == ESTIMATE[name]
    over = json.loads(cli("design", "--params", path, "--set", "J_A=7e-4", "--json").output)
    assert over["parameters"]["J_A"] == 7e-4  # --set overrides the file


def test_design_refuses_a_bad_file_with_exit_2(tmp_path):
    path = write(tmp_path / "p.json", doc(version=9))
    result = cli("design", "--params", path)
    assert result.exit_code == 2 and "version" in result.output and "p.json" in result.output


def test_build_params_needs_native(tmp_path):
    result = cli("build", "--params", write(tmp_path / "p.json", doc()))
    assert result.exit_code == 2 and "--params" in result.output


def test_native_settings_from_a_file(tmp_path):
    """What ``build --native --params`` hands the native build: the file's names as the
    controller's design parameters (T_d = 0, the default, left out where not taken)."""
    from sea_fmu.cli.app import _file_settings
    from sea_fmu.fmu import native

    accepted = native.DESIGN_PARAMETERS
    path = write(tmp_path / "p.json", doc({**ESTIMATE, "T_d": 0.0}))
    settings = _file_settings(path, accepted)
    resolved = native.resolve_settings(settings)
    for name in ("J_A", "b_f", "K_pv", "K_iv", "K_s"):
        assert resolved[name] == ESTIMATE[name]


def scenario_with(tmp_path: Path, params_line: str, extra: str = "") -> Path:
    text = (ROOT / "scenarios" / "load_fixed_sine.yaml").read_text()
    text = text.replace("    fmu: SeaPlant\n", f"    fmu: SeaPlant\n    {params_line}\n")
    text = text.replace("    fmu: SeaController\n", f"    fmu: SeaController\n{extra}")
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return path


def test_scenario_instance_params_file(tmp_path):
    from sea_fmu.cosim.scenario.load import load_scenario

    write(tmp_path / "rig.json", doc())
    sc = load_scenario(scenario_with(tmp_path, "params: rig.json",
                                     "    params: rig.json\n"))
    plant, ctrl = sc.instances["plant"].parameters, sc.instances["controller"].parameters
    for name, value in ESTIMATE.items():
        assert plant[name] == value and ctrl[name] == value   # design for this plant
    assert plant["noise_variance"] == 0.01 and ctrl["Ts"] == 0.001  # the scenario's own


def test_scenario_parameters_override_the_file(tmp_path):
    from sea_fmu.cosim.scenario.load import load_scenario

    write(tmp_path / "rig.json", doc())
    path = scenario_with(tmp_path, "params: rig.json")
    path.write_text(path.read_text().replace("parameters: {load_mode: 0,",
                                             "parameters: {J_A: 0.0007, load_mode: 0,"))
    assert load_scenario(path).instances["plant"].parameters["J_A"] == 0.0007


@pytest.mark.parametrize("line, content, words", [
    ("params: missing.json", None, "missing.json: cannot be read"),
    ("params: bad.json", doc(version=2), "bad.json: version: expected 1"),
    ("params: ../outside.json", None, "leads out of the scenario's folder"),
    ("params: 3", None, "params"),
])
def test_scenario_params_problems_have_file_and_line(tmp_path, line, content, words):
    from sea_fmu.cosim.scenario.load import load_scenario
    from sea_fmu.cosim.scenario.schema import ScenarioError

    if content is not None:
        write(tmp_path / "bad.json", content)
    path = scenario_with(tmp_path, line)
    lineno = next(i for i, text in enumerate(path.read_text().splitlines(), 1)
                  if text.strip() == line)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert f"{path}:{lineno}: instances.plant.params" in text and words in text
