"""Identification of the plant from a record (sea_fmu.ident, sea-fmu identify).

References: the true parameters of the plant that made the record (a SeaPlant FMU run
by ``sea-fmu run`` with parameters that are not Table 1, or the core SeaPlantModel in
closed loop with the core SeaControllerModel for the 30 seeded runs, which are too many
for FMU runs in the suite's budget); the sampled model against the core plant's RK4.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import waits
import yaml

from sea_fmu.cli.app import app
from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.core.model import plant_polynomials
from sea_fmu.core.params import MechanismParams, SeaParams, load_param_file
from sea_fmu.core.plant import SeaPlantModel
from sea_fmu.core.sources import Chirp
from sea_fmu.core.synthesis import design_two_dof
from sea_fmu.ident import IdentificationError, identify, write_param_file
from sea_fmu.ident.data import MIN_SAMPLES, min_duration
from sea_fmu.ident.model import coefficients, from_coefficients, simulate

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
NOM = SeaParams()
#: A rig that is not Table 1 (the report's virtual rig, with K_iv changed too).
RIG = NOM.with_(J_A=NOM.J_A * 1.3, b_f=NOM.b_f * 0.6, K_pv=NOM.K_pv * 1.15,
                K_iv=NOM.K_iv * 0.8, T_d=1.5e-3)
FREE4 = ("J_A", "b_f", "K_pv", "K_iv")
H = 1e-3
#: The excitation of scenarios/identify_chirp.yaml.
CHIRP = yaml.safe_load((ROOT / "scenarios/identify_chirp.yaml").read_text())
T = np.arange(round(CHIRP["time"]["stop"] / H) + 1) * H
_C = CHIRP["sources"]["controller.tau_ref"]
REF = Chirp(_C["amplitude"], _C["f0"], _C["f1"], _C["duration"], _C["method"],
            start=_C["start"]).values(T)


def closed_loop(true: SeaParams, noise: float, seed: int) -> dict[str, np.ndarray]:
    """The identify_chirp loop with core models: nominal 2-DOF controller, plant ``true``."""
    plant = SeaPlantModel(true, load_mode=0, noise_variance=noise, seed=seed)
    ctrl = SeaControllerModel(ControllerConfig())
    cols = {k: np.empty(T.size) for k in ("plant.omega_d", "plant.tau_L_meas", "plant.phi_A",
                                          "plant.omega_A", "plant.tau_L")}
    for n, t in enumerate(T):
        meas = plant.tau_L_meas
        cols["plant.tau_L_meas"][n] = meas
        cols["plant.phi_A"][n] = plant.phi_A
        cols["plant.omega_A"][n] = plant.omega_A
        cols["plant.tau_L"][n] = plant.tau_L
        u = ctrl.step(REF[n], 0.0, meas, plant.phi_L)
        cols["plant.omega_d"][n] = u
        plant.step(t, H, u)
    return {"time": T, "controller.tau_ref": REF, **cols}


def rel(ident, true: SeaParams, names=FREE4) -> dict[str, float]:
    return {n: ident.parameters[n] / getattr(true, n) - 1 for n in names}


# ------------------------------------------------------------------ the model
@pytest.mark.parametrize("T_d", [0.0, 0.4e-3, 1.0e-3, 2.7e-3])
def test_sampled_model_is_the_core_plant(T_d):
    """The exact ZOH model with the fractional delay reproduces SeaPlantModel's RK4."""
    sea = RIG.with_(T_d=T_d)
    u = np.repeat(np.random.default_rng(3).uniform(-5, 5, 300), 10)
    plant = SeaPlantModel(sea, load_mode=0)
    ref = {"tau_L": [], "phi_A": [], "omega_A": []}
    for n, un in enumerate(u):
        for k in ref:
            ref[k].append(getattr(plant, k))
        plant.step(n * H, H, un)
    sim = simulate(sea.as_dict(), T_d, u, H)
    for k, v in ref.items():
        v = np.array(v)
        assert np.max(np.abs(sim[k] - v)) <= 1e-8 * np.max(np.abs(v)), k


