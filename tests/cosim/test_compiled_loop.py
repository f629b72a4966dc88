"""The compiled loop (sea_fmu.cosim.compiled) against the Python master, on the native FMUs.

Reference: :class:`sea_fmu.cosim.master.Master` itself, run on the same native FMUs
with the same arguments. The requirement is trajectories within 1e-12 of each
signal's range; the loop does the master's floating-point operations in the
master's order (no fused multiply-add), so the tests ask for more: bit-identical
records, the same log, and the same failures with the same messages.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.sources import Constant, Sine, Step, Sum
from sea_fmu.cosim import compiled, fmi
from sea_fmu.cosim.interrupt import Interrupted
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.plan import Connection, InstanceConfig, SimulationError
from sea_fmu.cosim.runner import build_master
from sea_fmu.cosim.scenario.checks import validate_against_fmus
from sea_fmu.cosim.scenario.load import load_scenario
from sea_fmu.fmu.build import default_cache_dir
from sea_fmu.fmu.native import header_dir

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
H = 1e-3


# ----------------------------------------------------------------------------- helpers


def scenario_master(name: str, variant: str, coupling: str | None = None):
    """A factory of fresh Masters for one variant of a scenario file, on native FMUs."""
    def make(native_fmus):
        sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml").with_native()
        if coupling is not None:
            copy = sc.model_copy(deep=True)
            copy.coupling.method = coupling
            copy._file, copy._lines = sc._file, sc._lines
            sc = copy
        infos = validate_against_fmus(sc)
        (v,) = [v for v in sc.expand_variants() if v.name == variant]
        return build_master(sc, infos, v)
    return make


def loop(ctrl=None, plant=None, connections=None, sources=None, record=(), stop=0.2,
         step=H, coupling="gauss-seidel", output_interval=None):
    """A factory of the load-fixed torque loop of paper Fig. 9 (controller first)."""
    conns = connections if connections is not None else [
        Connection(("ctrl", "omega_d"), ("plant", "omega_d")),
        Connection(("plant", "tau_L_meas"), ("ctrl", "tau_meas")),
        Connection(("plant", "phi_L"), ("ctrl", "phi_L_meas")),
    ]
    srcs = sources if sources is not None else {("ctrl", "tau_ref"): Sine(0.01, 2.0)}
    rec = None if record is None else (list(record) or [("plant", "tau_L"), ("ctrl", "omega_d")])

    def make(native_fmus):
        return Master([InstanceConfig("ctrl", native_fmus["SeaController"], ctrl or {"mode": 0}),
                       InstanceConfig("plant", native_fmus["SeaPlant"], plant or {"load_mode": 0})],
                      conns, srcs, rec, 0.0, stop, step, output_interval, coupling)
    return make


def outcome(run):
    """``("ok", data)`` or the exception's type, text, instance, variable and time."""
    try:
        return "ok", run()
    except Exception as exc:
        return (type(exc), str(exc), getattr(exc, "instance", None),
                getattr(exc, "variable", None), getattr(exc, "time", None))


def both(make, native_fmus):
    """Run the Python master and the compiled loop on fresh Masters; return both outcomes
    and both logs (a plan refused when the Master is made is the same refusal for both)."""
    made = []

    def run_python():
        made.append(make(native_fmus))
        return made[-1].run()

    def run_compiled():
        made.append(make(native_fmus))
        return compiled.run_as_master(made[-1])

    a = outcome(run_python)
    logs = [made[-1].log if made else []]
    n = len(made)
    b = outcome(run_compiled)
    logs.append(made[-1].log if len(made) > n else [])
    return a, b, logs[0], logs[1]


# ----------------------------------------------------------------------------- trajectories

FACTOR_OFFSET = [Connection(("ctrl", "omega_d"), ("plant", "omega_d"), factor=0.8, offset=0.5),
                 Connection(("plant", "tau_L_meas"), ("ctrl", "tau_meas"), factor=1.25,
                            offset=-0.002),
                 Connection(("plant", "phi_L"), ("ctrl", "phi_L_meas"), offset=0.01)]

