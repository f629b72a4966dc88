"""The adversarial corpus: hostile scenarios, arguments and runs, at the CLI.

Every case asserts the documented outcome: the exit code (0 ok, 1 simulation failed,
2 bad input, 130/143 interrupted), a message naming the culprit, no traceback, and
no result written. The work each case may cost is bounded by the limits of
:mod:`sea_fmu.cosim.limits` themselves, not by wall-clock asserts; the signal
cases run ``sea-fmu`` in a subprocess whose ``timeout`` is only a safety net.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import waits
import yaml
from fmu_harness import build_script_fmu

from sea_fmu.cli.app import app
from sea_fmu.cosim.scenario.schema import ScenarioError

pytestmark = pytest.mark.slow

#: A test FMU that misbehaves on purpose, after ``t_fail`` [s], in the way ``mode`` says:
#: 0 never; 1 its unrecorded output ``z`` turns NaN while ``y`` stays finite (a quantised
#: sensor hiding a NaN state); 2 ``doStep`` logs an error and returns fmi2Discard;
#: 3 it logs an error and returns OK; 4 every ``doStep`` computes (in Python, so signals
#: are handled inside the FMU's code) for ``busy`` seconds, and creates the file
#: ``marker`` when the first one starts.
ADVERSARY = textwrap.dedent('''
    import time

    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Initial, Fmi2Status


    class SeaTestAdversary(Fmi2Slave):
        """y = u; misbehaves after t_fail as ``mode`` says."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.t_fail = 0.05
            self.mode = 0
            self.u = 0.0
            self.y = 0.0
            self.z = 0.0
            self.register_variable(Real("t_fail", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
            self.register_variable(Integer("mode", causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed))
            self.busy = 0.0
            self.marker = ""
            self.register_variable(Real("busy", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
            self.register_variable(String("marker", causality=Fmi2Causality.parameter,
                                          variability=Fmi2Variability.fixed))
            self.register_variable(Real("u", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output,
                                        initial=Fmi2Initial.exact))
            self.register_variable(Real("z", causality=Fmi2Causality.output,
                                        initial=Fmi2Initial.exact))

        def do_step(self, t, h):
            if self.mode == 4:
                if self.marker:
                    open(self.marker, "a").close()
                end = time.monotonic() + self.busy
                while time.monotonic() < end:
                    pass
            bad = t + h >= self.t_fail - 1e-12
            self.y = self.u
            if bad and self.mode == 1:
                self.z = float("nan")
                self.y = 0.0
            elif bad and self.mode == 2:
                self.log("state x became nan at the end of the step", Fmi2Status.error,
                         "logStatusError")
                return False
            elif bad and self.mode == 3:
                self.log("z is out of range", Fmi2Status.error, "logStatusError")
            return True
''')


@pytest.fixture(scope="session")
def adversary_fmu(tmp_path_factory):
    return build_script_fmu(tmp_path_factory, "seatest_adversary", ADVERSARY)


#: The load-fixed 2-DOF loop of paper Fig. 9, shortened.
LOOP = {
    "name": "loop",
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
    "record": ["plant.tau_L_meas"],
}


def write(tmp_path, data, name="s.yaml"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def merged(base, **changes):
    """A deep copy of ``base`` with top-level keys replaced (``None`` deletes)."""
    d = yaml.safe_load(yaml.safe_dump(base))
    for k, v in changes.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return d


def run_cli(cli, path, tmp_path, *args):
    out = tmp_path / "res"
    r = cli.invoke(app, ["run", str(path), "--out", str(out), "--no-plots", *args])
    return r, out


def assert_refused(r, out, code, *culprits):
    """Exit ``code``, every culprit named, no traceback, no result folder."""
    text = r.output
    assert r.exit_code == code, text
    for c in culprits:
        assert c in text, (c, text)
    assert "Traceback" not in text
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    if out is not None:
        assert not out.exists(), list(out.iterdir())
        assert not list(out.parent.glob(f".{out.name}.tmp-*"))


# ----------------------------------------------------------------------------- 1. results


def adversary_scenario(adversary_fmu, mode, record=("adv.y",)):
    return {
        "name": "adv",
        "time": {"start": 0.0, "stop": 0.1, "step": 0.001},
        "instances": {"adv": {"fmu": str(adversary_fmu),
                              "parameters": {"mode": mode, "t_fail": 0.05}}},
        "sources": {"adv.u": {"kind": "constant", "value": 1.0}},
        "record": list(record),
    }


@pytest.mark.parametrize("mode, culprits", [
    (1, ("instance 'adv'", "variable 'z'", "t = 0.05 s", "output is nan")),
    (2, ("instance 'adv'", "t = 0.049 s", "fmi2Discard", "state x became nan")),
    (3, ("instance 'adv'", "variable 'z'", "z is out of range")),
], ids=["unrecorded-output-nan", "discarded-step", "error-logged-with-ok"])
def test_a_failing_fmu_is_exit_1_naming_it_even_if_nothing_bad_is_recorded(
        cli, tmp_path, adversary_fmu, mode, culprits):
    """Only ``adv.y`` is recorded (finite throughout): the NaN in ``z``, the discarded
    step or the logged error still fails the run, and no result is written."""
    r, out = run_cli(cli, write(tmp_path, adversary_scenario(adversary_fmu, mode)), tmp_path)
    assert_refused(r, out, 1, "simulation failed", *culprits)


def test_an_overflowing_connection_is_exit_1_naming_the_input(cli, tmp_path, adversary_fmu):
    """Finite output times a finite factor can be inf: the master does not pass it on."""
    sc = adversary_scenario(adversary_fmu, 0)
    sc["instances"]["b"] = {"fmu": str(adversary_fmu), "parameters": {"mode": 0}}
    sc["sources"] = {"adv.u": {"kind": "constant", "value": 1.0e300}}
    sc["connections"] = [{"from": "adv.y", "to": "b.u", "factor": 1.0e10}]
    r, out = run_cli(cli, write(tmp_path, sc), tmp_path)
    assert_refused(r, out, 1, "instance 'b'", "variable 'u'", "inf", "adv.y")


@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
def test_a_huge_load_step_fails_the_run_though_only_the_quantised_torque_is_recorded(
        cli, tmp_path, native):
    """``phi_L_in`` steps by 1e308; the sensor quantiser would publish
    ``tau_L_meas = 0`` from a NaN state. The run must fail, never print a tracking RMS."""
    sc = merged(LOOP, sources={**LOOP["sources"],
                               "plant.phi_L_in": {"kind": "step", "height": 1.0e308,
                                                  "start": 0.01}},
                metrics=[{"kind": "tracking", "reference": "controller.tau_ref",
                          "output": "plant.tau_L_meas"}])
    sc["instances"]["plant"]["parameters"]["load_mode"] = 1
    r, out = run_cli(cli, write(tmp_path, sc), tmp_path, *(["--native"] if native else []))
    assert_refused(r, out, 1, "instance 'plant'")
    assert "RMS" not in r.output


# ----------------------------------------------------------------------------- 4. bounded work
# Every case below is refused with exit 2 before anything is run: by `validate` and `run`.


def alias_bomb() -> str:
    """A 9-level billion-laughs document (about 550 bytes, 9^9 leaves expanded)."""
    lines = ["name: bomb", "time: {start: 0.0, stop: 0.05, step: 0.001}",
             "instances: {c: {fmu: SeaController}}", "l0: &l0 [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        lines.append(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]")
    return "\n".join(lines) + "\n"


def yaml_of(data) -> str:
    return yaml.safe_dump(data, sort_keys=False)


def with_time(**time):
    return yaml_of(merged(LOOP, time={**LOOP["time"], **time}))


YAML_CASES = [
    ("alias-bomb", alias_bomb(), "MAX_YAML_NODES"),
    ("recursive-alias", "a: &a [*a]\n" + yaml_of(LOOP), "recursive"),
    ("deep-nesting", yaml_of(LOOP) + "x: " + "[" * 60 + "]" * 60 + "\n", "MAX_YAML_DEPTH"),
    ("very-deep-nesting", yaml_of(LOOP) + "x: " + "[" * 5000 + "]" * 5000 + "\n", "(yaml)"),
    ("deep-by-aliases", yaml_of(LOOP) + "".join(
        f"a{i}: &a{i} [{'*a' + str(i - 1) if i else 0}]\n" for i in range(60)),
     "MAX_YAML_DEPTH"),
    ("integer-of-5000-digits", yaml_of(LOOP) + "x: " + "7" * 5000 + "\n", "cannot be read"),
    ("integer-of-4000-digits", with_time().replace("stop: 0.05", "stop: " + "7" * 4000),
     "an integer of 4000 digits"),
    ("too-large", yaml_of(LOOP) + "# " + "x" * (1 << 20) + "\n", "MAX_SCENARIO_BYTES"),
    ("1e15-steps", with_time(stop=1.0e9, step=1.0e-6), "MAX_STEPS"),
    ("output-interval-1e300", with_time(output_interval=1.0e300),
     "must not exceed stop - start"),
    ("stop-off-grid-by-0.6-step", with_time(stop=500.0006), "whole number of steps"),
    ("less-than-one-step", with_time(stop=1e-9), "at least one step"),
    ("step-below-time-resolution", with_time(start=1.0e9, stop=1.0e9 + 1e-3, step=1e-9),
     "too small for times up to"),
    ("too-many-runs", yaml_of(merged(LOOP, grid=[
        {"param": "controller.I_d", "values": [0.01 * (1 + i) for i in range(40)]},
        {"param": "controller.B_d", "values": [0.001 * i for i in range(30)]}])), "MAX_RUNS"),
    ("too-many-steps-in-all", yaml_of(merged(
        LOOP, time={"start": 0.0, "stop": 5000.0, "step": 0.001, "output_interval": 1.0},
        variants={f"v{i}": {"controller.I_d": 0.01 * (1 + i)} for i in range(41)})),
     "MAX_TOTAL_STEPS"),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("text, culprit", [c[1:] for c in YAML_CASES],
                         ids=[c[0] for c in YAML_CASES])
def test_hostile_scenario_is_refused_with_exit_2_before_any_work(cli, tmp_path, command,
                                                                 text, culprit):
    path = write(tmp_path, text)
    if command == "validate":
        r, out = cli.invoke(app, ["validate", str(path)]), None
    else:
        r, out = run_cli(cli, path, tmp_path)
    assert_refused(r, out, 2, culprit, str(path))


def test_a_record_kept_in_memory_is_bounded_and_a_streamed_one_is_not(tmp_path):
    """run(write=False) keeps whole records, so their size is refused before any work
    (naming MAX_RECORDED_VALUES and the way out); the same run streamed to files or to a
    memory map is within the limits (only checked here, not run)."""
    from sea_fmu.cosim.runner import prepare, run

    path = write(tmp_path, with_time(stop=2000.0))
    with pytest.raises(ScenarioError, match="MAX_RECORDED_VALUES.*memmap") as exc:
        run(path, write=False, progress=False)
    assert str(path) in str(exc.value)
    assert prepare(path, tmp_path / "res").write
    assert not prepare(path, write=False, keep_records=False).write


@pytest.mark.parametrize("stop, culprit", [
    ("1e-9", "at least one step"), ("500.0006", "whole number of steps"),
    ("1e9", "MAX_STEPS"), ("nan", "finite"),
])
def test_stop_time_argument_is_checked_like_the_file(cli, tmp_path, stop, culprit):
    r, out = run_cli(cli, write(tmp_path, LOOP), tmp_path, "--stop-time", stop)
    assert_refused(r, out, 2, "--stop-time", culprit)


def special_files(tmp_path):
    """A FIFO, a device and a folder: none may be opened as a file, none may hang."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    return {"fifo": fifo, "dev-zero": Path("/dev/zero"), "folder": tmp_path}


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder"])
def test_scenario_path_must_be_a_regular_file(cli, tmp_path, kind):
    path = special_files(tmp_path)[kind]
    r = cli.invoke(app, ["validate", str(path)])
    assert_refused(r, None, 2, str(path), "not a regular file")


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder"])
def test_table_file_must_be_a_regular_file(cli, tmp_path, kind):
    sc = merged(LOOP, sources={"controller.tau_ref": {
        "kind": "table", "file": str(special_files(tmp_path)[kind])}})
    r, out = run_cli(cli, write(tmp_path, sc), tmp_path)
    assert_refused(r, out, 2, "sources['controller.tau_ref'].file", "not a regular file")


@pytest.mark.parametrize("kind", ["fifo", "dev-zero"])
def test_fmu_path_must_be_a_regular_file_or_folder(cli, tmp_path, kind):
    sc = merged(LOOP)
    sc["instances"]["plant"]["fmu"] = str(special_files(tmp_path)[kind])
    r, out = run_cli(cli, write(tmp_path, sc), tmp_path)
    assert_refused(r, out, 2, "instances.plant.fmu", "neither a regular file nor a folder")


def test_a_relative_table_path_may_not_leave_the_scenario_folder(cli, tmp_path):
    """``../../etc/passwd`` is refused and nothing of it is echoed."""
    folder = tmp_path / "a" / "b"
    folder.mkdir(parents=True)
    rel = os.path.relpath("/etc/passwd", folder)
    sc = merged(LOOP, sources={"controller.tau_ref": {"kind": "table", "file": rel}})
    r, out = run_cli(cli, write(folder, sc), tmp_path)
    assert_refused(r, out, 2, "leads out of the scenario's folder", "absolute path")
    assert "root:" not in r.output


def test_a_table_outside_given_by_an_absolute_path_is_read(cli, tmp_path):
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "ref.csv").write_text("time,tau\n0,0\n0.05,0.01\n")
    folder = tmp_path / "scenario"
    folder.mkdir()
    sc = merged(LOOP, sources={"controller.tau_ref": {
        "kind": "table", "file": str(other / "ref.csv"), "time_column": "time",
        "value_column": "tau"}})
    r, out = run_cli(cli, write(folder, sc), tmp_path)
    assert r.exit_code == 0, r.output
    assert (out / "default.csv").exists()


def test_a_csv_error_names_the_line_of_the_file_after_comments(cli, tmp_path):
    (tmp_path / "ref.csv").write_text("# reference torque\n# N.m\ntime,tau\n0,0\n0.01,x\n")
    sc = merged(LOOP, sources={"controller.tau_ref": {
        "kind": "table", "file": "ref.csv", "time_column": "time", "value_column": "tau"}})
    r, out = run_cli(cli, write(tmp_path, sc), tmp_path)
    assert_refused(r, out, 2, "ref.csv line 5: column 1 is not a number")


@pytest.mark.parametrize("limit, text, culprit", [
    ("MAX_TABLE_BYTES", "time,tau\n" + "0,0\n" * 200, "larger than the limit of 100 bytes"),
    ("MAX_TABLE_ROWS", "".join(f"{i * 1e-3},0\n" for i in range(200)), "MAX_TABLE_ROWS = 100"),
])
def test_table_size_is_limited(cli, tmp_path, monkeypatch, limit, text, culprit):
    from sea_fmu.core import sources

    monkeypatch.setattr(sources, limit, 100)
    (tmp_path / "ref.csv").write_text(text)
    sc = merged(LOOP, sources={"controller.tau_ref": {"kind": "table", "file": "ref.csv"}})
    r, out = run_cli(cli, write(tmp_path, sc), tmp_path)
    assert_refused(r, out, 2, culprit)


@pytest.mark.parametrize("setting, culprit", [
    ("Ts=1e300", "Ts: must be <= 1"), ("Ts=1e-20", "Ts: must be >= 1e-06"),
    ("rho=1e300", "cannot be computed for rho=1e+300"),
    ("lam=1e300", "cannot be computed for lam=1e+300"),
])
def test_design_with_extreme_settings_exits_2_in_one_line(cli, setting, culprit):
    r = cli.invoke(app, ["design", "--set", setting])
    assert_refused(r, None, 2, culprit)
    assert len(r.output.strip().splitlines()) == 1


@pytest.mark.parametrize("error, code", [(MemoryError, 1), (OverflowError, 1),
                                         (RecursionError, 1)])
def test_resource_errors_are_one_line_never_a_traceback(cli, tmp_path, monkeypatch, error,
                                                        code):
    """Whatever a limit missed: the run fails with one line and writes nothing."""
    from sea_fmu.cosim import runner

    def boom(*args, **kwargs):
        raise error("simulated")

    monkeypatch.setattr(runner, "compute_metrics", boom)
    r, out = run_cli(cli, write(tmp_path, LOOP), tmp_path)
    assert_refused(r, out, code, "no result was written")
    assert len(r.output.strip().splitlines()) == 1


# ----------------------------------------------------------------------------- signals


def start_run(tmp_path, adversary_fmu, env=None):
    """``sea-fmu run`` in a subprocess on the adversary in mode 4 (0.3 s per doStep, 100
    steps); returns the process once the first doStep has started, and the paths."""
    marker = tmp_path / "started"
    sc = adversary_scenario(adversary_fmu, 4)
    sc["instances"]["adv"]["parameters"].update({"busy": 0.3, "marker": str(marker)})
    path = write(tmp_path, sc)
    out = tmp_path / "res"
    proc = subprocess.Popen([sys.executable, "-m", "sea_fmu.cli", "run", str(path), "--out",
                             str(out), "--no-plots"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    for _ in range(600):  # safety net only: the FMUs are built, this takes seconds
        if marker.exists() or proc.poll() is not None:
            break
        time.sleep(0.1)
    assert marker.exists(), proc.communicate()
    return proc, out


@pytest.mark.parametrize("signals, code, text", [
    ([signal.SIGINT], 130, "sea-fmu: interrupted\n"),
    ([signal.SIGTERM], 143, "sea-fmu: interrupted (SIGTERM)\n"),
    ([signal.SIGINT, signal.SIGINT], 130, "sea-fmu: interrupted\n"),
    ([signal.SIGTERM, signal.SIGINT, signal.SIGTERM], 143, "interrupted (SIGTERM)"),
], ids=["sigint", "sigterm", "two-sigints", "sigterm-then-more"])
def test_signals_during_a_pythonfmu_step_stop_the_run_cleanly(tmp_path, adversary_fmu,
                                                              signals, code, text):
    """The signals arrive while the FMU's Python code runs inside doStep: the step ends,
    every instance is freed, nothing is written and the extracted FMU is removed; a second
    signal is never an fmi2Fatal (exit 1)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc, out = start_run(tmp_path, adversary_fmu, env={**os.environ, "TMPDIR": str(tmp)})
    for s in signals:
        proc.send_signal(s)
        time.sleep(0.05)
    stdout, stderr = proc.communicate(timeout=waits.SUBPROCESS)
    assert proc.returncode == code, stderr
    assert stderr.endswith(text) or text in stderr, stderr
    assert "Traceback" not in stderr and "Fatal" not in stderr, stderr
    assert not out.exists()
    assert not list(tmp_path.glob(".res.tmp-*"))
    assert not list(tmp.iterdir())  # the extracted FMU folder is gone


# ----------------------------------------------------------------------------- temp folders


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temp_folders_of_killed_runs_are_removed_by_the_next_run(
        cli, tmp_path, monkeypatch, adversary_fmu):
    """Folders named with a process id that no longer exists go (beside --out and the
    extracted FMUs); those of live processes and unrelated ones stay."""
    import tempfile

    from sea_fmu.cosim import fmi

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setattr(fmi, "_TEMP_DIRS", [])  # as in a new process
    monkeypatch.setattr(fmi, "_FOLDERS", {})
    dead, alive = dead_pid(), os.getppid()
    stale = [tmp_path / f".res.tmp-{dead}-abcd1234", tmp_path / f".res.probe-{dead}-x",
             tmp / f"sea-fmu-run-{dead}-abcd1234-SeaPlant"]
    kept = [tmp_path / f".res.tmp-{alive}-abcd1234", tmp / f"sea-fmu-run-{alive}-x-SeaPlant",
            tmp / "sea-fmu-SeaPlant-old", tmp_path / ".other.tmp-1-x"]
    for d in stale + kept:
        d.mkdir()
        (d / "file").write_text("x")
    r, out = run_cli(cli, write(tmp_path, adversary_scenario(adversary_fmu, 0)), tmp_path)
    assert r.exit_code == 0, r.output
    assert not [d for d in stale if d.exists()]
    assert all(d.exists() for d in kept)


# ----------------------------------------------------------------------------- all or nothing


def test_a_folder_in_place_of_metrics_json_is_exit_2_before_running(cli, tmp_path):
    out = tmp_path / "res"
    (out / "metrics.json").mkdir(parents=True)
    (out / "default.csv").write_text("old\n")
    r = cli.invoke(app, ["run", str(write(tmp_path, LOOP)), "--out", str(out), "--no-plots"])
    assert_refused(r, None, 2, "metrics.json", "nothing was run")
    assert (out / "default.csv").read_text() == "old\n"


def test_a_failing_swap_leaves_the_results_folder_as_it_was(cli, tmp_path, monkeypatch):
    """The rename that puts the complete new results folder in place of the old one
    fails: exit 1 naming the failure, the old folder is back as it was, no temporary
    folder is left beside it (sea_fmu.cosim.results_folder)."""
    from sea_fmu.cosim import results_folder

    out = tmp_path / "res"
    out.mkdir()
    (out / "default.csv").write_text("old csv\n")
    (out / "metrics.json").write_text("old metrics\n")
    real = os.rename
    refused = []

    def rename(src, dst):
        if Path(dst) == out.resolve() and ".res.new-" in Path(src).name:
            refused.append(src)
            raise OSError(28, "No space left on device")
        real(src, dst)

    monkeypatch.setattr(results_folder.os, "rename", rename)
    r = cli.invoke(app, ["run", str(write(tmp_path, LOOP)), "--out", str(out), "--no-plots"])
    assert refused, "the swap was tried"
    assert_refused(r, None, 1, "No space left on device", "as it was")
    assert sorted(p.name for p in out.iterdir()) == ["default.csv", "metrics.json"]
    assert (out / "default.csv").read_text() == "old csv\n"
    assert (out / "metrics.json").read_text() == "old metrics\n"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".res")) == []


# ----------------------------------------------------------------------------- 5. validate


def with_parameters(instance, **params):
    sc = merged(LOOP)
    sc["instances"][instance]["parameters"].update(params)
    return sc


BAD_PARAMETERS = [
    ("K_s-negative", with_parameters("plant", K_s=-1.0),
     "instances.plant.parameters.K_s: plant (SeaPlant): K_s: must be > 0"),
    ("J_A-zero", with_parameters("plant", J_A=0.0), "plant (SeaPlant): J_A: must be > 0"),
    ("structure-minus-3", with_parameters("controller", structure=-3),
     "instances.controller.parameters.structure: controller (SeaController): structure: "),
    ("K_s-too-stiff-for-the-substep", with_parameters("plant", K_s=1.0e6),
     "plant (SeaPlant): max_substep"),
    ("step-not-a-whole-number-of-samples", with_parameters("controller", Ts=0.0007),
     "not a whole number of samples Ts = 0.0007 s"),
    ("step-shorter-than-the-sample", with_parameters("controller", Ts=0.002),
     "h/Ts = 0.5"),
    ("bad-value-in-one-variant-only", merged(LOOP, variants={
        "ok": {"controller.Kp": 204.0}, "bad": {"controller.rho": -1.0}}),
     "variants.bad['controller.rho']: controller (SeaController): rho: must be > 0, got -1 "
     "(in run bad)"),
    ("arm-frequency-negative", merged(LOOP, instances={
        **LOOP["instances"], "arm": {"fmu": "HumanArm", "parameters": {"frequency": -2.0}}}),
     "arm (HumanArm): frequency: must be >= 0"),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("data, culprit", [c[1:] for c in BAD_PARAMETERS],
                         ids=[c[0] for c in BAD_PARAMETERS])
def test_validate_refuses_what_the_fmus_would_refuse_at_run_time(cli, tmp_path, command,
                                                                 data, culprit):
    """The built-in FMUs' parameters in every run go through the core's own checks, and
    the controller's step rule is checked: validate fails (exit 2), and so does run,
    before running."""
    path = write(tmp_path, data)
    if command == "validate":
        r, out = cli.invoke(app, ["validate", str(path)]), None
    else:
        r, out = run_cli(cli, path, tmp_path)
    assert_refused(r, out, 2, culprit)


def test_every_bad_parameter_is_named_not_only_the_first(cli, tmp_path):
    r = cli.invoke(app, ["validate", str(write(tmp_path, with_parameters(
        "plant", K_s=-1.0, J_A=0.0, b_f=-1.0)))])
    assert_refused(r, None, 2, "K_s: must be > 0", "J_A: must be > 0", "b_f: must be >= 0")


@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
def test_a_step_of_two_samples_is_valid_and_runs(cli, tmp_path, native):
    """Both SeaController builds run m = h/Ts samples a step: validate and run agree."""
    sc = merged(LOOP, time={**LOOP["time"], "step": 0.002})
    for spec in sc["instances"].values():
        spec["native"] = native
    path = write(tmp_path, sc)
    r = cli.invoke(app, ["validate", str(path)])
    assert r.exit_code == 0, r.output
    r, out = run_cli(cli, path, tmp_path)
    assert r.exit_code == 0, r.output


def test_a_design_parameter_of_the_native_controller_is_set_by_the_scenario(cli, tmp_path):
    """The native SeaController designs itself in C, so a scenario sets its Ts like the
    pythonfmu controller's: validate passes, and an unstable design is refused by name."""
    sc = with_parameters("controller", Ts=0.0005)
    for spec in sc["instances"].values():
        spec["native"] = True
    r = cli.invoke(app, ["validate", str(write(tmp_path, sc))])
    assert r.exit_code == 0, r.output
    sc = with_parameters("controller", structure=1, Ki=0.0)
    for spec in sc["instances"].values():
        spec["native"] = True
    r = cli.invoke(app, ["validate", str(write(tmp_path, sc))])
    assert_refused(r, None, 2, "instances.controller: controller (SeaController)", "unstable")


@pytest.mark.parametrize("source, culprit", [
    ({"kind": "chirp", "amplitude": 0.001, "f0": 0.0, "f1": 1.0e6, "duration": 0.05},
     "sources['controller.tau_ref'].f1: a chirp up to 1e+06 Hz is above the Nyquist frequency "
     "500 Hz"),
    ({"kind": "sum", "terms": [{"kind": "constant", "value": 0.0},
                               {"kind": "sine", "amplitude": 0.001, "frequency": 600.0}]},
     "sources['controller.tau_ref'].terms[1].frequency: a sine up to 600 Hz"),
    ({"kind": "table", "points": [[0.0, 0.0], [1e-4, 0.01]]},
     "table points 0.0001 s apart are closer than the step 0.001 s"),
], ids=["chirp-to-1MHz", "sine-in-a-sum", "dense-table"])
def test_content_above_nyquist_is_a_warning_not_an_error(cli, tmp_path, source, culprit):
    path = write(tmp_path, merged(LOOP, sources={"controller.tau_ref": source}))
    r = cli.invoke(app, ["validate", str(path)])
    assert r.exit_code == 0, r.output
    assert f"warning: {path}:" in r.output and culprit in r.output
    r, out = run_cli(cli, path, tmp_path)
    assert r.exit_code == 0 and culprit in r.output, r.output


def test_the_paper_scenarios_have_no_warning(cli):
    scenarios = sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.yaml"))
    r = cli.invoke(app, ["validate", *map(str, scenarios)])
    assert r.exit_code == 0, r.output
    assert "warning" not in r.output
