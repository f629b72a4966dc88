"""The adversarial corpus (issue 11): hostile scenarios, arguments and runs, at the CLI.

Every case asserts the documented outcome: the exit code (0 ok, 1 simulation failed,
2 bad input, 130/143 interrupted), a message naming the culprit, no traceback, and
no result written. The work each case may cost is bounded by the limits of
:mod:`sea_fmu.cosim.limits` themselves, not by wall-clock asserts; the signal
cases run ``sea-fmu`` in a subprocess whose ``timeout`` is only a safety net.
"""

from __future__ import annotations

import sys
import textwrap

import pytest
import yaml
from typer.testing import CliRunner

from sea_fmu.cli.app import app

#: A test FMU that misbehaves on purpose, after ``t_fail`` [s], in the way ``mode`` says:
#: 0 never; 1 its unrecorded output ``z`` turns NaN while ``y`` stays finite (a quantised
#: sensor hiding a NaN state); 2 ``doStep`` logs an error and returns fmi2Discard;
#: 3 it logs an error and returns OK.
ADVERSARY = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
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
            self.register_variable(Real("u", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output,
                                        initial=Fmi2Initial.exact))
            self.register_variable(Real("z", causality=Fmi2Causality.output,
                                        initial=Fmi2Initial.exact))

        def do_step(self, t, h):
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
    from pythonfmu.builder import FmuBuilder

    folder = tmp_path_factory.mktemp("adversary")
    script = folder / "seatest_adversary.py"
    script.write_text(ADVERSARY)
    saved = list(sys.path)
    try:
        return FmuBuilder.build_FMU(script, dest=folder / "out")
    finally:
        sys.path[:] = saved
        sys.modules.pop("seatest_adversary", None)


@pytest.fixture(scope="module")
def cli():
    return CliRunner()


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
    """Issue 11, item 1: ``phi_L_in`` steps by 1e308; the sensor quantiser would publish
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
