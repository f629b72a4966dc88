"""Every scenario file validates and runs; results are atomic and reproducible.

Through the CLI (``sea-fmu validate``/``sea-fmu run``, typer's CliRunner) and the
Python API (:func:`sea_fmu.cosim.runner.run`).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import waits
import yaml
from rig_process import RIG_COMMANDS, RigProcess

from sea_fmu.cosim.runner import run
from sea_fmu.fmu.build import fmu_path

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
#: Time a smoke run keeps after the latest metric window opens [s]: a period of the
#: 2 Hz signals of the paper's experiments.
SMOKE_WINDOW = 0.5


def smoke_stop(doc: dict) -> float | None:
    """--stop-time of a scenario's smoke run: ``SMOKE_WINDOW`` past the latest ``after``,
    or ``None`` (its own stop) if that is not shorter, or if a metric needs the whole
    run (``frf`` the whole sweep, ``damping`` every swing)."""
    ms = doc.get("metrics", [])
    if any(m["kind"] in ("frf", "damping") for m in ms):
        return None
    stop = max([m.get("after") or 0.0 for m in ms] + [0.0]) + SMOKE_WINDOW
    return stop if stop < doc["time"]["stop"] else None


def test_there_are_the_paper_scenarios():
    names = {p.stem for p in SCENARIOS}
    assert {"load_fixed_sine", "chirp", "chirp_wide", "impedance", "impulse",
            "custom_plant"} <= names


def bridged_copy(path: Path, folder: Path, port: int) -> Path:
    """A scenario through SeaPlantBridge with only the rig's port and the reply timeout
    changed (waits.REPLY_TIMEOUT: a busy machine never misses a reply), in ``folder``."""
    doc = yaml.safe_load(path.read_text())
    doc["instances"]["plant"]["parameters"].update(port=port, timeout=waits.REPLY_TIMEOUT)
    copy = folder / path.name
    copy.write_text(yaml.safe_dump(doc, sort_keys=False))
    return copy


#: The rig a bridged scenario needs: its plant is load_fixed_sine.yaml's (noise, seed 1).
FIG9_RIG = ("--fig9-noise", "--seed", "1")


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_scenario_validates_and_runs(cli, tmp_path, path):
    """Validates, runs with every metric computed (none skipped, none with an error).
    A scenario through the bridge runs against one ``sea-fmu rig`` serving every variant."""
    v = cli.invoke(app_(), ["validate", str(path)])
    assert v.exit_code == 0, v.output
    assert v.output.startswith(f"ok: {path}")
    out = tmp_path / "res"
    stop = smoke_stop(yaml.safe_load(path.read_text()))
    args = ["--stop-time", str(stop)] if stop is not None else []
    doc = yaml.safe_load(path.read_text())
    if any(i["fmu"] == "SeaPlantBridge" for i in doc["instances"].values()):
        with RigProcess(RIG_COMMANDS["python"], *FIG9_RIG, "--sessions",
                        str(len(doc["variants"]))) as rig:
            r = cli.invoke(app_(), ["run", str(bridged_copy(path, tmp_path, rig.port)),
                                    *args, "--out", str(out)])
            assert r.exit_code == 0, r.output   # (else the rig waits for the sessions)
            code, rig_out = rig.finish()
        assert code == 0 and f"--sessions {len(doc['variants'])} served" in rig_out, rig_out
    else:
        r = cli.invoke(app_(), ["run", str(path), *args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "Traceback" not in r.output
    assert "skipped" not in r.output and "not computed" not in r.output, r.output
    doc = json.loads((out / "metrics.json").read_text())
    scenario_metrics = yaml.safe_load(path.read_text()).get("metrics", [])
    for name, variant in doc["variants"].items():
        assert len(variant["metrics"]) == len(scenario_metrics), name
        failed = {k: m["error"] for k, m in variant["metrics"].items() if "error" in m}
        assert not failed, (name, failed)
    scenario = yaml.safe_load(path.read_text())
    assert doc["scenario"] == scenario["name"]
    assert scenario["description"].strip()
    assert "Fig" in scenario["description"]          # cites the paper figure
    units = json.loads((out / "units.json").read_text())
    for name in doc["variants"]:
        csv = out / f"{name}.csv"
        header = csv.read_text().splitlines()[0].split(",")
        assert header[0] == "time" and all("." in h for h in header[1:])
        assert set(header) <= set(units)
        data = np.genfromtxt(csv, delimiter=",", skip_header=1)
        assert data[-1, 0] == pytest.approx(stop if stop is not None
                                            else scenario["time"]["stop"])
        assert np.all(np.isfinite(data))
    assert list(out.glob("*.png")), "plots are written by default"
    assert not list(tmp_path.glob(".res.tmp-*")), "the temporary folder is removed"


def app_():
    from sea_fmu.cli.app import app

    return app


def test_rerun_gives_bit_identical_csvs(tmp_path):
    path = ROOT / "scenarios" / "load_fixed_sine.yaml"    # with seeded sensor noise
    a = run(path, out_dir=tmp_path / "a", stop_time=0.3, plots=False, progress=False)
    b = run(path, out_dir=tmp_path / "b", stop_time=0.3, plots=False, progress=False)
    for f in a.files:
        assert (tmp_path / "b" / f.name).read_bytes() == f.read_bytes(), f.name
    assert {f.name for f in a.files} == {f.name for f in b.files}
    # and the noise really is in there
    assert np.std(a["two_dof"].data["plant.tau_L_meas"] - a["two_dof"].data["plant.tau_L"]) > 0.05


def test_csv_round_trips_the_recorded_floats(tmp_path):
    res = run(ROOT / "scenarios" / "load_fixed_sine.yaml", out_dir=tmp_path, stop_time=0.05,
              plots=False, progress=False, variants=["two_dof"])
    data = res["two_dof"].data
    back = np.genfromtxt(tmp_path / "two_dof.csv", delimiter=",", names=True)
    for name in data.dtype.names[1:]:
        assert np.array_equal(back[name.replace(".", "")], data[name])


def _sine_scenario(tmp_path, plant_params=None, extra_instances=None, connections=None):
    d = yaml.safe_load((ROOT / "scenarios" / "load_fixed_sine.yaml").read_text())
    d["name"] = "broken"
    if plant_params:
        d["instances"]["plant"]["parameters"].update(plant_params)
    if extra_instances:
        d["instances"].update(extra_instances)
    if connections:
        d["connections"] += connections
    path = tmp_path / "broken.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def test_a_parameter_the_fmu_would_refuse_exits_2_before_running(cli, tmp_path):
    """K_s = -1 is refused by the core's own check (what the FMU runs at initialisation)
    before anything runs: exit 2 naming the instance, the parameter and its line."""
    path = _sine_scenario(tmp_path, {"K_s": -1.0})
    out = tmp_path / "res"
    r = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.2", "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert "instances.plant.parameters.K_s: plant (SeaPlant): K_s: must be > 0" in r.output
    assert "Traceback" not in r.output
    assert not out.exists()
    assert not list(tmp_path.glob(".res.tmp-*"))


def test_nan_from_an_fmu_exits_1_and_keeps_old_results_untouched(cli, tmp_path, nan_fmu):
    """A NaN fed to the plant's tau_h input: exit 1 naming instance, variable and time;
    a previous run's files in the results folder are left exactly as they were."""
    shutil.copy(nan_fmu, tmp_path / "Nan.fmu")
    path = _sine_scenario(tmp_path, extra_instances={
        "nan": {"fmu": "Nan.fmu", "parameters": {"t_nan": 0.1}}},
        connections=[{"from": "nan.y", "to": "plant.tau_h"}])
    out = tmp_path / "res"
    out.mkdir()
    (out / "metrics.json").write_text("old\n")
    r = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.3", "--out", str(out)])
    assert r.exit_code == 1, r.output
    assert "instance 'nan'" in r.output and "variable 'y'" in r.output
    assert "t = 0.1 s" in r.output
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]
    assert (out / "metrics.json").read_text() == "old\n"