def test_coefficients_round_trip_with_K_s():
    c = coefficients(RIG.as_dict())
    back = from_coefficients(c, RIG.K_s)
    for n in ("J_A", "b_f", "K_pv", "K_iv"):
        assert back[n] == pytest.approx(getattr(RIG, n), rel=1e-12)
    num, den = plant_polynomials(RIG).num, plant_polynomials(RIG).den
    assert [c["b1"], c["b0"]] == pytest.approx(list(num / den[0]), rel=1e-12)
    assert [c["a2"], c["a1"]] == pytest.approx(list(den[1:3] / den[0]), rel=1e-12)


# ------------------------------------------------------------------ FMU records
@pytest.fixture(scope="module")
def fmu_records(cli, tmp_path_factory):
    """``sea-fmu run`` of identify_chirp.yaml with the SeaPlant FMU set to RIG."""
    tmp = tmp_path_factory.mktemp("ident")
    doc = yaml.safe_load((ROOT / "scenarios/identify_chirp.yaml").read_text())
    doc["instances"]["plant"]["parameters"].update(
        {n: getattr(RIG, n) for n in (*FREE4, "T_d")})
    path = tmp / "rig_chirp.yaml"
    path.write_text(yaml.safe_dump(doc))
    r = cli.invoke(app, ["run", str(path), "--no-plots", "--out", str(tmp / "res")])
    assert r.exit_code == 0, r.output
    return {"noisy": tmp / "res/noisy.csv", "clean": tmp / "res/clean.csv",
            "scenario": path, "tmp": tmp}


@pytest.mark.parametrize("outputs", [None, ("tau_L",), ("phi_A",), ("omega_A",)],
                         ids=["default", "tau_L", "phi_A", "omega_A"])
def test_noise_free_fmu_record_gives_the_rig_within_half_a_percent(fmu_records, outputs):
    ident = identify(fmu_records["clean"], scenario=fmu_records["scenario"], outputs=outputs)
    assert ident.fixed == {"K_s": NOM.K_s}
    for n, e in rel(ident, RIG).items():
        assert abs(e) < 0.005, (n, e)
    assert ident.parameters["T_d"] == pytest.approx(RIG.T_d, rel=0.005)
    assert not ident.undetermined


def test_noisy_fmu_record_within_the_intervals_and_the_issue_targets(fmu_records):
    """Fig. 9 noise on tau_L_meas: truth inside each 95 % interval; 3 % and 0.25 ms."""
    ident = identify(fmu_records["noisy"], scenario=fmu_records["scenario"])
    assert ident.fit["outputs"]["tau_L"]["sigma"] == pytest.approx(0.1, rel=0.05)
    for n in (*FREE4, "T_d"):
        lo, hi = ident.intervals[n]
        assert lo <= getattr(RIG, n) <= hi, (n, lo, hi)
    for n, e in rel(ident, RIG).items():
        assert abs(e) < 0.03, (n, e)
    assert abs(ident.parameters["T_d"] - RIG.T_d) < 0.25e-3


def test_torque_alone_with_the_fig9_noise_is_reported_undetermined(fmu_records):
    """The same 10 s chirp, the noisy torque only: said, not hidden."""
    ident = identify(fmu_records["noisy"], scenario=fmu_records["scenario"],
                     outputs=("tau_L_meas",))
    assert set(ident.undetermined) >= {"J_A", "b_f"}
    assert "Not determined by these data" in ident.identifiable


