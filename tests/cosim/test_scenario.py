"""Scenario files: schema, every problem reported with its location, FMU checks, CLI exit 2."""

from __future__ import annotations

import copy
import os
import re
import shutil

import numpy as np
import pytest
import yaml

from sea_fmu.cli.app import app
from sea_fmu.core.sources import Sum
from sea_fmu.cosim.scenario.checks import validate_against_fmus
from sea_fmu.cosim.scenario.fmus import resolve_fmu
from sea_fmu.cosim.scenario.load import load_scenario, parse_scenario
from sea_fmu.cosim.scenario.schema import ScenarioError, Variant, split_ref

BASE = {
    "name": "base",
    "description": "load fixed, 2-DOF, sine",
    "time": {"start": 0.0, "stop": 0.05, "step": 0.001},
    "instances": {
        "controller": {"fmu": "SeaController", "parameters": {"mode": 0, "structure": 0}},
        "plant": {"fmu": "SeaPlant", "parameters": {"load_mode": 0}},
    },
    "connections": [
        {"from": "controller.omega_d", "to": "plant.omega_d"},
        {"from": "plant.tau_L_meas", "to": "controller.tau_meas"},
    ],
    "sources": {"controller.tau_ref": {"kind": "sine", "amplitude": 0.01, "frequency": 2.0}},
    "record": ["plant.tau_L", "controller.omega_d"],
    "metrics": [{"kind": "tracking", "reference": "controller.tau_ref", "output": "plant.tau_L"}],
}


def dump(d) -> str:
    return yaml.safe_dump(d, sort_keys=False)


def mutate(path, value):
    """A copy of BASE with ``path`` (tuple of keys/indices) set to ``value`` (DELETE removes)."""
    d = copy.deepcopy(BASE)
    cur = d
    for key in path[:-1]:
        cur = cur[key]
    if value is DELETE:
        del cur[path[-1]]
    else:
        cur[path[-1]] = value
    return d


DELETE = object()