TRAJECTORIES = {
    "fig9-two_dof": scenario_master("load_fixed_sine", "two_dof"),
    "fig9-pi": scenario_master("load_fixed_sine", "pi"),
    "fig9-two_dof-jacobi": scenario_master("load_fixed_sine", "two_dof", "jacobi"),
    "fig9-pi-jacobi": scenario_master("load_fixed_sine", "pi", "jacobi"),
    "impedance-compensated-1.0Ks": scenario_master("impedance", "compensated-Id_1.0Ks"),
    "impedance-inverse-1.4Ks": scenario_master("impedance", "inverse-Id_1.4Ks"),
    "impedance-uncompensated-0.2Ks-jacobi": scenario_master("impedance",
                                                            "uncompensated-Id_0.2Ks", "jacobi"),
    "impulse-three-instances": scenario_master("impulse", "Id_1.0Ks"),
    # a source summed into a connected input, factors and offsets on every connection
    "factor-offset-and-source": loop(connections=FACTOR_OFFSET, sources={
        ("ctrl", "tau_ref"): Sine(0.01, 2.0), ("ctrl", "tau_meas"): Constant(0.003)}),
    "factor-offset-jacobi": loop(connections=FACTOR_OFFSET, coupling="jacobi"),
    # every output of every instance (record=None), noise on
    "record-all-outputs": loop(record=None, plant={"load_mode": 0, "noise_variance": 0.01,
                                                   "seed": 3}),
    # inputs, parameters, an Integer and a Boolean, every 3rd step; 0.2 s = 66 rows + 2 steps
    "record-extras-every-3": loop(record=[("ctrl", "tau_meas"), ("plant", "J_A"),
                                          ("ctrl", "mode"), ("ctrl", "compensator"),
                                          ("plant", "tau_h"), ("plant", "tau_L")],
                                  output_interval=3e-3),
    # every 4th step, the stop time on a recorded row (its inputs evaluated at the stop)
    "record-every-4-stop-on-row": loop(record=[("plant", "omega_d"), ("ctrl", "tau_meas"),
                                               ("ctrl", "phi_L_meas")], output_interval=4e-3),
}


@pytest.mark.parametrize("make", TRAJECTORIES.values(), ids=TRAJECTORIES.keys())
def test_the_compiled_loop_gives_the_masters_record_bit_for_bit(native_fmus, make):
    """Same columns, same times, every value bit-identical (stronger than the 1e-12 of
    range required), and the same FMU log."""
    (ok_a, a), (ok_b, b), log_a, log_b = both(make, native_fmus)
    assert (ok_a, ok_b) == ("ok", "ok"), (a, b)
    assert a.dtype == b.dtype
    assert len(a) == len(b)
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    assert log_b == log_a


def test_run_compiled_returns_time_and_record_rows(native_fmus):
    """``run_compiled``: ``time`` is ``t0 + r k h`` and ``record`` holds the columns in
    record order, as the plan's ``to_structured`` turns them into the master's array."""
    master = loop(output_interval=2e-3, stop=0.05)(native_fmus)
    plan = compiled.compiled_plan(master)
    time, record = compiled.run_compiled(plan)
    rows = 0.05 / 2e-3 + 1
    assert record.shape == (round(rows), 2)
    assert np.array_equal(time, (np.arange(round(rows)) * 2) * H)
    assert plan.columns == [("plant", "tau_L"), ("ctrl", "omega_d")]
    data = plan.to_structured(time, record)
    assert np.array_equal(data["ctrl.omega_d"], record[:, 1])
    again = compiled.run_compiled(plan)  # a plan runs again, on new instances
    assert np.array_equal(again[1], record)


# ----------------------------------------------------------------------------- failures

