"""The hardware loop closed end to end: excite a rig, identify it, redesign, verify.

A virtual rig that is not the model (:func:`sea_fmu.hil.rig.rig_plant`: Table 1 with
known errors and an input delay, the Fig. 9 sensor noise) is excited by the chirp of
``scenarios/identify_chirp.yaml`` through the HIL bridge (the scenario with its plant's
``fmu:`` swapped for ``SeaPlantBridge``, the rig served on a loopback UDP port), the
record is identified (:func:`sea_fmu.ident.identify`, K_s fixed at its datasheet value),
the 2-DOF controller is redesigned for the identified plant, its delay included
(:func:`sea_fmu.core.synthesis.design_two_dof`), and both designs, the nominal (Table
1) and the redesign, run on the rig:

* the closed-loop FRF ``tau_L/tau_ref`` from the same chirp (noise off: the estimate,
  not the sensor, is compared) against each design's own ``G1`` up to its bandwidth;
* Fig. 9 (``scenarios/load_fixed_sine.yaml``: sine tracking with the sensor noise);
* the impedance task at ``I_d = 1.0 K_s`` (``scenarios/impedance.yaml``, the paper's
  compensator ``C_L = G2``): the rendered stiffness against its target.

The verification runs step the rig's plant in process (:func:`run_loop`: the master's
Gauss-Seidel order, controller first, one ``Ts`` per step), which is what the bridge
does with it, without the UDP round trip. Every experiment's settings (sources, times,
noise, controller parameters) are read from the scenario files.

:func:`delay_for_paper_bandwidth` answers the gap the report names (the paper's 17 Hz
at 130 deg of lag against the model's 12.2 Hz at 85 deg): the H2 design's ``G1`` is
the delay-free ``G1`` times the delay (:class:`~sea_fmu.core.synthesis.DelayCost`), so
its bandwidth is set by the plant alone and the delay only adds lag; for each plant
parameter alone, the value that puts the bandwidth at 17 Hz, then the delay that
makes the lag there 130 deg.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu import progress as _progress
from sea_fmu.analysis.metrics.frf import frf_estimate
from sea_fmu.analysis.metrics.stiffness import rendered_stiffness
from sea_fmu.analysis.metrics.tracking import tracking
from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.core.params import DesignWeights, SeaParams
from sea_fmu.core.synthesis import (
    TorqueDesign,
    bandwidth,
    delay_cost,
    design_two_dof,
    phase_deg,
)
from sea_fmu.cosim.scenario.fmus import scenarios_dir
from sea_fmu.hil.rig import FIG9_NOISE_VARIANCE, RigPlant, VirtualRig, rig_plant

from .paper import PAPER_BANDWIDTH_HZ, PAPER_PHASE_DEG, Section, md_table
from .text import quantity

__all__ = ["Rig", "report_rig", "random_rig", "run_loop", "chirp_record", "identify_rig",
           "verify", "Verification", "close_the_loop", "LoopResult", "hardware_loop_section",
           "delay_for_paper_bandwidth", "IDENTIFIED", "REPORT_ERRORS", "REPORT_DELAY"]

#: Parameters identified (K_s is fixed at its datasheet value, Table 1).
IDENTIFIED = ("J_A", "b_f", "K_pv", "K_iv", "T_d")
#: The report's rig: relative errors on Table 1, and the input delay [s].
REPORT_ERRORS = {"J_A": +0.30, "b_f": -0.40, "K_pv": +0.15}
REPORT_DELAY = 1.5e-3
#: The Done-when rigs: relative errors up to this on J_A, b_f, K_pv, K_iv ...
RANDOM_ERROR = 0.40
#: ... and a delay up to this [s].
RANDOM_DELAY_MAX = 3e-3
#: Figures are read after this time, as the scenarios' metrics (``after: 1.0``) [s].
AFTER = 1.0
#: The FRF is compared from this frequency (a chirp from 0 Hz excites little below) [Hz].
FRF_F_MIN = 1.0


@dataclass(frozen=True)
class Rig:
    """A virtual rig: plant parameters that differ from Table 1 in known ways.

    Attributes
    ----------
    parameters : dict
        ``J_A, b_f, K_pv, K_iv, K_s, T_d`` of the rig (SI).
    label : str
        How it was chosen.
    """

    parameters: dict[str, float]
    label: str

    def sea(self) -> SeaParams:
        return SeaParams(**self.parameters)

    def plant(self, **values: Any) -> RigPlant:
        """The rig's plant, with other SeaPlant parameters (load mode, noise) as given."""
        return rig_plant({**self.parameters, **values})