#: (id, scenario data or raw text, text that must appear in the problem line)
BAD = [
    ("unknown-key", mutate(("tmie",), 1), "tmie: unknown key 'tmie' (did you mean 'time'?)"),
    ("unknown-nested-key", mutate(("instances", "plant", "paramters"), {}),
     "instances.plant.paramters: unknown key"),
    ("wrong-type", mutate(("time", "step"), "fast"), "time.step: input should be a valid number"),
    ("negative-step", mutate(("time", "step"), -0.001),
     "time.step: input should be greater than 0"),
    ("stop-before-start", mutate(("time", "start"), 1.0), "time: stop (0.05) must be greater than"),
    ("step-not-dividing", mutate(("time", "stop"), 0.0505), "time: stop - start"),
    ("bad-output-interval", mutate(("time", "output_interval"), 0.0015),
     "time: output_interval (0.0015 s) must be a whole multiple"),
    ("missing-field", mutate(("time", "stop"), DELETE), "time.stop: required field is missing"),
    ("no-instances", mutate(("instances",), {}), "instances: "),
    ("unknown-instance", mutate(("connections", 0, "from"), "ctrl.omega_d"),
     "connections[0].from: unknown instance 'ctrl'"),
    ("not-a-reference", mutate(("connections", 0, "from"), "omega_d"),
     "connections[0].from: expected 'instance.variable'"),
    ("unknown-variable", mutate(("connections", 0, "to"), "plant.omega_x"),
     "connections[0].to: plant (SeaPlant.fmu) has no variable 'omega_x'; did you mean omega_d?"),
    ("output-to-output", mutate(("connections", 0, "to"), "plant.tau_L"),
     "connections[0].to: plant.tau_L is an output; expected input"),
    ("input-to-input", mutate(("connections", 1, "from"), "controller.tau_ref"),
     "connections[1].from: controller.tau_ref is an input; expected output"),
    ("parameter-as-target", mutate(("connections", 1, "to"), "controller.rho"),
     "connections[1].to: controller.rho is a parameter; expected input"),
    ("two-connections-one-input", mutate(("connections", 1, "to"), "plant.omega_d"),
     "connections[1].to: plant.omega_d is already driven"),
    ("bad-factor", mutate(("connections", 0, "factor"), "two"),
     "connections[0].factor: input should be a valid number"),
    ("bad-source-kind", mutate(("sources", "controller.tau_ref", "kind"), "sinus"),
     "sources['controller.tau_ref']: unknown kind 'sinus'"),
    ("source-missing-field", mutate(("sources", "controller.tau_ref", "frequency"), DELETE),
     "sources['controller.tau_ref'].frequency: required field is missing"),
    ("source-on-output", mutate(("sources",), {"plant.tau_L": {"kind": "constant", "value": 1}}),
     "sources['plant.tau_L']: plant.tau_L is an output; expected input"),
    ("noise-negative-variance",
     mutate(("sources",), {"controller.tau_ref": {"kind": "noise", "variance": -1.0}}),
     "sources['controller.tau_ref'].variance: input should be greater than or equal to 0"),
    ("noise-variance-and-std",
     mutate(("sources",), {"controller.tau_ref": {"kind": "noise", "variance": 1.0, "std": 1.0}}),
     "sources['controller.tau_ref']: give exactly one of 'variance' or 'std'"),
    ("log-chirp-from-zero",
     mutate(("sources",), {"controller.tau_ref": {"kind": "chirp", "amplitude": 1, "f0": 0,
                                                  "f1": 5, "duration": 1,
                                                  "method": "logarithmic"}}),
     "sources['controller.tau_ref']: a logarithmic chirp needs f0 > 0"),
    ("table-file-missing",
     mutate(("sources",), {"controller.tau_ref": {"kind": "table", "file": "none.csv"}}),
     "sources['controller.tau_ref'].file: cannot read"),
    ("param-wrong-type", mutate(("instances", "plant", "parameters", "load_mode"), 1.5),
     "instances.plant.parameters.load_mode: plant.load_mode is Integer: expected an integer"),
    ("param-bool-for-real", mutate(("instances", "plant", "parameters", "K_s"), True),
     "instances.plant.parameters.K_s: plant.K_s is Real: expected a number"),
    ("param-unknown", mutate(("instances", "plant", "parameters", "K_x"), 1.0),
     "instances.plant.parameters.K_x: plant (SeaPlant.fmu) has no variable 'K_x'"),
    ("param-is-output", mutate(("instances", "plant", "parameters", "tau_L"), 1.0),
     "instances.plant.parameters.tau_L: plant.tau_L is a continuous output; only parameters"),
    ("param-list", mutate(("instances", "plant", "parameters", "K_s"), [1, 2]),
     "instances.plant.parameters.K_s: must be a number, a boolean or a string"),
    ("unknown-fmu", mutate(("instances", "plant", "fmu"), "NoSuchPlant.fmu"),
     "instances.plant.fmu: FMU 'NoSuchPlant.fmu' not found"),
    ("env-var-unset", mutate(("instances", "plant", "fmu"), "${SEA_FMU_TEST_UNSET_VAR}/p.fmu"),
     "instances.plant.fmu: environment variable SEA_FMU_TEST_UNSET_VAR"),
    ("bad-coupling", mutate(("coupling",), "seidel"),
     "coupling: input should be 'gauss-seidel' or 'jacobi'"),
    ("coupling-order-incomplete", mutate(("coupling",), {"method": "gauss-seidel",
                                                         "order": ["controller"]}),
     "coupling.order: must list every instance; missing plant"),
    ("record-unknown-variable", mutate(("record", 0), "plant.tau_X"),
     "record[0]: plant (SeaPlant.fmu) has no variable 'tau_X'"),
    ("record-string", mutate(("record", 0), "plant.sea_fmu_version"),
     "record[0]: plant.sea_fmu_version is a String"),
    ("metric-integer-signal", mutate(("metrics", 0, "output"), "plant.slack"),
     "metrics[0].output: plant.slack is Integer; metrics need Real signals"),
    ("record-twice", mutate(("record", 1), "plant.tau_L"),
     "record[1]: plant.tau_L is recorded twice"),
    ("variant-unknown-instance", mutate(("variants",), {"pi": {"ctrl.structure": 1}}),
     "variants.pi['ctrl.structure']: unknown instance 'ctrl'"),
    ("variant-wrong-type", mutate(("variants",), {"pi": {"controller.structure": "one"}}),
     "variants.pi['controller.structure']: controller.structure is Integer"),
    ("variant-unsafe-name", mutate(("variants",), {"a/b": {"controller.structure": 1}}),
     "variants.a/b: variant name must be file-name safe"),
    ("grid-labels", mutate(("grid",), [{"param": "controller.I_d", "values": [0.1, 0.2],
                                        "labels": ["a"]}]),
     "grid[0].labels: has 1 labels for 2 values"),
    ("grid-no-values", mutate(("grid",), [{"param": "controller.I_d", "values": []}]),
     "grid[0].values: list should have at least 1 item"),
    ("metric-missing-field", mutate(("metrics", 0, "output"), DELETE),
     "metrics[0].output: required field is missing"),
    ("metric-unknown-kind", mutate(("metrics", 0, "kind"), "overshoot"),
     "metrics[0]: unknown kind 'overshoot'"),
    ("metric-unknown-variable", mutate(("metrics", 0, "output"), "plant.tau_X"),
     "metrics[0].output: plant (SeaPlant.fmu) has no variable 'tau_X'"),
    ("metric-window", mutate(("metrics", 0, "after"), 9.0), "metrics[0].after: must lie in"),
    ("unsafe-name", mutate(("name",), "my results/x"), "name: must be a file-name-safe word"),
    ("yaml-syntax", "name: x\ntime: {start: 0\n", "(yaml)"),
    ("top-level-list", "- a\n- b\n", "(top level): expected a mapping"),
    ("duplicate-key", dump(BASE) + "name: again\n", "name: duplicate key"),
]


