"""The summary lines ``sea-fmu run`` prints: every figure with its unit, taken from the FMU
interface (``sea_fmu/core/interface.py``); a bandwidth the estimate does not reach is said
in the plot's words (``frf.NOT_REACHED``)."""

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sea_fmu.analysis.metrics import KINDS, frf
from sea_fmu.core.interface import variable

ROOT = Path(__file__).resolve().parents[2]


def unit(model: str, name: str) -> str:
    return variable(model, name)[1].unit


# one table of figures per kind, as compute() returns them (the figures are invented;
# the units are the interface's)
UNITS = {"plant.tau_L": unit("SeaPlant", "tau_L"), "plant.phi_L": unit("SeaPlant", "phi_L"),
         "controller.tau_ref": "N.m",
         "controller.omega_d": unit("SeaController", "omega_d")}
CASES = [
    ("tracking", {"kind": "tracking", "reference": "controller.tau_ref", "output": "plant.tau_L",
                  "rms_error": 0.005712, "max_error": 0.008364, "rms_reference": 0.0233,
                  "relative_rms": 0.245, "n_samples": 4001},
     "RMS error 0.005712 N.m, max 0.008364 N.m (24.5 % of the reference RMS)"),
    ("noise", {"kind": "noise", "signal": "controller.omega_d", "std": 20.19},
     "std 20.19 rad/s"),
    ("saturation", {"kind": "saturation", "signal": "controller.omega_d", "limit": 50.0,
                    "time_s": 0.25, "fraction": 0.0625, "episodes": 3},
     "0.25 s at the limit 50 rad/s (6.25 % of the window, 3 episodes)"),
    ("stiffness", {"kind": "stiffness", "torque": "plant.tau_L", "angle": "plant.phi_L",
                   "K": 0.0684, "target": 0.0678, "ratio": 1.0088,
                   "theory": {"K": 0.0681}},
     "K = 0.0684 N.m/rad, target 0.0678 N.m/rad (ratio 1.009), theory 0.0681 N.m/rad"),
    ("frf", {"kind": "frf", "bandwidth_hz": math.nan, "phase_at_bandwidth_deg": math.nan,
             "band_hz": [0.1, 5.0], "theory": {"bandwidth_hz": 12.16,
                                               "phase_at_bandwidth_deg": -85.5}},
     "-3 dB bandwidth not reached in band (up to 5 Hz) (theory G1: 12.16 Hz, -85.5 deg)"),
    ("frf", {"kind": "frf", "bandwidth_hz": 12.2, "phase_at_bandwidth_deg": -85.04,
             "band_hz": [0.1, 40.0]},
     "-3 dB bandwidth 12.2 Hz, phase -85.0 deg"),
]


@pytest.mark.parametrize("kind, figures, line", CASES, ids=[c[0] for c in CASES])
def test_each_kind_prints_its_figures_with_units(kind, figures, line):
    assert KINDS[kind].summary(figures, UNITS) == line


def test_units_come_from_the_interface_not_from_the_line():
    """The same figure with another unit in the column table prints that unit."""
    f = {"kind": "noise", "signal": "x.y", "std": 2.0}
    assert KINDS["noise"].summary(f, {"x.y": "rad"}) == "std 2 rad"
    assert KINDS["noise"].summary(f, {"x.y": "1"}) == "std 2"      # dimensionless
    assert KINDS["noise"].summary(f, {}) == "std 2"                 # unknown


def test_not_reached_is_one_wording():
    assert frf.NOT_REACHED.format(f_max=5.0) == "not reached in band (up to 5 Hz)"
    assert "n/a Hz" not in frf.bandwidth_text({"bandwidth_hz": None, "band_hz": [0.1, 5.0]})


@pytest.mark.slow
def test_sea_fmu_run_prints_units_on_every_summary_line(tmp_path):
    """``sea-fmu run`` in a fresh interpreter (load_fixed_sine, 1.5 s, no plots): every
    figure of every summary line carries its unit or is a percentage or a count."""
    r = subprocess.run([sys.executable, "-m", "sea_fmu.cli", "run",
                        str(ROOT / "scenarios/load_fixed_sine.yaml"), "--stop-time", "1.5",
                        "--no-plots", "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if re.match(r"^(two_dof|pi): ", ln)]
    assert len(lines) == 2 * 4  # two variants x tracking and three noise metrics
    tau, omega = UNITS["plant.tau_L"], UNITS["controller.omega_d"]
    assert (tau, omega) == ("N.m", "rad/s")
    num = r"-?\d[\d.e+-]*"
    for v in ("two_dof", "pi"):
        assert re.search(rf"^{v}: tracking: RMS error {num} {tau}, max {num} {tau} "
                         rf"\({num} % of the reference RMS\)$", r.stdout, re.M), r.stdout
        assert re.search(rf"^{v}: command_noise: std {num} {re.escape(omega)}$", r.stdout,
                         re.M), r.stdout
        assert re.search(rf"^{v}: torque_noise: std {num} {tau}$", r.stdout, re.M), r.stdout