def report_rig() -> Rig:
    """J_A +30 %, b_f -40 %, K_pv +15 % of Table 1 and a 1.5 ms delay (the report's)."""
    t1 = SeaParams()
    p = {n: getattr(t1, n) * (1.0 + REPORT_ERRORS.get(n, 0.0))
         for n in ("J_A", "b_f", "K_pv", "K_iv", "K_s")}
    return Rig({**p, "T_d": REPORT_DELAY}, "J_A +30 %, b_f -40 %, K_pv +15 %, 1.5 ms delay")


def random_rig(seed: int) -> Rig:
    """Errors uniform within +-40 % on J_A, b_f, K_pv, K_iv, a delay in 0..3 ms (seeded)."""
    rng = np.random.default_rng(seed)
    t1 = SeaParams()
    p = {n: getattr(t1, n) * (1.0 + rng.uniform(-RANDOM_ERROR, RANDOM_ERROR))
         for n in ("J_A", "b_f", "K_pv", "K_iv")}
    return Rig({**p, "K_s": t1.K_s, "T_d": float(rng.uniform(0.0, RANDOM_DELAY_MAX))},
               f"random rig, seed {seed}")


# ----------------------------------------------------------------------------- running
def run_loop(plant, config: ControllerConfig, n: int, h: float, *,
             tau_ref: np.ndarray | None = None, phi_L_in: np.ndarray | None = None
             ) -> dict[str, np.ndarray]:
    """The rig's plant and the controller, stepped as the master steps them.

    Gauss-Seidel with the controller first: at ``t_k`` the controller reads the plant's
    outputs at ``t_k`` and its command is held over ``[t_k, t_k + h]`` (``h = Ts``).

    Parameters
    ----------
    plant : SeaPlantModel
        The rig's plant (reset; it is stepped from ``t = 0``).
    config : ControllerConfig
        The controller (its design is made here).
    n : int
        Steps.
    h : float
        Step [s], the controller's ``Ts``.
    tau_ref, phi_L_in : numpy.ndarray, optional
        Sources on the grid ``t_k = k h`` (``n + 1`` values): the torque reference
        (torque mode) and the prescribed load angle (load mode 1).

    Returns
    -------
    dict
        Columns named as a ``sea-fmu run`` CSV (``time``, ``plant.omega_d`` the input
        held from each row's time, the plant's outputs at it, ``controller.tau_ref``,
        ``controller.tau_d``), ``n + 1`` rows.
    """
    ctrl = SeaControllerModel(config)
    zeros = np.zeros(n + 1)
    ref = zeros if tau_ref is None else np.asarray(tau_ref, float)
    motion = zeros if phi_L_in is None else np.asarray(phi_L_in, float)
    names = ("tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L", "omega_cmd")
    out = {f"plant.{k}": np.empty(n + 1) for k in names}
    u_col, d_col = np.empty(n + 1), np.empty(n + 1)
    u = 0.0
    for k in range(n + 1):
        for key in names:
            out[f"plant.{key}"][k] = getattr(plant, key)
        if k == n:
            break
        u = ctrl.step(float(ref[k]), 0.0, plant.tau_L_meas, plant.phi_L)
        u_col[k], d_col[k] = u, ctrl.tau_d
        plant.step(k * h, h, u, float(motion[k]))
    u_col[n], d_col[n] = u, ctrl.tau_d
    return {"time": np.arange(n + 1) * h, **out, "plant.omega_d": u_col,
            "controller.omega_d": u_col, "controller.tau_ref": ref[:n + 1],
            "controller.tau_d": d_col}


def _scenario(name: str, scenario_dir: Path | None):
    from sea_fmu.cosim.scenario.load import load_scenario

    return load_scenario(Path(scenario_dir or scenarios_dir()) / f"{name}.yaml")


