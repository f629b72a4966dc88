"""Identify a rig that is not the model, redesign for it, verify on it.

Rigs with errors drawn within +-40 % on J_A, b_f, K_pv, K_iv (K_s at its datasheet
value) and a delay within 0 to 3 ms, the 10 s chirp with the Fig. 9 sensor noise. The
verification runs step the rig's plant in process (:func:`run_loop`); one test checks
that this is what the bridge gives, bit for bit.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sea_fmu.core.params import SeaParams
from sea_fmu.report.hardware_loop import (
    IDENTIFIED,
    RANDOM_DELAY_MAX,
    RANDOM_ERROR,
    chirp_record,
    close_the_loop,
    delay_for_paper_bandwidth,
    hardware_loop_section,
    random_rig,
    report_rig,
)

pytestmark = pytest.mark.slow

#: The bounds: parameters within 3 %, the delay within 0.25 ms, the rendered
#: stiffness at 1.0 K_s within 2 %, the closed-loop FRF within 1 dB of G1.
PARAM_TOL, DELAY_TOL, STIFFNESS_TOL, FRF_TOL_DB = 0.03, 0.25e-3, 0.02, 1.0


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_a_random_rig_is_identified_and_the_redesign_meets_its_targets(seed):
    rig = random_rig(seed)
    table1 = SeaParams()
    assert max(abs(rig.parameters[n] / getattr(table1, n) - 1.0)
               for n in ("J_A", "b_f", "K_pv", "K_iv")) > 0.1  # the rig is not Table 1
    res = close_the_loop(rig, bridge=False, quick=True, seed=seed)
    errors = res.errors()
    for name in IDENTIFIED:
        tol = DELAY_TOL if name == "T_d" else PARAM_TOL
        assert abs(errors[name]) <= tol, (name, errors[name])
    red, nom = res.redesign, res.nominal
    assert red.design.sea.T_d == res.identification.parameters["T_d"]
    assert abs(red.stiffness_error) <= STIFFNESS_TOL
    assert red.frf_max_db <= FRF_TOL_DB
    assert nom.frf_max_db > red.frf_max_db   # the nominal design misses its G1 by more


def test_random_rigs_stay_in_the_issues_ranges():
    t1 = SeaParams()
    for seed in range(20):
        p = random_rig(seed).parameters
        for name in ("J_A", "b_f", "K_pv", "K_iv"):
            assert abs(p[name] / getattr(t1, name) - 1.0) <= RANDOM_ERROR
        assert p["K_s"] == t1.K_s and 0.0 <= p["T_d"] <= RANDOM_DELAY_MAX


def test_the_bridge_chirp_is_the_in_process_chirp():
    """The chirp through SeaPlantBridge and a VirtualRig on a loopback port records what
    the rig's plant stepped in process records: the verification's shortcut is exact."""
    rig = report_rig()
    by_bridge = chirp_record(rig, bridge=True)
    in_process = chirp_record(rig, bridge=False)
    for name in ("plant.omega_d", "plant.tau_L_meas", "plant.phi_A", "plant.omega_A",
                 "plant.tau_L"):
        assert np.array_equal(by_bridge[name], in_process[name]), name


def test_report_section(tmp_path):
    sec = hardware_loop_section(tmp_path, quick=True)
    assert (tmp_path / "hardware_loop.png").stat().st_size > 0
    numbers = json.loads(json.dumps(sec.numbers, default=float))
    assert numbers["via"] == "bridge"
    assert abs(numbers["errors"]["T_d"]) <= DELAY_TOL
    assert numbers["redesign"]["frf_max_db"] <= FRF_TOL_DB
    text = sec.markdown()
    assert "Closing the hardware loop" in text and "hardware_loop.png" in text
    assert "17 Hz" in text


def test_the_paper_bandwidth_needs_another_plant_and_a_delay():
    """17 Hz at 130 deg: the bandwidth from the plant, then the delay from the lag."""
    from sea_fmu.core.synthesis import bandwidth, design_two_dof, phase_deg

    rows = {r["name"]: r for r in delay_for_paper_bandwidth()}
    solved = [r for r in rows.values() if np.isfinite(r["factor"])]
    assert solved
    for r in solved:
        names = r["name"].split(", ")
        t1 = SeaParams()
        sea = t1.with_(T_d=r["T_d"], **{n: getattr(t1, n) * r["factor"] for n in names})
        G1 = design_two_dof(sea, pade_order=3).G1
        wb = bandwidth(G1)
        assert wb / (2 * np.pi) == pytest.approx(17.0, rel=1e-6)
        assert phase_deg(G1, wb) == pytest.approx(-130.0, abs=0.5)  # Pade within 1 deg
