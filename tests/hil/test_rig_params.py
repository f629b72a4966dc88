"""A rig that is not the model: ``sea-fmu rig --set/--params/--delay/--fig9-noise``."""

from __future__ import annotations

import json
from dataclasses import fields

import pytest
import waits

from sea_fmu.core.errors import ParameterError
from sea_fmu.core.interface import SEA_PLANT
from sea_fmu.core.params import MechanismParams, SeaParams
from sea_fmu.hil.bridge import BridgeClient
from sea_fmu.hil.rig import FIG9_NOISE_VARIANCE, RIG_PARAMETERS, VirtualRig, rig_plant

pytestmark = pytest.mark.hil
pytestmark = [pytestmark, pytest.mark.slow]

LOOPBACK = "127.0.0.1"
#: A valid value other than the default for every SeaPlant parameter.
OTHER = {"load_mode": 2, "seed": 3, "phi_A0": 0.01, "phi_L0": 0.02, "noise_variance": 1e-4,
         "T_d": 1e-3, "encoder_resolution": 1e-5}


def other_value(name: str):
    return OTHER.get(name, 0.9 * RIG_PARAMETERS[name].start)


def where(built, name: str):
    """The value the built plant actually uses for ``name``."""
    plant = built.plant
    if name in {f.name for f in fields(SeaParams)}:
        return getattr(plant.sea, name)
    if name in {f.name for f in fields(MechanismParams)}:
        return getattr(plant.mech, name)
    if name in ("phi_A0", "phi_L0"):
        return getattr(built, name)
    return getattr(plant, name)


def test_every_seaplant_parameter_is_settable():
    assert set(RIG_PARAMETERS) == {v.name for v in SEA_PLANT if v.causality == "parameter"}


@pytest.mark.parametrize("name", list(RIG_PARAMETERS))
def test_set_reaches_the_plant(name):
    value = other_value(name)
    built = rig_plant({name: str(value)})  # as from --set NAME=VALUE
    assert where(built, name) == value
    assert built.differences() == {name: value}


@pytest.mark.parametrize("values, words", [
    ({"J_X": 1.0}, "J_X: not a parameter of SeaPlant"),
    ({"load_mode": "1.5"}, "load_mode: expected an integer"),
    ({"J_A": "heavy"}, "J_A: expected a number"),
    ({"J_A": "-1"}, "J_A: must be > 0"),
    ({"T_d": "0.2"}, "T_d: must be <="),
])
def test_bad_values_are_refused_naming_them(values, words):
    with pytest.raises(ParameterError, match=words):
        rig_plant(values)


def exchange_all(rig, commands, h=1e-3):
    # max_missed = 1: any reply missed fails the test, so it is awaited generously
    client = BridgeClient(host=LOOPBACK, port=rig.port, timeout=waits.REPLY_TIMEOUT,
                          max_missed=1)
    try:
        client.hello()
        out = [client.exchange(k * h, h, u).values for k, u in enumerate(commands)]
        client.stop(len(commands) * h)
    finally:
        client.close()
    return out


def test_the_rig_delays_the_command_by_T_d():
    """--delay 2.5 ms: over the UDP protocol nothing moves before 2.5 ms, then it does;
    a session starts from the initial angles set."""
    built = rig_plant({"T_d": 2.5e-3, "encoder_resolution": 0.0, "phi_A0": 0.01,
                       "phi_L0": 0.01})
    rig = VirtualRig(built.plant, timeout=waits.RIG_WATCHDOG, wait=waits.RIG_FIRST_HELLO,
                     initial=(built.phi_A0, built.phi_L0)).start()
    replies = exchange_all(rig, [5.0] * 4)
    rig.join(waits.JOIN)
    assert all(abs(r["omega_A"]) < 1e-15 for r in replies[:2])   # at rest, to rounding
    assert replies[2]["omega_A"] > 1e-3 and replies[0]["phi_A"] == pytest.approx(0.01)
    assert all(r["omega_cmd"] == 5.0 for r in replies)


def cli(*args):
    import typer
    from typer.testing import CliRunner

    from sea_fmu.cli.rig import rig

    app = typer.Typer()
    app.command()(rig)
    app.command("noop")(lambda: None)  # two commands: "rig" is then a subcommand
    return CliRunner().invoke(app, ["rig", "--port", "0", "--wait", "0.2", "--fast",
                                    *map(str, args)])


def write_params(path, **parameters):
    path.write_text(json.dumps({"format": "sea-fmu-params", "version": 1,
                                "parameters": parameters}))
    return path


def test_rig_command_stands_up_the_plant_it_is_given(tmp_path):
    path = write_params(tmp_path / "p.json", J_A=9e-4, T_d=1e-3)
    result = cli("--params", path, "--set", "b_f=0.004", "--delay", "0.0015", "--fig9-noise")
    assert result.exit_code == 0, result.output
    line = next(x for x in result.output.splitlines() if x.startswith("plant: "))
    noise = f"noise_variance={FIG9_NOISE_VARIANCE:g}"
    for part in ("J_A=0.0009", "b_f=0.004", "T_d=0.0015", noise):
        assert part in line   # --delay overrides the file's T_d
    assert "no controller within 0.2 s" in result.output


def test_rig_command_with_the_defaults_says_so():
    result = cli()
    assert result.exit_code == 0 and "plant: SeaPlant's defaults (paper Table 1)" in result.output


@pytest.mark.parametrize("args, words", [
    (["--set", "T_d=0.001", "--delay", "0.002"], "T_d: given both by --set and by --delay"),
    (["--set", "seed=1", "--seed", "2"], "seed: given both by --set and by --seed"),
    (["--fig9-noise", "--noise-variance", "0.1"], "--fig9-noise and --noise-variance"),
    (["--fig9-noise", "--set", "noise_variance=0.1"], "given both by --set and by --fig9-noise"),
    (["--set", "J_A"], "--set expects NAME=VALUE"),
    (["--set", "J_A=1e-3", "--set", "J_A=2e-3"], "J_A: given twice"),
    (["--set", "K_q=1"], "K_q: not a parameter of SeaPlant"),
    (["--delay", "-0.001"], "T_d: must be >= 0"),
    (["--params", "{missing}"], "missing.json: cannot be read"),
    (["--params", "{bad}"], "bad.json: parameters.J_L: unknown parameter"),
])
def test_rig_command_refuses_bad_plants_with_exit_2(tmp_path, args, words):
    files = {"missing": tmp_path / "missing.json",
             "bad": write_params(tmp_path / "bad.json", J_L=1e-5)}
    result = cli(*(a.format(**files) for a in args))
    assert result.exit_code == 2, result.output
    assert words in result.output