def _grid(sc, stop: float | None = None) -> tuple[int, float, np.ndarray]:
    h = float(sc.time.step)
    stop = float(sc.time.stop if stop is None else stop)
    n = round((stop - sc.time.start) / h)
    return n, h, sc.time.start + np.arange(n + 1) * h


def _source(sc, ref: str, t: np.ndarray) -> np.ndarray:
    inst, var = ref.split(".")
    return np.asarray(sc.sources_built()[(inst, var)].values(t), float)


def _controller(sc, design_for: SeaParams | None, **extra: Any) -> ControllerConfig:
    values = dict(sc.instances["controller"].parameters)
    values.update(extra)
    if design_for is not None:
        values.update({n: getattr(design_for, n) for n in ("J_A", "b_f", "K_pv", "K_iv",
                                                            "K_s", "T_d")})
    return ControllerConfig.from_values(values)


def chirp_record(rig: Rig, *, bridge: bool, scenario_dir: Path | None = None,
                 seed: int = 1) -> dict[str, np.ndarray]:
    """The identification chirp (``identify_chirp.yaml``) on the rig, with the Fig. 9 noise.

    ``bridge=True`` runs the scenario through :func:`sea_fmu.cosim.runner.run` with the
    plant swapped for ``SeaPlantBridge`` and the rig served by a
    :class:`~sea_fmu.hil.rig.VirtualRig` on a loopback port; ``bridge=False`` steps the
    rig's plant in process (:func:`run_loop`), the same experiment without UDP.
    """
    sc = _scenario("identify_chirp", scenario_dir)
    noise = {"noise_variance": FIG9_NOISE_VARIANCE, "seed": seed}
    if not bridge:
        n, h, t = _grid(sc)
        return run_loop(rig.plant(load_mode=0, **noise).plant, _controller(sc, None), n, h,
                        tau_ref=_source(sc, "controller.tau_ref", t))
    return _bridge_chirp(rig, sc, noise)


def _bridge_chirp(rig: Rig, sc, noise: dict) -> dict[str, np.ndarray]:
    import yaml

    from sea_fmu.cosim.runner import run
    from sea_fmu.cosim.scenario.load import read_scenario_data

    doc = read_scenario_data(sc.file)  # the checked scenario, read within the same limits
    built = rig.plant(load_mode=0, **noise)
    # The session starts at the bridge's HELLO, before the runner has initialised the
    # other instances, and a missed reply would hold the bridge's outputs (the record
    # would no longer be the plant's): on a busy machine both waits must be long, so the
    # watchdog is 300 s and a reply is awaited 10 s; the session ends at the STOP.
    server = VirtualRig(built.plant, timeout=300.0, wait=300.0).start()
    try:
        plant = doc["instances"]["plant"]
        plant["fmu"] = "SeaPlantBridge"
        plant["parameters"] = {"host": "127.0.0.1", "port": server.port, "timeout": 10.0}
        doc["variants"] = {"rig": {}}
        with tempfile.TemporaryDirectory(prefix="sea-fmu-hwloop-") as tmp:
            path = Path(tmp) / "identify_chirp_rig.yaml"
            path.write_text(yaml.safe_dump(doc))
            res = run(path, plots=False, progress=False, write=False)
        data = res.variants["rig"].data
    finally:
        with contextlib.suppress(Exception):
            server.join(timeout=60.0)
        server.close()
    return {name: np.asarray(data[name]) for name in data.dtype.names}


def identify_rig(record: Mapping[str, np.ndarray], scenario_dir: Path | None = None):
    """:func:`sea_fmu.ident.identify` on a chirp record, K_s fixed at Table 1 (datasheet)."""
    from sea_fmu.ident import identify

    path = Path(scenario_dir or scenarios_dir()) / "identify_chirp.yaml"
    return identify(dict(record), scenario=path, fixed={"K_s": SeaParams().K_s})


