"""``sea-fmu design``: the human table, the JSON object and its errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from sea_fmu.analysis.loop import bandwidth
from sea_fmu.cli.app import app
from sea_fmu.core.synthesis import design_two_dof

runner = CliRunner()


def run(*args):
    return runner.invoke(app, list(args))


def test_json_has_the_documented_keys():
    res = run("design", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    for key in ("plant", "C1", "C2", "G1", "CL", "bandwidth_hz", "phase_at_bandwidth_deg",
                "closed_loop_poles", "margins", "pi"):
        assert key in out
    for key in ("plant", "C1", "C2", "G1", "CL"):
        assert set(out[key]) == {"num", "den"}
    # the figures are those the library computes for the paper's design
    d = design_two_dof()
    np.testing.assert_allclose(out["C1"]["num"], d.C1.num)
    np.testing.assert_allclose(out["C2"]["den"], d.C2.den)
    assert out["bandwidth_hz"] == pytest.approx(bandwidth(d.G1)[0] / (2 * np.pi))
    poles = np.sort_complex([complex(re, im) for re, im in out["closed_loop_poles"]])
    np.testing.assert_allclose(poles, d.closed_loop_poles)
    assert out["pi"]["C1"]["num"] == [204.0, 111.0]


def test_set_changes_the_design():
    a = json.loads(run("design", "--json").stdout)
    b = json.loads(run("design", "--json", "--set", "rho=0.005").stdout)
    assert b["bandwidth_hz"] < a["bandwidth_hz"]  # more weight on effort: slower tracking


def test_human_table():
    res = run("design")
    assert res.exit_code == 0
    assert "-3 dB bandwidth of G1" in res.stdout and "PI baseline" in res.stdout


@pytest.mark.slow  # a CLI subprocess per case
@pytest.mark.parametrize("arg, culprit", [
    ("foo=1", "foo"),
    ("rho=abc", "rho"),
    ("rho=-1", "rho"),
    ("K_s=0", "K_s"),
    ("Ts=nan", "Ts"),
    ("rho", "rho"),
    ("Ki=1e9", "PI"),
])
def test_bad_settings_exit_2_with_one_line(arg, culprit):
    proc = subprocess.run([sys.executable, "-m", "sea_fmu.cli.app", "design", "--set", arg],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert culprit in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("order", [1, 3])
def test_design_for_a_delayed_plant(order):
    """--set T_d and pade_order reach the synthesis: G1 carries the approximant's N poles."""
    plain = json.loads(run("design", "--json").stdout)
    res = run("design", "--json", "--set", "T_d=0.0015", "--set", f"pade_order={order}")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["parameters"]["T_d"] == 0.0015 and out["parameters"]["pade_order"] == order
    assert len(out["G1"]["den"]) == len(plain["G1"]["den"]) + order
    assert out["delay_cost"]["pade_order"] == order


def test_design_refuses_a_pade_order_out_of_range():
    res = run("design", "--set", "T_d=0.001", "--set", "pade_order=9")
    assert res.exit_code == 2 and "pade_order" in res.output