NAN = float("nan")
FAILURES = {
    # fmi2ExitInitializationMode returns fmi2Error; the variable comes from the FMU's log
    "bad-plant-parameter": loop(plant={"load_mode": 0, "J_A": -1.0}),
    # the controller's design (made in C when it leaves initialisation) is refused
    "design-refused": loop(ctrl={"mode": 0, "structure": 1, "Ki": 0.0}),
    # fmi2DoStep returns fmi2Error: an input start value the plant refuses at its first step
    "nan-input-refused-by-the-plant": loop(plant={"load_mode": 0, "tau_h": NAN}),
    # fmi2DoStep returns fmi2Error: a step that is not a whole number of samples Ts
    "step-is-not-m-Ts": loop(step=1.5e-3, stop=0.3),
    # fmi2DoStep returns fmi2Error mid-run: a 1e308 load step at t = 0.01 s
    "huge-load-step-mid-run": loop(plant={"load_mode": 1}, sources={
        ("ctrl", "tau_ref"): Sine(0.01, 2.0), ("plant", "phi_L_in"): Step(1e308, start=0.01)}),
    # the command goes NaN downstream of a 1e308 factor, mid-run
    "nan-output-downstream-of-a-huge-factor": loop(connections=[
        Connection(("ctrl", "omega_d"), ("plant", "omega_d")),
        Connection(("plant", "tau_L"), ("ctrl", "tau_meas"), factor=1e308)]),
    # a connection plus its source overflow: the input is not set
    "overflowing-input": loop(connections=[
        Connection(("ctrl", "omega_d"), ("plant", "omega_d")),
        Connection(("plant", "tau_L"), ("ctrl", "tau_meas"), factor=1e308, offset=1e308)],
        sources={("ctrl", "tau_ref"): Sine(0.01, 2.0), ("ctrl", "tau_meas"): Constant(1.7e308)}),
    # a source that overflows to inf at t = 0.05 s (checked before the run starts)
    "source-not-finite": loop(sources={
        ("ctrl", "tau_ref"): Sum([Step(1.5e308), Step(1.5e308, start=0.05)])}),
    "unknown-parameter": loop(plant={"load_mode": 0, "nope": 1.0}),
    "parameter-not-a-number": loop(plant={"load_mode": 0, "J_A": "abc"}),
    "integer-parameter-infinite": loop(plant={"load_mode": float("inf")}),
    "connection-from-an-input": loop(connections=[
        Connection(("ctrl", "tau_ref"), ("plant", "omega_d"))]),
    "record-unknown-variable": loop(record=[("ctrl", "nope")]),
}


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("make", FAILURES.values(), ids=FAILURES.keys())
def test_a_failing_run_fails_with_the_masters_error(native_fmus, make):
    """The same exception class, text, instance, variable and time, and the same log."""
    a, b, log_a, log_b = both(make, native_fmus)
    assert a[0] != "ok", "the case must fail"
    assert b == a
    assert log_b == log_a


def test_a_mid_run_failure_names_instance_variable_and_time(native_fmus):
    """The mid-run case spelled out, so the comparison above cannot pass on two empty
    messages: the plant, one of its variables and the time of the load step, in the
    text and in the attributes."""
    _, (cls, text, inst, var, t), _, _ = both(FAILURES["huge-load-step-mid-run"], native_fmus)
    assert cls is SimulationError
    assert inst == "plant"
    assert var in fmi.model_info(native_fmus["SeaPlant"]).variables
    assert 0.01 - 1e-12 <= t <= 0.011 + 1e-12
    assert text.startswith(f"instance 'plant', variable '{var}', t = {t:.9g} s: ")


# ----------------------------------------------------------------------------- refusals


def test_a_non_native_fmu_is_refused_with_a_reason(native_fmus, nan_fmu):
    """A pythonfmu FMU: CompiledLoopUnsupported (a SeaFmuError and NotImplementedError)
    naming the instance, before anything is instantiated."""
    master = Master([InstanceConfig("plant", native_fmus["SeaPlant"], {"load_mode": 0}),
                     InstanceConfig("nan", Path(nan_fmu))],
                    [Connection(("plant", "tau_L"), ("nan", "u"))], stop=0.01, step=H)
    with pytest.raises(compiled.CompiledLoopUnsupported) as info:
        compiled.compiled_plan(master)
    assert isinstance(info.value, SeaFmuError)
    assert isinstance(info.value, NotImplementedError)
    assert len(info.value.reasons) == 1
    assert "instance 'nan'" in info.value.reasons[0]
    assert "not a native sea-fmu FMU" in info.value.reasons[0]