# ----------------------------------------------------------------------------- verifying
@dataclass
class Verification:
    """One design run on the rig.

    Attributes
    ----------
    label : str
        ``nominal`` or ``redesign``.
    design : TorqueDesign
        The design (its ``G1`` is what the FRF is held against).
    bandwidth_hz : float
        -3 dB bandwidth of the design's ``G1`` [Hz].
    frf_max_db, frf_rms_db : float
        Largest and RMS ``|20 log10 |H/G1||`` from :data:`FRF_F_MIN` to the bandwidth [dB].
    frf_max_deg : float
        Largest phase difference there [deg].
    tracking_rms, tracking_relative : float
        Fig. 9 tracking error RMS [N.m] and over the reference RMS [1].
    stiffness, stiffness_target, stiffness_error : float
        Rendered stiffness at 1.0 K_s [N.m/rad], its target, the relative error [1].
    curves : dict
        ``f``, ``H`` and ``G1`` of the FRF comparison (for the plot).
    """

    label: str
    design: TorqueDesign
    bandwidth_hz: float
    frf_max_db: float
    frf_rms_db: float
    frf_max_deg: float
    tracking_rms: float
    tracking_relative: float
    stiffness: float
    stiffness_target: float
    stiffness_error: float
    curves: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def numbers(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in (
            "bandwidth_hz", "frf_max_db", "frf_rms_db", "frf_max_deg", "tracking_rms",
            "tracking_relative", "stiffness", "stiffness_target", "stiffness_error")}


def verify(rig: Rig, label: str, design_for: SeaParams | None, *,
           scenario_dir: Path | None = None, quick: bool = False, seed: int = 1
           ) -> Verification:
    """Run a design (for ``design_for``; ``None``: Table 1) on the rig: FRF, Fig. 9, 1.0 K_s."""
    frf = _frf(rig, design_for, scenario_dir)
    track = _fig9(rig, design_for, scenario_dir, quick, seed)
    stiff, target = _stiffness(rig, design_for, scenario_dir, quick)
    d = frf.pop("design")
    return Verification(label, d, frf.pop("bandwidth_hz"), frf.pop("max_db"),
                        frf.pop("rms_db"), frf.pop("max_deg"), track.rms_error,
                        track.relative_rms, stiff, target, stiff / target - 1.0, frf)


def _frf(rig: Rig, design_for, scenario_dir) -> dict[str, Any]:
    sc = _scenario("identify_chirp", scenario_dir)
    n, h, t = _grid(sc)
    cfg = _controller(sc, design_for)
    d = design_two_dof(cfg.sea, cfg.weights, cfg.pade_order)
    rec = run_loop(rig.plant(load_mode=0).plant, cfg, n, h,
                   tau_ref=_source(sc, "controller.tau_ref", t))
    fb = bandwidth(d.G1) / (2 * np.pi)
    est = frf_estimate(rec["time"], rec["controller.tau_ref"], rec["plant.tau_L"],
                       FRF_F_MIN, fb)
    G1 = d.G1(2j * np.pi * est.f)
    ratio = est.H / G1
    db = 20 * np.log10(np.abs(ratio))
    deg = np.degrees(np.angle(ratio))
    return {"design": d, "bandwidth_hz": fb, "max_db": float(np.max(np.abs(db))),
            "rms_db": float(np.sqrt(np.mean(db ** 2))), "max_deg": float(np.max(np.abs(deg))),
            "f": est.f, "H": est.H, "G1": G1}


def _fig9(rig: Rig, design_for, scenario_dir, quick: bool, seed: int):
    sc = _scenario("load_fixed_sine", scenario_dir)
    n, h, t = _grid(sc, 2.5 if quick else None)
    plant_values = dict(sc.instances["plant"].parameters)
    noise = {"noise_variance": plant_values.get("noise_variance", FIG9_NOISE_VARIANCE),
             "seed": seed}
    rec = run_loop(rig.plant(load_mode=0, **noise).plant, _controller(sc, design_for,
                                                                       structure=0),
                   n, h, tau_ref=_source(sc, "controller.tau_ref", t))
    w = rec["time"] >= AFTER
    return tracking(rec["controller.tau_ref"][w], rec["plant.tau_L"][w])