@pytest.mark.parametrize("seed", range(6))
def test_done_when_random_rig_within_3_percent_and_a_quarter_ms(seed):
    """The target: errors within +-40 % on J_A, b_f, K_pv, K_iv, delay 0-3 ms, the
    10 s chirp with the Fig. 9 noise, K_s fixed at its datasheet value."""
    rng = np.random.default_rng(1000 + seed)
    e = rng.uniform(-0.4, 0.4, 4)
    true = NOM.with_(**{n: getattr(NOM, n) * (1 + x) for n, x in zip(FREE4, e, strict=True)},
                     T_d=rng.uniform(0.0, 3e-3))
    ident = identify(closed_loop(true, 0.01, seed))
    for n, err in rel(ident, true).items():
        assert abs(err) < 0.03, (n, err)
    assert abs(ident.parameters["T_d"] - true.T_d) < 0.25e-3


#: A 500-CPT quadrature encoder behind the 14:1 gear (paper Section II), at the winch [rad].
ENCODER_STEP = 2 * np.pi / (500 * 4 * NOM.gear_ratio)


@pytest.mark.parametrize("seed", range(3))
def test_a_quantised_winch_angle_still_meets_the_targets(seed):
    """The model's phi_A is exact; a real one is counted by the motor encoder."""
    rng = np.random.default_rng(2000 + seed)
    e = rng.uniform(-0.4, 0.4, 4)
    true = NOM.with_(**{n: getattr(NOM, n) * (1 + x) for n, x in zip(FREE4, e, strict=True)},
                     T_d=rng.uniform(0.0, 3e-3))
    d = closed_loop(true, 0.01, seed)
    d["plant.phi_A"] = np.round(d["plant.phi_A"] / ENCODER_STEP) * ENCODER_STEP
    ident = identify(d)
    for n, err in rel(ident, true).items():
        assert abs(err) < 0.005, (n, err)
        lo, hi = ident.intervals[n]
        assert lo <= getattr(true, n) <= hi, n
    assert abs(ident.parameters["T_d"] - true.T_d) < 0.01e-3


def test_intervals_cover_the_truth_in_30_seeded_runs():
    """K_s free: the torque (Fig. 9 noise) sets it, the winch angle the ratios; each 95 %
    interval must hold the truth in at least 27 of 30 runs (core models in closed loop)."""
    hits = dict.fromkeys((*FREE4, "K_s", "T_d"), 0)
    for seed in range(30):
        ident = identify(closed_loop(RIG, 0.01, 100 + seed), fixed={})
        for n in hits:
            lo, hi = ident.intervals[n]
            hits[n] += lo <= getattr(RIG, n) <= hi
    assert all(v >= 27 for v in hits.values()), hits


# ------------------------------------------------------------------ refusals
def _base() -> dict[str, np.ndarray]:
    u = np.repeat(np.random.default_rng(7).uniform(-5, 5, 200), 10)
    sim = simulate(RIG.as_dict(), RIG.T_d, u, H)
    return {"time": np.arange(u.size) * H, "plant.omega_d": u,
            "plant.tau_L_meas": sim["tau_L"], "plant.phi_A": sim["phi_A"]}


def _nan(d):
    d["plant.tau_L_meas"][500] = np.nan


def _nonuniform(d):
    d["time"][700:] += 0.5e-3


def _short(d):
    for k in d:
        d[k] = d[k][:MIN_SAMPLES - 1]


def _constant(d):
    d["plant.omega_d"][:] = 1.0


def _saturated(d):
    d["plant.omega_d"][900:905] = NOM.omega_max


def _clipped(d):
    d["plant.omega_cmd"] = np.clip(d["plant.omega_d"], -4.0, 4.0)
    d["plant.omega_cmd"] = np.concatenate([[0.0], d["plant.omega_cmd"][:-1]])


def _no_input(d):
    d["controller.omega_d"] = d.pop("plant.omega_d")


def _no_output(d):
    d.pop("plant.tau_L_meas")
    d.pop("plant.phi_A")


def _moving(d):
    d["plant.omega_A"] = np.gradient(d["plant.phi_A"], H) + 1.0


def _stops(d):
    d["plant.phi_A"] = d["plant.phi_A"] * 100.0