def test_a_failure_while_writing_leaves_no_result(tmp_path, monkeypatch):
    """The first variant's files cannot be written: it is the failed variant, nothing
    is in the results folder, no temporary folder is left."""
    from sea_fmu.cosim import runner

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(runner, "write_plots", boom)  # the figures: with the last variant
    out = tmp_path / "res"
    with pytest.raises(runner.VariantFailedError, match="variant 'two_dof': disk full") as e:
        run(ROOT / "scenarios" / "load_fixed_sine.yaml", out_dir=out, stop_time=0.05,
            progress=False, variants=["two_dof"])
    assert isinstance(e.value.cause, OSError) and e.value.written == []
    assert not out.exists()
    assert not list(tmp_path.iterdir())


def test_a_failed_variant_keeps_the_finished_ones_whole(cli, tmp_path, nan_fmu):
    """Variant pi feeds a NaN at t = 0.1 s, two_dof never: exit 1 naming the variant,
    the instance, the variable and the time, and listing two_dof as written; two_dof's
    CSV, units.json and metrics.json are those of a run of two_dof alone (byte for byte
    but for metrics.json's "incomplete", which names what was not written). The results
    folder held a previous run's results (pi.csv): it is left exactly as it was, and the
    finished variant is in res.incomplete (sea_fmu.cosim.results_folder)."""
    shutil.copy(nan_fmu, tmp_path / "Nan.fmu")
    path = _sine_scenario(tmp_path, extra_instances={
        "nan": {"fmu": "Nan.fmu", "parameters": {"t_nan": 10.0}}},
        connections=[{"from": "nan.y", "to": "plant.tau_h"}])
    doc = yaml.safe_load(path.read_text())
    doc["variants"]["pi"]["nan.t_nan"] = 0.1
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / "res"
    out.mkdir()
    (out / "pi.csv").write_text("old\n")
    r = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.3", "--out", str(out),
                            "--no-plots"])
    assert r.exit_code == 1, r.output
    assert "variant 'pi': instance 'nan'" in r.output and "variable 'y'" in r.output
    assert "t = 0.1 s" in r.output
    kept = tmp_path / "res.incomplete"
    assert f"results of 1 of 2 variants written: two_dof (in {kept})" in r.output
    assert f"not written: pi; {out} is as it was" in r.output and "Traceback" not in r.output
    assert sorted(p.name for p in out.iterdir()) == ["pi.csv"]
    assert (out / "pi.csv").read_text() == "old\n"
    assert sorted(p.name for p in kept.iterdir()) == ["metrics.json", "two_dof.csv",
                                                      "units.json"]
    alone = tmp_path / "alone"
    ok = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.3", "--out", str(alone),
                             "--no-plots", "--variant", "two_dof"])
    assert ok.exit_code == 0, ok.output
    for name in ("two_dof.csv", "units.json"):
        assert (kept / name).read_bytes() == (alone / name).read_bytes(), name
    got = json.loads((kept / "metrics.json").read_text())
    incomplete = got.pop("incomplete")
    assert got == json.loads((alone / "metrics.json").read_text())
    assert incomplete["written"] == ["two_dof"] and incomplete["not_written"] == ["pi"]
    assert incomplete["failed"]["variant"] == "pi" and "t = 0.1 s" in \
        incomplete["failed"]["error"]
    assert not list(tmp_path.glob(".res.tmp-*"))