def test_an_unreadable_fmu_is_refused_by_the_plan(tmp_path):
    """A missing file: the plan (which both loops run) refuses it, naming the instance,
    before anything is instantiated."""
    with pytest.raises(SimulationError, match="instance 'plant'.*cannot open FMU"):
        Master([InstanceConfig("plant", tmp_path / "missing.fmu")], stop=0.01, step=H)


# ----------------------------------------------------------------------------- progress, signals


def test_progress_reports_every_step_once(native_fmus):
    master = loop(stop=0.1)(native_fmus)
    calls = []
    compiled.run_compiled(compiled.compiled_plan(master), progress=calls.append,
                          progress_every=7)
    assert sum(calls) == 100
    assert calls[:-1] == [7] * (len(calls) - 1)


def test_ctrl_c_stops_the_run_between_chunks_and_frees_the_instances(native_fmus):
    """SIGINT arrives during the first chunk: Interrupted after it, the instances freed
    (the same plan then runs to the end)."""
    plan = compiled.compiled_plan(loop(stop=0.1)(native_fmus))

    def interrupt(n):
        os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(Interrupted) as info:
        compiled.run_compiled(plan, progress=interrupt, progress_every=10)
    assert info.value.signum == signal.SIGINT
    time, _ = compiled.run_compiled(plan)
    assert time[-1] == pytest.approx(0.1)


# ----------------------------------------------------------------------------- the C source


def _compilers() -> list[str]:
    found = [os.environ.get("CC", "cc").split()[0], "gcc", "clang"]
    return list(dict.fromkeys(c for c in found if shutil.which(c)))


@pytest.mark.parametrize("cc", _compilers())
def test_the_loop_compiles_without_warnings(cc, tmp_path):
    """C99, -Wall -Wextra -pedantic, every warning an error, with each compiler found."""
    source = compiled.loop_source_dir() / "cloop.c"
    cmd = [cc, *compiled.CFLAGS, "-Werror", "-I", str(header_dir("2.0")), str(source),
           "-o", str(tmp_path / "cloop.so"), *compiled.LIBS]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""


def test_the_loop_is_built_once_per_version_in_the_cache():
    path = compiled.loop_library_path()
    assert path.parent == default_cache_dir().parent / "cloop"
    assert compiled.loop_library_path() == path


def test_a_noise_source_over_many_chunks_is_read_once_per_step(tmp_path):
    """A noise source is a stream read in order: the compiled loop's chunks overlap by
    one step, and each step's sample must still be drawn once (it failed with 'chunks
    must be read in order' after the first chunk). The sequence equals the Python
    master's, bit for bit (same generator, same machine, same run)."""
    from sea_fmu.cosim.runner import run

    text = (ROOT / "scenarios/load_fixed_sine.yaml").read_text()
    text = text.replace("controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}",
                        "controller.tau_ref: {kind: noise, std: 0.001, seed: 3}")
    assert "kind: noise, std" in text
    path = tmp_path / "noise_source.yaml"
    path.write_text(text)
    stop = 10.0  # 10 001 steps: the loop reads its sources in chunks of at most 4096 rows
    native = run(path, stop_time=stop, write=False, variants=["two_dof"], native=True)
    python = run(path, stop_time=stop, write=False, variants=["two_dof"], native=False)
    a = native["two_dof"].data["controller.tau_ref"]
    b = python["two_dof"].data["controller.tau_ref"]
    assert len(a) == len(b) == round(stop / 1e-3) + 1
    assert np.array_equal(a, b)
    assert 0.0009 < np.std(a) < 0.0011