def _stiffness(rig: Rig, design_for, scenario_dir, quick: bool) -> tuple[float, float]:
    sc = _scenario("impedance", scenario_dir)
    n, h, t = _grid(sc, 2.0 if quick else None)
    target = SeaParams().K_s  # I_d = 1.0 K_s (the spring's datasheet value)
    cfg = _controller(sc, design_for, I_d=target, compensator=True, compensator_kind=0)
    rec = run_loop(rig.plant(load_mode=1).plant, cfg, n, h,
                   phi_L_in=_source(sc, "plant.phi_L_in", t))
    w = rec["time"] >= AFTER
    return rendered_stiffness(rec["plant.phi_L"][w], rec["plant.tau_L"][w]).K, target


# ----------------------------------------------------------------------------- the loop
@dataclass
class LoopResult:
    """Everything :func:`close_the_loop` did.

    Attributes
    ----------
    rig : Rig
    identification : sea_fmu.ident.Identification
    identified : SeaParams
        The plant the redesign is for (the estimates, K_s fixed).
    nominal, redesign : Verification
    via : str
        How the chirp reached the rig (``bridge`` or ``in process``).
    Ts : float
        The controller's sample time [s].
    """

    rig: Rig
    identification: Any
    identified: SeaParams
    nominal: Verification
    redesign: Verification
    via: str
    Ts: float

    def errors(self) -> dict[str, float]:
        """Estimate minus truth: relative for J_A, b_f, K_pv, K_iv; in seconds for T_d."""
        est, true = self.identification.parameters, self.rig.parameters
        return {n: (est[n] - true[n]) if n == "T_d" else est[n] / true[n] - 1.0
                for n in IDENTIFIED}


def close_the_loop(rig: Rig, *, bridge: bool = True, scenario_dir: Path | None = None,
                   quick: bool = False, seed: int = 1) -> LoopResult:
    """Excite, identify, redesign and verify (see the module notes)."""
    with _progress.phase("chirp on the rig" + (" through the bridge" if bridge else "")):
        record = chirp_record(rig, bridge=bridge, scenario_dir=scenario_dir, seed=seed)
    with _progress.phase("identify"):
        ident = identify_rig(record, scenario_dir)
    identified = SeaParams(**{n: ident.parameters[n] for n in (*IDENTIFIED, "K_s")})
    with _progress.phase("verify the nominal design"):
        nominal = verify(rig, "nominal", None, scenario_dir=scenario_dir, quick=quick,
                         seed=seed)
    with _progress.phase("verify the redesign"):
        redesign = verify(rig, "redesign", identified, scenario_dir=scenario_dir,
                          quick=quick, seed=seed)
    Ts = _controller(_scenario("identify_chirp", scenario_dir), None).Ts
    return LoopResult(rig, ident, identified, nominal, redesign,
                      "bridge" if bridge else "in process", Ts)


# ----------------------------------------------------------------------------- 17 Hz
def delay_for_paper_bandwidth(f_target: float = PAPER_BANDWIDTH_HZ,
                              phase_target: float = PAPER_PHASE_DEG,
                              weights: DesignWeights = DesignWeights()) -> list[dict]:
    """For each plant parameter alone (and the two servo gains together), the value giving
    ``f_target`` and the delay for the lag.

    The 2-DOF ``G1`` for a delayed plant is the delay-free ``G1`` times the delay, so
    the -3 dB bandwidth depends on the plant only: one parameter is solved for it
    (bisection over 1/20 to 20 times Table 1), then ``T_d`` from the phase,
    ``phase(G1_0(j w_b)) - w_b T_d = phase_target``.

    Returns
    -------
    list of dict
        ``name``, ``value`` (text), ``factor`` (of Table 1), ``T_d`` [s] (``nan`` if the
        delay-free lag already exceeds the target) and ``phase_no_delay_deg``; a
        parameter that cannot reach the bandwidth has ``value = "n/a"``.
    """
    from scipy.optimize import brentq

    t1 = SeaParams()
    out = []
    for name in ("J_A", "b_f", "K_pv", "K_iv", "K_s", "K_pv, K_iv"):
        names = name.split(", ")

        def scaled(factor: float, names=names) -> SeaParams:
            return t1.with_(**{n: getattr(t1, n) * factor for n in names})

        def gap(log_factor: float, scaled=scaled) -> float:
            sea = scaled(math.exp(log_factor))
            return bandwidth(design_two_dof(sea, weights).G1) / (2 * np.pi) - f_target

        lo, hi = math.log(1 / 20), math.log(20)
        row = {"name": name, "value": "n/a", "factor": math.nan, "T_d": math.nan,
               "phase_no_delay_deg": math.nan}
        with contextlib.suppress(ValueError, ArithmeticError):
            root = brentq(gap, lo, hi, xtol=1e-12) if gap(lo) * gap(hi) < 0 else None
            if root is not None:
                factor = math.exp(root)
                sea = scaled(factor)
                G1 = design_two_dof(sea, weights).G1
                wb = bandwidth(G1)
                ph0 = phase_deg(G1, wb)
                T_d = math.radians(ph0 - phase_target) / wb
                row.update(value=", ".join(f"{getattr(sea, n):.5g}" for n in names),
                           factor=factor,
                           T_d=T_d if T_d >= 0 else math.nan, phase_no_delay_deg=ph0)
        out.append(row)
    return out