REFUSALS = [
    (_nan, "plant.tau_L_meas", "not finite"),
    (_nonuniform, "time", "not uniform"),
    (_short, "time", "too short"),
    (_constant, "plant.omega_d", "no excitation"),
    (_saturated, "plant.omega_d", "saturated"),
    (_clipped, "plant.omega_d", "clipped"),
    (_no_input, "plant.omega_d", "missing"),
    (_no_output, "<plant>.tau_L_meas", "missing"),
    (_stops, "plant.phi_A", "linear range"),
    (_moving, "plant.omega_A", "not start at rest"),
]


@pytest.mark.parametrize("spoil,field,words", REFUSALS, ids=[r[0].__name__[1:] for r in REFUSALS])
def test_data_that_cannot_identify_are_refused_naming_the_column(spoil, field, words):
    d = _base()
    spoil(d)
    with pytest.raises(IdentificationError) as exc:
        identify(d)
    assert exc.value.field == field
    assert words in str(exc.value)


def test_the_base_of_the_refusal_table_is_accepted():
    ident = identify(_base())
    assert abs(rel(ident, RIG)["J_A"]) < 1e-4


@pytest.mark.parametrize("outputs,fixed,field", [
    (("tau_L_meas",), {}, "K_s"),            # torque alone: four combinations
    (("phi_A",), {}, "K_s"),                 # winch angle alone: four as well
    (None, {"R_x": 1.0}, "R_x"),             # not a parameter
    (None, {"J_A": -1.0}, "J_A"),            # not positive
], ids=["torque-alone", "angle-alone", "unknown", "negative"])
def test_unidentifiable_settings_are_refused(outputs, fixed, field):
    with pytest.raises(IdentificationError) as exc:
        identify(_base(), outputs=outputs, fixed=fixed)
    assert exc.value.field == field


def test_a_scenario_that_records_every_other_step_is_refused(tmp_path):
    doc = yaml.safe_load((ROOT / "scenarios/identify_chirp.yaml").read_text())
    doc["time"]["output_interval"] = 0.002
    with pytest.raises(IdentificationError, match="record every step") as exc:
        identify(_base(), scenario=doc)
    assert exc.value.field == "time"


def test_torque_and_angle_together_separate_K_s():
    ident = identify(_base(), fixed={})
    assert ident.parameters["K_s"] == pytest.approx(RIG.K_s, rel=1e-4)
    assert "all five separate" in ident.identifiable
    alone = identify(_base(), outputs=("tau_L_meas",))
    assert "four combinations" in alone.identifiable


def test_min_duration_is_ten_servo_time_constants():
    A_poles = np.roots([NOM.J_A, NOM.b_f + NOM.K_pv, NOM.K_s + NOM.K_iv])
    assert min_duration(NOM) == pytest.approx(10 / min(-A_poles.real))


# ------------------------------------------------------------------ files and CLI
def test_params_json_in_the_agreed_format_reads_back(tmp_path):
    ident = identify(_base())
    paths = ident.write(tmp_path / "out")
    doc = json.loads((tmp_path / "out/params.json").read_text())
    assert set(doc) == {"format", "version", "parameters", "intervals", "source"}
    assert doc["format"] == "sea-fmu-params" and doc["version"] == 1
    assert set(doc["parameters"]) == {"J_A", "b_f", "K_pv", "K_iv", "K_s", "T_d"}
    assert doc["intervals"]["K_s"] == [NOM.K_s, NOM.K_s]          # fixed
    lo, hi = doc["intervals"]["J_A"]
    assert lo <= doc["parameters"]["J_A"] <= hi
    assert load_param_file(tmp_path / "out/params.json") == doc["parameters"]
    sea = ident.sea_params()                 # what a redesign takes
    assert {n: getattr(sea, n) for n in doc["parameters"]} == doc["parameters"]
    assert {p.name for p in paths} == {"params.json", "identify.json", "identify.md",
                                       "identify_time.png", "identify_frf.png"}