def test_an_interrupted_run_keeps_the_variants_finished_before(tmp_path, monkeypatch):
    """Ctrl-C in the second variant: the first one's files are in place, whole, and
    metrics.json lists it with an "incomplete" entry naming the interrupted variant."""
    from sea_fmu.cosim import runner

    real = runner._run_variant

    def second_interrupted(sc, infos, variant, *args):
        if variant.name == "pi":
            raise KeyboardInterrupt
        return real(sc, infos, variant, *args)

    monkeypatch.setattr(runner, "_run_variant", second_interrupted)
    out = tmp_path / "res"
    with pytest.raises(KeyboardInterrupt):
        run(ROOT / "scenarios" / "load_fixed_sine.yaml", out_dir=out, stop_time=0.05,
            progress=False, plots=False)
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "two_dof.csv",
                                                     "units.json"]
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["variants"]) == ["two_dof"]
    assert doc["incomplete"] == {"written": ["two_dof"], "not_written": ["pi"],
                                 "failed": {"variant": "pi", "error": "KeyboardInterrupt"}}
    assert len((out / "two_dof.csv").read_text().splitlines()) == 1 + 51
    assert not list(tmp_path.glob(".res.tmp-*"))


def test_custom_plant_by_relative_path(cli, tmp_path):
    """HIL substitution: the plant slot takes any FMU path, relative to the scenario."""
    d = yaml.safe_load((ROOT / "scenarios" / "custom_plant.yaml").read_text())
    (tmp_path / "rig").mkdir()
    shutil.copy(fmu_path("SeaPlant"), tmp_path / "rig" / "RigBridge.fmu")
    d["instances"]["plant"]["fmu"] = "rig/RigBridge.fmu"
    path = tmp_path / "custom.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    out = tmp_path / "res"
    r = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.2", "--out", str(out),
                            "--no-plots"])
    assert r.exit_code == 0, r.output
    ref = run(ROOT / "scenarios" / "load_fixed_sine.yaml", stop_time=0.2, write=False,
              progress=False, variants=["two_dof"])["two_dof"].data
    got = np.genfromtxt(out / "default.csv", delimiter=",", names=True)
    assert np.array_equal(got["planttau_L"], ref["plant.tau_L"])  # the same plant, by path
    assert not list(out.glob("*.png"))