def write(tmp_path, scenario, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(scenario if isinstance(scenario, str) else dump(scenario))
    return path


def test_base_scenario_is_valid(tmp_path):
    sc = load_scenario(write(tmp_path, BASE))
    infos = validate_against_fmus(sc)
    assert set(infos) == {"controller", "plant"}
    assert sc.time.n_steps == 50 and sc.time.record_every == 1
    assert sc.coupling.method == "gauss-seidel"
    assert [v.name for v in sc.expand_variants()] == ["default"]


@pytest.mark.parametrize("scenario, expected", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_scenario_exits_2_naming_the_field(tmp_path, cli, scenario, expected):
    path = write(tmp_path, scenario)
    result = cli.invoke(app, ["validate", str(path)])
    out = result.output
    assert result.exit_code == 2, out
    assert expected in out, out
    assert "Traceback" not in out
    # every problem line is "file[:line]: path: message"
    lines = [ln for ln in out.splitlines() if ln.startswith(str(path))]
    assert lines and all(re.match(rf"^{re.escape(str(path))}(:\d+)?: \S.*: ", ln) for ln in lines)


@pytest.mark.parametrize("case", ["unknown-instance", "negative-step", "output-to-output"])
def test_run_also_exits_2_on_a_bad_scenario(tmp_path, cli, case):
    scenario, expected = next(b[1:] for b in BAD if b[0] == case)
    path = write(tmp_path, scenario)
    out_dir = tmp_path / "out"
    result = cli.invoke(app, ["run", str(path), "--out", str(out_dir)])
    assert result.exit_code == 2, result.output
    assert expected in result.output
    assert "Traceback" not in result.output
    assert not out_dir.exists()


def test_every_problem_is_reported_at_once_with_its_line(tmp_path):
    text = dump(BASE)
    text = text.replace("step: 0.001", "step: -1").replace("to: plant.omega_d", "to: plnt.omega_d")
    text = text.replace("frequency: 2.0", "frequency: fast")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(write(tmp_path, text))
    probs = exc.value.problems
    assert len(probs) == 3, probs
    lines = text.splitlines()
    for fragment, key in (("time.step", "step: -1"), ("connections[0].to", "plnt.omega_d"),
                          ("frequency", "frequency: fast")):
        prob = next(p for p in probs if fragment in p)
        lineno = int(prob.split(":")[1])
        assert key in lines[lineno - 1], (prob, lines[lineno - 1])


def test_validate_lists_problems_of_several_files_and_ok_lines(tmp_path, cli):
    good = write(tmp_path, BASE, "good.yaml")
    bad = write(tmp_path, mutate(("time", "step"), 0), "bad.yaml")
    result = cli.invoke(app, ["validate", str(good), str(bad)])
    assert result.exit_code == 2
    assert f"ok: {good}" in result.output
    assert f"{bad}:" in result.output
    ok = cli.invoke(app, ["validate", str(good)])
    assert ok.exit_code == 0 and ok.output.startswith(f"ok: {good}")


def test_variants_and_grid_multiply(tmp_path):
    d = mutate(("variants",), {"comp": {"controller.compensator": True},
                               "nocomp": {"controller.compensator": False}})
    d["grid"] = [{"param": "controller.I_d", "values": [0.01, 0.02]},
                   {"param": "controller.B_d", "values": [0.0, 1e-4], "labels": ["b0", "b1"]}]
    sc = load_scenario(write(tmp_path, d))
    runs = sc.expand_variants()
    assert [r.name for r in runs] == [
        "comp-I_d_0.01-b0", "comp-I_d_0.01-b1", "comp-I_d_0.02-b0", "comp-I_d_0.02-b1",
        "nocomp-I_d_0.01-b0", "nocomp-I_d_0.01-b1", "nocomp-I_d_0.02-b0", "nocomp-I_d_0.02-b1"]
    assert runs[5] == Variant("nocomp-I_d_0.01-b1", {("controller", "compensator"): False,
                                                     ("controller", "I_d"): 0.01,
                                                     ("controller", "B_d"): 1e-4})
    validate_against_fmus(sc)


def test_with_stop_validates_the_new_grid(tmp_path):
    sc = load_scenario(write(tmp_path, BASE))
    assert sc.with_stop(0.02).time.n_steps == 20
    with pytest.raises(ScenarioError, match="--stop-time"):
        sc.with_stop(-1.0)
    with pytest.raises(ScenarioError, match="whole number of steps"):
        sc.with_stop(0.0205)


def test_fmu_paths_are_relative_to_the_scenario_file(tmp_path, monkeypatch):
    """The HIL-substitution pattern: the plant given by a path next to the scenario."""
    from sea_fmu.fmu.build import fmu_path

    (tmp_path / "rig").mkdir()
    shutil.copy(fmu_path("SeaPlant"), tmp_path / "rig" / "MyPlant.fmu")
    d = mutate(("instances", "plant", "fmu"), "rig/MyPlant.fmu")
    monkeypatch.chdir(tmp_path.parent)          # the cwd must not matter
    sc = load_scenario(write(tmp_path, d))
    infos = validate_against_fmus(sc)
    assert infos["plant"].path == tmp_path / "rig" / "MyPlant.fmu"
    monkeypatch.setenv("SEA_FMU_TEST_RIG", str(tmp_path / "rig"))
    sc2 = load_scenario(write(tmp_path, mutate(("instances", "plant", "fmu"),
                                               "${SEA_FMU_TEST_RIG}/MyPlant.fmu"), "b.yaml"))
    assert validate_against_fmus(sc2)["plant"].path == tmp_path / "rig" / "MyPlant.fmu"


def test_builtin_dir_placeholder_resolves_to_the_fmu_cache():
    from sea_fmu.fmu.build import fmu_path

    p = resolve_fmu("{builtin_dir}/SeaPlant.fmu", base_dir=os.getcwd())
    assert p == fmu_path("SeaPlant")


def test_split_ref_keeps_dots_in_the_variable_name():
    assert split_ref("plant.body.frame_a.r[1]") == ("plant", "body.frame_a.r[1]")
    with pytest.raises(ValueError):
        split_ref("plant")


def test_scenario_error_is_a_value_error_listing_problems():
    with pytest.raises(ValueError) as exc:
        parse_scenario("name: x\n")
    assert isinstance(exc.value, ScenarioError)
    assert any("time: required field is missing" in p for p in exc.value.problems)
    assert any("instances: required field is missing" in p for p in exc.value.problems)


def test_safe_load_only(tmp_path):
    text = "name: !!python/object/apply:os.system ['echo hacked']\n"
    with pytest.raises(ScenarioError, match="yaml"):
        load_scenario(write(tmp_path, text))


def test_every_source_kind_parses_from_yaml_and_builds(tmp_path):
    (tmp_path / "ref.csv").write_text("time,torque\n0,0\n1,0.02\n")
    d = mutate(("sources",), {
        "controller.tau_ref": {"kind": "sum", "offset": 0.001, "terms": [
            {"kind": "table", "points": [[0, 0], [0.5, 0.01]]},
            {"kind": "table", "file": "ref.csv", "time_column": "time",
             "value_column": "torque"},
            {"kind": "step", "height": 0.01, "start": 0.2},
            {"kind": "ramp", "height": 0.01, "duration": 0.1},
            {"kind": "sine", "amplitude": 0.01, "frequency": 2},
            {"kind": "chirp", "amplitude": 0.01, "f0": 0.1, "f1": 5, "duration": 1,
             "method": "logarithmic"},
            {"kind": "noise", "variance": 1e-6, "seed": 3},
            {"kind": "constant", "value": 0.0}]},
    })
    sc = load_scenario(write(tmp_path, d))
    src = sc.sources_built()[("controller", "tau_ref")]
    assert isinstance(src, Sum) and len(src.terms) == 8
    v = src.values(np.array([0.25, 0.75]))
    assert np.all(np.isfinite(v))
    assert src.terms[0].values(np.array([0.25]))[0] == 0.005
    assert src.terms[1].values(np.array([0.5]))[0] == 0.01
    validate_against_fmus(sc)