# ----------------------------------------------------------------------------- report
def hardware_loop_section(out: Path, scenario_dir: Path | None = None, quick: bool = False,
                          progress: bool = False, fmt: str = "png") -> Section:
    """The report section: the report's rig through the bridge, identified, redesigned."""
    rig = report_rig()
    res = close_the_loop(rig, bridge=True, scenario_dir=scenario_dir, quick=quick)
    ident, errs = res.identification, res.errors()
    sec = Section("Closing the hardware loop: identify a rig, redesign, verify")
    sec.text += [
        f"A virtual rig that is not the model ({rig.label}; the Fig. 9 sensor noise, "
        f"variance {FIG9_NOISE_VARIANCE:g} N.m^2) runs the identification chirp of "
        "`scenarios/identify_chirp.yaml` through the HIL bridge (`SeaPlantBridge`, the rig "
        "on a loopback UDP port). `sea_fmu.ident.identify` estimates the plant from the "
        "record, K_s fixed at its datasheet value; the 2-DOF controller is redesigned for "
        "the estimates, delay included (Pade order "
        f"{res.redesign.design.pade_order}); both designs then run on the rig (in "
        "process, the rig's own plant).", ""]
    rows = [[n, rig.parameters[n], ident.parameters[n],
             f"[{ident.intervals[n][0]:.5g}, {ident.intervals[n][1]:.5g}]",
             quantity(errs[n], "s" if n == "T_d" else "%", signed=True)]
            for n in IDENTIFIED]
    sec.text += md_table(["parameter", "rig (truth)", "estimate", "95 % interval",
                          "error"], rows) + [
        "", "The fit uses the torque sensor and the winch angle phi_A; in the model the "
        "winch angle carries no noise (the Fig. 9 noise is on tau_L_meas only), which is "
        "why the estimates are this close (docs/identification.md).", ""]
    sec.text += _verification_text(res) + [""] + _cost_text(res) + [""] + _paper_text()
    _plot(res, out / f"hardware_loop.{fmt}", fmt)
    sec.figures.append((f"hardware_loop.{fmt}", "Closed-loop FRF on the rig against each "
                        "design's G1: nominal (Table 1) and redesigned for the estimates"))
    sec.numbers = {"rig": rig.parameters, "estimates": dict(ident.parameters),
                   "intervals": {k: list(v) for k, v in ident.intervals.items()},
                   "errors": errs, "nominal": res.nominal.numbers(),
                   "redesign": res.redesign.numbers(), "via": res.via,
                   "paper_bandwidth": delay_for_paper_bandwidth()}
    return sec