def test_hil_bridge_through_one_rig_equals_the_plant_fmu_bit_for_bit(tmp_path):
    """scenarios/hil_bridge.yaml, both variants, against one ``sea-fmu rig`` process (one
    session per variant, each from rest), equals load_fixed_sine.yaml on the SeaPlant
    FMU column for column, bit for bit: the rig runs the same SeaPlantModel code with
    the same seed on the same float64 inputs, which the datagrams carry unchanged, so
    any difference would be a protocol or session bug (no tolerance)."""
    stop = 0.3
    with RigProcess(RIG_COMMANDS["python"], *FIG9_RIG, "--sessions", "2") as rig:
        got = run(bridged_copy(ROOT / "scenarios" / "hil_bridge.yaml", tmp_path, rig.port),
                  stop_time=stop, write=False, progress=False)
        code, out = rig.finish()
    assert code == 0, out
    assert out.count("controller sent STOP") >= 2 and f"{int(stop / 1e-3)} steps" in out, out
    ref = run(ROOT / "scenarios" / "load_fixed_sine.yaml", stop_time=stop, write=False,
              progress=False)
    assert list(got.variants) == list(ref.variants) == ["two_dof", "pi"]
    for name in ref.variants:
        a, b = ref[name].data, got[name].data
        assert a.dtype.names == b.dtype.names
        for col in a.dtype.names:
            assert np.array_equal(a[col], b[col]), (name, col)
    assert not np.array_equal(got["two_dof"].data["plant.tau_L"],
                              got["pi"].data["plant.tau_L"])   # two different loops


def test_variant_selection(cli, tmp_path):
    path = ROOT / "scenarios" / "load_fixed_sine.yaml"
    out = tmp_path / "res"
    r = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.05", "--out", str(out),
                            "--variant", "pi", "--no-plots"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "pi.csv", "units.json"]
    bad = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.05", "--out", str(out),
                              "--variant", "p1"])
    assert bad.exit_code == 2 and "unknown variant 'p1'" in bad.output