@pytest.mark.slow
def test_cli_prints_a_short_summary_and_the_explanation_goes_to_identify_md(fmu_records):
    """``sea-fmu identify`` in a fresh interpreter: the estimates, the fit and one line on
    what this fit identifies; the explanation of what a fixed-load record can identify
    (ident.EXPLANATION, 12 lines of a terminal) is in identify.md only."""
    import subprocess
    import sys

    from sea_fmu.ident import EXPLANATION

    out = fmu_records["tmp"] / "cli_short"
    r = subprocess.run([sys.executable, "-m", "sea_fmu.cli", "identify",
                        str(fmu_records["clean"]), "--scenario", str(fmu_records["scenario"]),
                        "--out", str(out), "--no-plots"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert EXPLANATION[:40] not in r.stdout and "Recorded together" not in r.stdout
    here = [ln for ln in r.stdout.splitlines() if ln.startswith("Fitted here:")]
    assert here == ["Fitted here: the torque, phi_A; so all five could separate; K_s held "
                    "fixed here (--free K_s estimates K_s); fixed: K_s = 0.0484."]
    assert max(len(ln) for ln in r.stdout.splitlines()) < 160  # no paragraph on one line
    assert len(r.stdout.splitlines()) <= 20
    md = (out / "identify.md").read_text()
    assert EXPLANATION in md and here[0] in md
    assert json.loads((out / "identify.json").read_text())["identifiable"].startswith(
        EXPLANATION)


def test_write_param_file_refuses_a_missing_or_non_finite_value(tmp_path):
    good = dict(RIG.as_dict())
    with pytest.raises(ValueError, match="T_d"):
        write_param_file(tmp_path / "p.json", {k: v for k, v in good.items() if k != "T_d"})
    with pytest.raises(ValueError, match="J_A"):
        write_param_file(tmp_path / "p.json", dict(good, J_A=float("nan")))
    assert not (tmp_path / "p.json").exists()


def test_cli_prints_estimates_and_writes_the_parameter_file(cli, fmu_records):
    out = fmu_records["tmp"] / "cli"
    r = cli.invoke(app, ["identify", str(fmu_records["clean"]), "--scenario",
                         str(fmu_records["scenario"]), "--out", str(out), "--no-plots"])
    assert r.exit_code == 0, r.output
    assert "J_A" in r.output and "95 % CI" in r.output and "K_s   = 0.0484" in r.output
    assert "normalised RMS error" in r.output and "FRF" in r.output
    got = load_param_file(out / "params.json")
    assert got["K_iv"] == pytest.approx(RIG.K_iv, rel=0.005)


@pytest.mark.parametrize("args,words", [
    (["--fix", "K_s"], "expected NAME=VALUE"),
    (["--fix", "K_s=soft"], "not a number"),
    (["--fix", "K_s=0.05", "--free", "K_s"], "also given to --fix"),
    (["--free", "K_s", "--output", "tau_L_meas"], "only four combinations"),
    (["--output", "phi_L"], "not an output the model predicts"),
], ids=["no-value", "not-a-number", "fixed-and-free", "torque-alone", "bad-output"])
def test_cli_bad_options_exit_2(cli, tmp_path, args, words):
    d = _base()
    path = tmp_path / "rec.csv"
    np.savetxt(path, np.column_stack(list(d.values())), delimiter=",",
               header=",".join(d), comments="")
    r = cli.invoke(app, ["identify", str(path), *args, "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert words in r.output and "Traceback" not in r.output


def test_cli_refused_record_exits_2_and_writes_nothing(cli, tmp_path):
    d = _base()
    _nan(d)
    path = tmp_path / "rec.csv"
    np.savetxt(path, np.column_stack(list(d.values())), delimiter=",",
               header=",".join(d), comments="")
    r = cli.invoke(app, ["identify", str(path), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "plant.tau_L_meas: 1 value(s) are not finite" in r.output
    assert "nothing was identified" in r.output
    assert not (tmp_path / "o").exists()
    r = cli.invoke(app, ["identify", str(tmp_path / "missing.csv")])
    assert r.exit_code == 2 and "cannot read" in r.output


# ------------------------------------------------------------------ scenario safety
def _worst_gains(f: np.ndarray):
    """Largest |omega_d/tau_ref| and |tau_L/tau_ref| at f over the +-40 % box, T_d 0-3 ms."""
    d = design_two_dof()
    s = 2j * np.pi * f
    g = np.zeros_like(f)
    gt = np.zeros_like(f)
    for k in itertools.product((0.6, 1.0, 1.4), repeat=4):
        for T_d in (0.0, 1.5e-3, 3e-3):
            sea = NOM.with_(**{n: getattr(NOM, n) * x for n, x in zip(FREE4, k, strict=True)})
            P = plant_polynomials(sea)(s) * np.exp(-s * T_d)
            S = 1 / (1 + P * d.C2(s))
            g = np.maximum(g, np.abs(d.C1(s) * S))
            gt = np.maximum(gt, np.abs(P * d.C1(s) * S))
    return g, gt


def test_excitation_amplitudes_keep_out_of_saturation_and_the_spring_stops():
    mech = MechanismParams()
    stop_torque = NOM.K_s * min(mech.spring_pretension,
                                mech.spring_travel - mech.spring_pretension) / NOM.r_winch
    f = np.linspace(0.01, _C["f1"], 2000)
    g, gt = _worst_gains(f)
    assert _C["amplitude"] * g.max() <= 0.6 * NOM.omega_max
    assert _C["amplitude"] * gt.max() <= 0.1 * stop_torque
    ms = yaml.safe_load((ROOT / "scenarios/identify_multisine.yaml").read_text())
    terms = ms["sources"]["controller.tau_ref"]["terms"]
    fk = np.array([t["frequency"] for t in terms])
    ak = np.array([t["amplitude"] for t in terms])
    gk, gtk = _worst_gains(fk)
    assert (ak * gk).sum() <= 0.5 * NOM.omega_max
    assert (ak * gtk).sum() <= 0.6 * stop_torque
    assert np.allclose(fk * 10, np.round(fk * 10))     # whole periods in 10 s


def test_the_chirp_scenario_runs_unchanged_against_the_bridge(tmp_path):
    """identify_chirp.yaml with the plant's ``fmu:`` swapped for the bridge (and the rig's
    port): a virtual rig that is RIG, with the Fig. 9 noise, is identified within the
    issue's targets from the bridged record."""
    from sea_fmu.cosim.runner import run
    from sea_fmu.hil.rig import VirtualRig

    doc = yaml.safe_load((ROOT / "scenarios/identify_chirp.yaml").read_text())
    # the rig's session starts at the bridge's HELLO, before the runner has initialised
    # the other instances, and a reply missed would hold the bridge's outputs: both waits
    # generous (tests/waits.py), the session ends at the bridge's STOP
    rig = VirtualRig(SeaPlantModel(RIG, load_mode=0, noise_variance=0.01, seed=3),
                     timeout=waits.RIG_WATCHDOG, wait=waits.RIG_FIRST_HELLO).start()
    plant = doc["instances"]["plant"]
    plant["fmu"] = "SeaPlantBridge"
    plant["parameters"].update(host="127.0.0.1", port=rig.port, timeout=waits.REPLY_TIMEOUT)
    path = tmp_path / "identify_chirp_rig.yaml"
    path.write_text(yaml.safe_dump(doc))
    run(path, out_dir=tmp_path / "res", plots=False, progress=False, variants=["noisy"])
    rig.join(waits.JOIN)
    ident = identify(tmp_path / "res/noisy.csv", scenario=path)
    assert ident.fit["outputs"]["tau_L"]["sigma"] == pytest.approx(0.1, rel=0.05)
    for n, e in rel(ident, RIG).items():
        assert abs(e) < 0.03, (n, e)
    assert abs(ident.parameters["T_d"] - RIG.T_d) < 0.25e-3