def _verification_text(res: LoopResult) -> list[str]:
    rows = []
    for v in (res.nominal, res.redesign):
        rows.append([v.label, v.bandwidth_hz, v.frf_max_db, v.frf_rms_db, v.frf_max_deg,
                     v.tracking_rms, f"{100 * v.tracking_relative:.2f} %", v.stiffness,
                     f"{100 * v.stiffness_error:+.2f} %"])
    n, r = res.nominal, res.redesign
    return md_table(["design", "G1 bandwidth [Hz]", "FRF vs G1 max [dB]", "RMS [dB]",
                     "max phase [deg]", "Fig. 9 tracking RMS [N.m]", "relative",
                     "stiffness at 1.0 K_s [N.m/rad]", "error"], rows) + [
        "",
        f"FRF: ETFE of tau_L/tau_ref from the chirp (noise off), {FRF_F_MIN:g} Hz to each "
        f"design's bandwidth. The redesign's closed loop stays within {r.frf_max_db:.3g} dB "
        f"of its own G1 (phase within {r.frf_max_deg:.2g} deg; the command's hold delays "
        f"by half a sample, {180 * r.bandwidth_hz * res.Ts:.2g} deg at the bandwidth); "
        f"the nominal design misses its G1 by up to {n.frf_max_db:.3g} dB "
        f"({n.frf_max_deg:.3g} deg): the rig is not the plant it was designed for. "
        f"Rendered stiffness at I_d = 1.0 K_s (paper compensator): "
        f"{100 * n.stiffness_error:+.2f} % nominal, {100 * r.stiffness_error:+.2f} % "
        f"redesigned. Fig. 9 tracking: {100 * n.tracking_relative:.1f} % nominal, "
        f"{100 * r.tracking_relative:.1f} % redesigned (relative RMS error at 2 Hz): the "
        "redesign makes the loop the one its G1 predicts, not a faster one; G1 depends "
        "on the plant (bandwidth "
        f"{r.bandwidth_hz:.4g} Hz for the rig against {n.bandwidth_hz:.4g} Hz for Table 1) "
        "and the delay adds lag."]


def _cost_text(res: LoopResult) -> list[str]:
    cost = delay_cost(res.identified)
    return ["What the delay costs the redesign (`sea_fmu.core.synthesis.delay_cost`): "
            + "; ".join(cost.describe()) + ". The H2 design's G1 for the delayed plant is "
            "the delay-free G1 times the delay's approximant, so the delay costs phase, "
            "not bandwidth."]


def _paper_text() -> list[str]:
    rows = delay_for_paper_bandwidth()
    table = md_table(["parameter changed", "value", "x Table 1", "phase at 17 Hz "
                      "without the delay [deg]", "delay for -130 deg [ms]"],
                     [[r["name"], r["value"], r["factor"], r["phase_no_delay_deg"],
                       r["T_d"] * 1e3] for r in rows])
    return [f"Which plant and delay give the paper's {PAPER_BANDWIDTH_HZ:g} Hz at "
            f"{-PAPER_PHASE_DEG:g} deg of lag for rho = {DesignWeights().rho:g}? The "
            "bandwidth of the H2 design depends on the plant only; each parameter alone (and "
            "the servo's two gains by one factor) solved for it (n/a: no value within 1/20 "
            "to 20 times Table 1 gives it), then "
            "the delay that makes the lag there 130 deg (computed, nothing tuned):", "",
            *table]


def _plot(res: LoopResult, path: Path, fmt: str = "png") -> None:
    from sea_fmu.plots import style

    fig, (ax1, ax2) = style.subplots(2, 1, figsize=(7, 6), sharex=True)
    for v, color in ((res.nominal, "tab:red"), (res.redesign, "tab:blue")):
        f, H, G1 = v.curves["f"], v.curves["H"], v.curves["G1"]
        ax1.semilogx(f, 20 * np.log10(np.abs(H)), color=color, lw=1, label=f"{v.label}: rig")
        ax1.semilogx(f, 20 * np.log10(np.abs(G1)), color=color, ls="--", label=f"{v.label}: G1")
        ax2.semilogx(f, np.degrees(np.unwrap(np.angle(H))), color=color, lw=1)
        ax2.semilogx(f, np.degrees(np.unwrap(np.angle(G1))), color=color, ls="--")
    ax1.set_ylabel("|tau_L/tau_ref| [dB]")
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("frequency [Hz]")
    ax1.legend(fontsize=8)
    ax1.grid(True, which="both", alpha=0.3)
    ax2.grid(True, which="both", alpha=0.3)
    style.save(fig, path, fmt)