def test_stop_time_that_is_not_a_whole_number_of_steps_exits_2(cli, tmp_path):
    r = cli.invoke(app_(), ["run", str(ROOT / "scenarios" / "chirp.yaml"), "--stop-time",
                            "0.0105", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--stop-time" in r.output and "whole number" in r.output


# ----------------------------------------------------------------------------- paper figures


def test_chirp_wide_measures_the_bandwidth_of_G1():
    """Fig. 10 extended to 50 Hz: the -3 dB point is measured inside the band.

    Theory: G1 of the controller's own design, 12.16 Hz with -85.5 deg
    (sea_fmu.analysis.loop.bandwidth). The sampled loop adds the zero-order hold's
    half-sample delay, h/2 * 12.2 Hz * 360 deg = 2.2 deg of phase.
    """
    res = run(ROOT / "scenarios" / "chirp_wide.yaml", write=False, progress=False)
    f = res["default"].metrics["frf"]
    th = f["theory"]
    assert th["bandwidth_hz"] == pytest.approx(12.16, abs=0.01)
    assert f["bandwidth_hz"] == pytest.approx(th["bandwidth_hz"], rel=0.01)
    expected_phase = th["phase_at_bandwidth_deg"] - 0.5e-3 * f["bandwidth_hz"] * 360
    assert f["phase_at_bandwidth_deg"] == pytest.approx(expected_phase, abs=0.5)
    assert np.max(np.abs(res["default"].data["plant.omega_cmd"])) < 50.0   # linear


def test_chirp_to_5_hz_does_not_extrapolate_a_bandwidth():
    res = run(ROOT / "scenarios" / "chirp.yaml", write=False, progress=False)
    f = res["default"].metrics["frf"]
    assert f["bandwidth_hz"] is None or np.isnan(f["bandwidth_hz"])
    assert "not extrapolated" in f["note"]
    assert f["theory"]["max_gain_error_db"] < 0.05     # the estimate follows G1 to 5 Hz


def test_impedance_renders_the_linear_theory():
    """Figs. 8/11 at I_d = K_s: the fitted stiffness equals Re Z(j 2 pi 2 Hz) of
    sea_fmu.core.impedance within 1 %; without the compensator it is far stiffer."""
    res = run(ROOT / "scenarios" / "impedance.yaml", write=False, progress=False,
              variants=["compensated-Id_1.0Ks", "uncompensated-Id_1.0Ks"])
    on = res["compensated-Id_1.0Ks"].metrics["stiffness"]
    off = res["uncompensated-Id_1.0Ks"].metrics["stiffness"]
    assert on["target"] == pytest.approx(0.0484)
    assert on["K"] == pytest.approx(on["theory"]["K"], rel=0.01)
    assert on["K"] == pytest.approx(on["target"], rel=0.03)
    assert off["K"] == pytest.approx(off["theory"]["K"], rel=0.01)
    assert off["K"] > 1.5 * off["target"]


@pytest.mark.parametrize("command", ["run", "report"])
def test_unwritable_out_exits_2_before_running(cli, tmp_path, command):
    """--out naming a file: exit 2 naming --out, checked before any simulation."""
    from sea_fmu.cli.app import app

    target = tmp_path / "not_a_folder"
    target.write_text("keep me")
    args = [command, str(ROOT / "scenarios" / "load_fixed_sine.yaml")] if command == "run" \
        else [command, "--quick"]
    r = cli.invoke(app, [*args, "--out", str(target)])
    assert r.exit_code == 2, r.output
    assert "--out" in r.output and "not a writable folder" in r.output
    assert "Traceback" not in r.output
    assert target.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not_a_folder"]


def test_a_stop_time_before_the_metric_windows_skips_them_and_says_so_first(cli, tmp_path):
    """``--stop-time 0.5`` on Fig. 9 (every window starts at 1 s): each metric is named as
    skipped, on stderr, before the run's summary; exit 0; metrics.json has none of them.
    The same stop written in the file is refused (exit 2), as before."""
    path = ROOT / "scenarios" / "load_fixed_sine.yaml"
    out = tmp_path / "res"
    r = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.5", "--out", str(out),
                            "--no-plots"])
    assert r.exit_code == 0, r.output
    names = [m.get("name") or m["kind"] for m in yaml.safe_load(path.read_text())["metrics"]]
    notes = [line for line in r.output.splitlines() if line.startswith("note: ")]
    assert len(notes) == len(names)
    for note, name in zip(notes, names, strict=True):
        assert f": {name}: skipped: --stop-time 0.5 ends the run before its window" in note
        assert note.startswith(f"note: {path}:")
    assert r.output.index(notes[-1]) < r.output.index("results: ")
    doc = json.loads((out / "metrics.json").read_text())
    assert all(v["metrics"] == {} for v in doc["variants"].values())
    text = path.read_text().replace("stop: 5.0", "stop: 0.5")
    assert "stop: 0.5" in text
    short = tmp_path / "short.yaml"
    short.write_text(text)
    refused = cli.invoke(app_(), ["run", str(short), "--out", str(out), "--no-plots"])
    assert refused.exit_code == 2
    assert "metrics[0].after: must lie in [start, stop)" in refused.output


def test_other_checks_apply_to_a_shortened_scenario_as_to_the_file(cli, tmp_path):
    """A stop that is not a whole number of steps is refused with --stop-time too."""
    path = ROOT / "scenarios" / "load_fixed_sine.yaml"
    r = cli.invoke(app_(), ["run", str(path), "--stop-time", "0.5005", "--out",
                            str(tmp_path / "res")])
    assert r.exit_code == 2
    assert "--stop-time 0.5005" in r.output and "whole number of steps" in r.output


def test_native_runs_step_in_the_compiled_loop_and_others_in_python():
    """``native=True``: every instance is a native FMU, so the compiled loop steps the
    run (bit for bit the master's record, tests/cosim/test_compiled_loop.py); pythonfmu FMUs
    fall back to the Python master."""
    path = ROOT / "scenarios" / "load_fixed_sine.yaml"
    native = run(path, stop_time=0.05, write=False, progress=False, native=True)
    python = run(path, stop_time=0.05, write=False, progress=False)
    assert {v.engine for v in native.variants.values()} == {"compiled"}
    assert {v.engine for v in python.variants.values()} == {"python"}
