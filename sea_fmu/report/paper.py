"""``sea-fmu report``: the paper's evidence regenerated from the model, and more.

Every number in the report is computed by the run that writes it: the theory by
:mod:`sea_fmu.core.synthesis`, :mod:`sea_fmu.analysis.loop` and :mod:`sea_fmu.core.impedance`,
the co-simulation figures by running the scenario files through
:func:`sea_fmu.cosim.runner.run`. The report is Markdown with PNG figures beside it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu import progress as _progress
from sea_fmu.analysis.loop import bandwidth, frequency_response, margins, noise_gains, trade_off
from sea_fmu.core.impedance import (
    CompensatorKind,
    compensator,
    largest_passive_stiffness,
    passivity,
    rendered_impedance,
)
from sea_fmu.core.params import SeaParams
from sea_fmu.core.synthesis import TorqueDesign, design_pi, design_two_dof
from sea_fmu.cosim.jsonsafe import jsonable
from sea_fmu.cosim.scenario.fmus import scenarios_dir
from sea_fmu.report.text import contents_lines, header_lines, quantity

#: The paper's printed 2-DOF controller (Section IV-A), for comparison only.
PAPER_C1 = {"num": [6.90e-4, 0.0517, 1.40, 0.0651], "den": [3.45e-7, 5.07e-5, 0.00346, 0.0651]}
PAPER_C2 = {"num": [3.22e-5, 0.00241, 0.0651], "den": [3.45e-7, 5.07e-5, 0.00346, 0.0651]}
#: The paper's hardware estimate of the closed-loop bandwidth (Section IV-B), for comparison.
PAPER_BANDWIDTH_HZ, PAPER_PHASE_DEG = 17.0, -130.0
#: Virtual stiffness ratios of Figs. 8 and 11.
RATIOS = (0.2, 0.6, 1.0, 1.4)


@dataclass
class Section:
    """One report section: Markdown text, figures and the numbers behind them."""

    title: str
    text: list[str] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)  # (file, caption)
    numbers: dict[str, Any] = field(default_factory=dict)

    def markdown(self) -> str:
        out = [f"## {self.title}", ""]
        out += self.text
        for name, caption in self.figures:
            out += ["", f"![{caption}]({name})", "", f"*{caption}*"]
        return "\n".join(out) + "\n"


def md_table(header: list[str], rows: list[list[Any]]) -> list[str]:
    """A Markdown table; floats printed with 4 significant digits."""
    def cell(v):
        if isinstance(v, float | np.floating):
            return "n/a" if not np.isfinite(v) else f"{v:.4g}"
        return str(v)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return lines


def design_section(two: TorqueDesign) -> Section:
    """C1 and C2 beside the paper's printed coefficients."""
    sec = Section("The 2-DOF design beside the paper")
    rows, worst = [], 0.0
    for name, ours, paper in (("C1", two.C1, PAPER_C1), ("C2", two.C2, PAPER_C2)):
        for part in ("num", "den"):
            mine = getattr(ours, part)
            for i, (a, b) in enumerate(zip(mine, paper[part], strict=True)):
                rel = (a - b) / b
                worst = max(worst, abs(rel))
                rows.append([f"{name} {part} s^{len(mine) - 1 - i}", float(a), b,
                             f"{100 * rel:+.2f} %"])
    sec.text += [
        "Synthesised from Table 1 with rho = 0.0005, lam = k = 1 (steps 1-5 of Section III-A). "
        "The paper prints 3 significant digits; the differences below are its rounding and "
        "the Table-1 plant (the paper's printed P(s) has 74.88 and 2021 where Table 1 gives "
        f"{two.plant.den[1] / two.plant.den[0]:.2f} and "
        f"{two.plant.den[2] / two.plant.den[0]:.1f}).",
        "",
        *md_table(["coefficient", "sea-fmu", "paper", "difference"], rows),
        "",
        f"Largest relative difference: {100 * worst:.2f} %.",
    ]
    sec.numbers["max_coefficient_difference"] = worst
    return sec


def passivity_section(two: TorqueDesign, out: Path, cutoff_hz: float, fmt: str = "png"
                      ) -> Section:
    """Where the rendered impedance stops being passive, per I_d and compensator."""
    Ks = two.sea.K_s
    sec = Section("Beyond the paper: passivity of the rendered impedance")
    kinds = {
        "none": lambda I: None,
        "paper C_L = G2": lambda I: compensator(two, CompensatorKind.PAPER),
        f"inverse, {cutoff_hz:g} Hz": lambda I: compensator(two, CompensatorKind.INVERSE, I,
                                                            cutoff_hz),
    }
    rows, numbers = [], {}
    for ratio in RATIOS:
        row: list[Any] = [f"{ratio:g} K_s"]
        for label, make in kinds.items():
            p = passivity(two, ratio * Ks, make(ratio * Ks))
            row.append("passive" if p.passive else
                       f"active {p.band[0] / (2 * np.pi):.3g}-{p.band[1] / (2 * np.pi):.3g} Hz, "
                       f"B_min {quantity(p.min_damping, 'N.m.s/rad', 3)}")
            numbers[f"{label}@{ratio}"] = {"passive": p.passive, "min_damping": p.min_damping,
                                           "band_hz": [b / (2 * np.pi) for b in p.band]}
        rows.append(row)
    largest = {label: largest_passive_stiffness(two, make, 3 * Ks, n=121) / Ks
               for label, make in kinds.items()}
    sec.numbers.update(passivity=numbers, largest_passive_ratio=largest)
    sec.text += [
        "The human drives the port tau_h/omega_L = Z(s)/s with Z = -tau_L/phi_L. It is passive "
        "iff Im Z(jw) >= 0 at every frequency; the equivalent damping Im Z(jw)/w [N.m.s/rad] "
        "going negative marks where the actuator injects energy (grid 0.0016 Hz to 1.6 kHz).",
        "",
        *md_table(["I_d", *kinds], rows),
        "",
        "Largest passive I_d (grid of 121 points over 0..3 K_s): " + ", ".join(
            f"{k}: {'none' if not np.isfinite(v) else f'{v:.3g} K_s'}" for k, v in largest.items())
        + ". The literature bound for an SEA rendering a pure stiffness is I_d <= K_s.",
    ]
    from sea_fmu.plots.report import passivity as draw_passivity

    w = np.logspace(-2, 4, 1500)
    draw_passivity([(label, [(f"I_d = {ratio:g} K_s", w / (2 * np.pi),
                              rendered_impedance(two, ratio * Ks, make(ratio * Ks))(1j * w).imag
                              / w) for ratio in RATIOS])
                    for label, make in kinds.items()], out / f"passivity.{fmt}", fmt)
    sec.figures.append((f"passivity.{fmt}", "Equivalent damping of the port: negative = active"))
    return sec


def tradeoff_section(sea: SeaParams, out: Path, Ts: float, fmt: str = "png") -> Section:
    """The rho / lam / k trade-off on a grid."""
    sec = Section("Beyond the paper: the rho / lam / k trade-off")
    rho = np.logspace(-4, -2, 9)
    kl = np.logspace(-1, 1, 5)  # k/lam with lam = 1
    t = trade_off(rho[:, None], 1.0, kl[None, :], sea, Ts)
    from sea_fmu.plots import style

    fig, axes = style.subplots(1, 3, figsize=(13, 3.8))
    axes[0].loglog(rho, t.bandwidth_hz[:, 0], "o-")
    axes[0].set_title("-3 dB bandwidth of G1 [Hz]")
    axes[1].loglog(rho, t.effort[:, 0], "o-")
    axes[1].set_title("peak |u/r| [rad/s per N.m]")
    for j, k in enumerate(kl):
        axes[2].loglog(rho, t.noise_command[:, j], "o-", label=f"k/lam = {k:.2g}")
    axes[2].set_title("noise -> command [rad/s per N.m]")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.set_xlabel("rho")
        ax.grid(True, which="both", alpha=0.3)
    style.save(fig, out / f"tradeoff.{fmt}", fmt)
    sec.figures.append((f"tradeoff.{fmt}",
                        "Bandwidth, control effort and noise gain over the weights"))
    rows = [[float(r), float(b), float(e), float(n0), float(n1)]
            for r, b, e, n0, n1 in zip(rho, t.bandwidth_hz[:, 2], t.effort[:, 2],
                                       t.noise_command[:, 0], t.noise_command[:, -1], strict=True)]
    sec.text += [
        "Tracking depends on rho only (G1 = b d_rho(0)/(b(0) d_rho)); k and lam shape the "
        f"feedback C2 and so the noise response (Ts = {Ts:g} s, sampled loop).",
        "",
        *md_table(["rho", "bandwidth [Hz]", "peak u/r", f"noise->u, k/lam={kl[0]:.2g}",
                   f"noise->u, k/lam={kl[-1]:.2g}"], rows),
    ]
    sec.numbers["tradeoff"] = {"rho": rho.tolist(), "k_over_lam": kl.tolist(),
                               "bandwidth_hz": t.bandwidth_hz.tolist(),
                               "effort": t.effort.tolist(),
                               "noise_command": t.noise_command.tolist()}
    return sec


def bandwidth_section(two: TorqueDesign, pi: TorqueDesign, chirp, chirp_wide, out: Path,
                      Ts: float, fmt: str = "png") -> Section:
    """Fig. 10's counterpart: G1 from theory beside the FRF estimated from the chirps."""
    sec = Section("Fig. 10: closed-loop frequency response, theory and co-simulation")
    from sea_fmu.plots import style

    f = np.logspace(-1, np.log10(60.0), 400)
    fig, (ax_m, ax_p) = style.subplots(2, 1, figsize=(8, 6), sharex=True)
    for d, label in ((two, "theory G1, 2-DOF"), (pi, "theory G1, PI")):
        H = frequency_response(d.G1, 2 * np.pi * f)
        ax_m.semilogx(f, 20 * np.log10(np.abs(H)), label=label)
        ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(H))), label=label)
    rows = []
    wb, ph = bandwidth(two.G1)
    rows.append(["theory G1 (continuous)", wb / (2 * np.pi), ph])
    numbers: dict[str, Any] = {"theory": {"bandwidth_hz": wb / (2 * np.pi),
                                          "phase_at_bandwidth_deg": ph}}
    for res, label in ((chirp, "chirp 0-5 Hz"), (chirp_wide, "chirp_wide")):
        v = next(iter(res.variants.values()))
        est = v.extras["frf"]["estimate"]
        ax_m.semilogx(est.f, est.magnitude_db, ".", ms=2, label=f"co-simulation, {label}")
        ax_p.semilogx(est.f, est.phase_deg, ".", ms=2, label=f"co-simulation, {label}")
        m = v.metrics["frf"]
        rows.append([f"co-simulation, {label} ({m['band_hz'][0]:.2g}-{m['band_hz'][1]:.3g} Hz)",
                     m.get("bandwidth_hz", float("nan")),
                     m.get("phase_at_bandwidth_deg", float("nan"))])
        numbers[label] = {k: m.get(k) for k in ("bandwidth_hz", "phase_at_bandwidth_deg",
                                                 "band_hz")}
    ax_m.axhline(-3, color="k", lw=0.6, ls=":")
    ax_m.set_ylabel("|tau_L/tau_ref| [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.set_ylim(-25, 5)
    ax_p.set_ylim(-200, 10)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize=8)
    style.save(fig, out / f"bode.{fmt}", fmt)
    sec.figures.append((f"bode.{fmt}", "G1 from theory and the FRF estimated from the chirps"))
    wide = numbers["chirp_wide"]
    b_cs, p_cs = wide.get("bandwidth_hz"), wide.get("phase_at_bandwidth_deg")
    zoh_lag = -360.0 * (b_cs or float("nan")) * Ts / 2
    G17 = two.G1(2j * np.pi * PAPER_BANDWIDTH_HZ)
    sec.numbers.update(numbers, zoh_lag_deg=zoh_lag,
                       G1_at_paper_bandwidth={"gain_db": float(20 * np.log10(abs(G17))),
                                              "phase_deg": float(np.degrees(np.angle(G17)))})
    sec.text += [
        *md_table(["source", "-3 dB bandwidth [Hz]", "phase there [deg]"], rows),
        "",
    ]
    if b_cs is not None and np.isfinite(b_cs):
        sec.text += [
            f"The co-simulated loop (Ts = {Ts * 1e3:g} ms) has its -3 dB point at {b_cs:.2f} Hz, "
            f"{100 * (b_cs / (wb / (2 * np.pi)) - 1):+.2f} % from theory; its phase there "
            f"differs by {p_cs - ph:+.1f} deg, of which the zero-order hold's half-sample delay "
            f"accounts for {zoh_lag:.1f} deg.",
            "",
            f"The paper reports {PAPER_BANDWIDTH_HZ:g} Hz with {-PAPER_PHASE_DEG:g} deg of lag, "
            f"estimated on the hardware. The model's {b_cs:.2f} Hz is "
            f"{100 * (1 - b_cs / PAPER_BANDWIDTH_HZ):.0f} % lower, with "
            f"{-p_cs:.0f} deg of lag instead of {-PAPER_PHASE_DEG:g}; at "
            f"{PAPER_BANDWIDTH_HZ:g} Hz the model's G1 is "
            f"{20 * np.log10(abs(G17)):.1f} dB at {np.degrees(np.angle(G17)):.0f} deg. "
            "G1 = (b/b(0)) (d_rho(0)/d_rho) depends on rho and the plant only, so the "
            "difference lies in the hardware (unmodelled dynamics, delays, friction), not in "
            "the design; nothing here is tuned to reproduce the paper's figure.",
        ]
    return sec


def noise_section(two: TorqueDesign, pi: TorqueDesign, res, out: Path, Ts: float,
                  fmt: str = "png") -> Section:
    """Fig. 9's counterpart: 2-DOF vs PI with white noise on the torque feedback."""
    sec = Section("Fig. 9: 2-DOF vs PI with noise on the torque feedback")
    sc = res.scenario
    variance = float(sc.instances["plant"].parameters.get("noise_variance", 0.0))
    omega_max = float(sc.instances["controller"].parameters.get("omega_max", 50.0))
    rows, numbers = [], {}
    from sea_fmu.plots import style

    fig, axes = style.subplots(2, 2, figsize=(12, 5.5), sharex=True, sharey="row")
    for col, (name, design) in enumerate((("two_dof", two), ("pi", pi))):
        v = res[name]
        m = v.metrics
        cmd = v.data["plant.omega_cmd"]
        sat = float(np.mean(np.abs(cmd) >= omega_max * (1 - 1e-9)))
        t_rec = float(v.data["time"][-1] - 1.0)  # the metrics skip the first second
        g = noise_gains(design, Ts, f_min=1.0 / max(t_rec, Ts))
        numbers[name] = {
            "tracking_rms": m["tracking"]["rms_error"], "tracking_max": m["tracking"]["max_error"],
            "torque_noise_std": m["torque_noise"]["std"],
            "command_noise_std": m["command_noise"]["std"],
            "command_noise_theory": g.command * np.sqrt(variance),
            "torque_noise_theory": g.torque * np.sqrt(variance), "saturated_fraction": sat}
        n = numbers[name]
        rows.append([name.replace("two_dof", "2-DOF").replace("pi", "PI"), n["tracking_rms"],
                     n["tracking_max"], n["torque_noise_std"], n["torque_noise_theory"],
                     n["command_noise_std"], n["command_noise_theory"], f"{100 * sat:.1f} %"])
        t = v.data["time"]
        axes[0, col].plot(t, v.data["controller.tau_ref"], label="tau_ref")
        axes[0, col].plot(t, v.data["plant.tau_L"], label="tau_L")
        axes[0, col].set_title(rows[-1][0])
        axes[0, col].set_ylabel("torque [N.m]")
        axes[0, col].legend(fontsize=8)
        axes[1, col].plot(t, v.data["controller.omega_d"], lw=0.5, color="C2")
        axes[1, col].set_ylabel("omega_d [rad/s]")
        axes[1, col].set_xlabel("time [s]")
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.3)
    style.save(fig, out / f"noise.{fmt}", fmt)
    sec.figures.append((f"noise.{fmt}", "Tracking and command of both controllers, feedback noise "
                                     f"of variance {variance:g} N.m^2"))
    sec.numbers.update(numbers)
    two_n, pi_n = numbers["two_dof"], numbers["pi"]
    sec.text += [
        f"0.033 N.m at 2 Hz, white Gaussian noise of variance {variance:g} N.m^2 on the torque "
        "feedback (plant sensor noise), load fixed. Errors after the first second. 'theory' is "
        "the noise gain of the sampled loop (sea_fmu.analysis.loop.noise_gains) times the "
        "noise std, "
        "counting the noise power above 1/(record length) as a finite detrended record does "
        "(the 2-DOF loop's slow pole near 0.007 Hz holds most of the stationary torque "
        "variance); it ignores saturation and quantisation.",
        "",
        *md_table(["controller", "tracking RMS [N.m]", "max error [N.m]", "torque noise std",
                   "theory", "command noise std [rad/s]", "theory", "time saturated"], rows),
        "",
        "Co-simulated std over theory: " + ", ".join(
            f"{k.replace('two_dof', '2-DOF').replace('pi', 'PI')} torque "
            f"{n['torque_noise_std'] / n['torque_noise_theory']:.2f}, command "
            f"{n['command_noise_std'] / n['command_noise_theory']:.2f}"
            for k, n in numbers.items()) + " (the torque residual also holds the transient of "
        "the slow pole, which the metric's mean-and-sine fit does not remove).",
        "",
        f"The PI controller passes the feedback noise to the command "
        f"{pi_n['command_noise_std'] / two_n['command_noise_std']:.0f} times more strongly "
        f"than the 2-DOF controller and saturates {100 * pi_n['saturated_fraction']:.1f} % of "
        "the time; the 2-DOF tracking error is mostly the phase lag of G1 at 2 Hz "
        f"({np.degrees(np.angle(two.G1(4j * np.pi))):.1f} deg).",
    ]
    return sec


def stiffness_section(two: TorqueDesign, res, out: Path, fmt: str = "png") -> Section:
    """Figs. 8/11's counterpart: rendered stiffness per I_d and compensator."""
    sec = Section("Figs. 8 and 11: impedance rendering")
    Ks = two.sea.K_s
    rows, numbers = [], {}
    from sea_fmu.plots import style

    groups = sorted({n.split("-")[0] for n in res.variants})
    fig, axes = style.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.8), sharey=True)
    for ax, group in zip(np.atleast_1d(axes), groups, strict=True):
        for name, v in res.variants.items():
            if not name.startswith(group + "-"):
                continue
            m = v.metrics["stiffness"]
            tt = v.metrics["torque_tracking"]
            ratio = m["target"] / Ks
            err_cs = m["K"] / m["target"] - 1
            theory = m["theory"]["K"]
            rows.append([group, f"{ratio:.1f} K_s", m["target"], theory, m["K"],
                         f"{100 * err_cs:+.1f} %", f"{100 * (m['K'] / theory - 1):+.2f} %",
                         tt["relative_rms"]])
            numbers[name] = {"target": m["target"], "theory": theory, "cosim": m["K"],
                             "r2": m["r2"], "tau_tracking_relative_rms": tt["relative_rms"]}
            e = v.extras["stiffness"]
            ax.plot(e["phi"], e["tau"], lw=0.7, label=f"I_d = {ratio:.1f} K_s")
        ax.set_title(group)
        ax.set_xlabel("phi_L [rad]")
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("tau_L [N.m]")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    style.save(fig, out / f"stiffness.{fmt}", fmt)
    sec.figures.append((f"stiffness.{fmt}", "tau_L against phi_L for a 2 Hz handle motion"))
    sec.numbers.update(numbers)
    worst = {g: max(abs(n["cosim"] / n["target"] - 1) for k, n in numbers.items()
                    if k.startswith(g + "-")) for g in groups}
    gap = max(abs(n["cosim"] / n["theory"] - 1) for n in numbers.values())
    sec.numbers.update(worst_error=worst, max_theory_gap=gap)
    sec.text += [
        "Prescribed 2 Hz handle motion (load mode 1), phi_Ld = 0. Rendered stiffness = "
        "least-squares slope of -tau_L against phi_L after the first second; theory = "
        "Re Z(jw) from eq. (8) generalised (sea_fmu.core.impedance). 'compensated' is the paper's "
        "C_L = G2, 'inverse' the compensator (G2 + I_d (1 - G1))/G1 with a 100 Hz low-pass "
        "(beyond the paper), 'uncompensated' C_L = 0.",
        "",
        *md_table(["compensator", "I_d", "target [N.m/rad]", "theory", "co-simulation",
                   "error vs target", "co-sim vs theory", "tau_L vs tau_d rel. RMS"], rows),
        "",
        "Largest stiffness error over 0.2-1.4 K_s: " + ", ".join(
            f"{g} {100 * w:.1f} %" for g, w in worst.items()) + ". Co-simulation and theory "
        f"differ by at most {100 * gap:.2f} % (discretisation at Ts, the ZOH on the prescribed "
        "motion and the 5 um encoder quantisation; neither cable goes slack at this amplitude).",
    ]
    return sec


def pulse_section(res, out: Path, fmt: str = "png") -> Section:
    """Fig. 12's counterpart: a torque pulse on the free handle held by the arm."""
    sec = Section("Fig. 12: pulse on the handle, decaying oscillation")
    from sea_fmu.plots import style

    fig, ax = style.subplots(figsize=(8, 3.5))
    rows, numbers = [], {}
    for name, v in res.variants.items():
        ax.plot(v.data["time"], v.data["plant.phi_L"], lw=0.8, label=name)
        m = v.metrics["decay"]
        numbers[name] = m
        rows.append([name, m.get("damping_ratio"), m.get("decay_ratio"), m.get("frequency_hz"),
                     m.get("note", "")])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("phi_L [rad]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    style.save(fig, out / f"pulse.{fmt}", fmt)
    sec.figures.append((f"pulse.{fmt}", "Handle angle after a short torque pulse"))
    sec.numbers.update(numbers)
    sec.text += [
        "Free handle (load mode 2) held by the HumanArm model, impedance mode with the paper's "
        "compensator, a short torque pulse. Damping from the logarithmic decrement of "
        "successive peaks.",
        "",
        *md_table(["I_d", "damping ratio", "decay ratio per period", "frequency [Hz]", "note"],
                  rows),
    ]
    return sec


def build_report(out_dir: str | Path = "results/report", quick: bool = False,
                 scenario_dir: str | Path | None = None,
                 progress: bool | _progress.Progress | None = None,
                 native: bool = False, plot_format: str = "png") -> dict[str, Any]:
    """Run the paper's scenarios and write ``report.md``, its figures and ``numbers.json``.

    Parameters
    ----------
    out_dir : path
        Folder of the report; replaced whole when the report is complete, left as it
        was if it fails (:mod:`sea_fmu.cosim.results_folder`).
    quick : bool
        Short runs (for tests): the numbers are real but from shorter records, and
        the robustness sweeps have fewer samples (:mod:`sea_fmu.report.robustness`).
    scenario_dir : path, optional
        Folder with the scenario files (default: the installed ones).
    progress : bool or sea_fmu.progress.Progress, optional
        Who hears of each scenario, run and section: default the current reporter
        (:func:`sea_fmu.progress.current`, silent unless a caller installed one);
        ``True``: a status line on stderr when it is a terminal; ``False``: nobody.
    native : bool
        Use the native C FMUs.
    plot_format : {"png", "svg", "pdf"}
        File format of the figures (:mod:`sea_fmu.plots`).

    Returns
    -------
    dict
        The numbers of every section (also written as ``numbers.json``).
    """
    from sea_fmu.plots import check_format

    check_format(plot_format)
    from sea_fmu.cosim.runner import _reporter

    with _progress.reporting(_reporter(progress)):
        return _build_report(Path(out_dir), quick, scenario_dir, native, plot_format)


def _build_report(out_dir: Path, quick: bool, scenario_dir: str | Path | None,
                  native: bool, fmt: str = "png") -> dict[str, Any]:
    """The body of :func:`build_report`."""
    from sea_fmu.cosim.results_folder import Staging
    from sea_fmu.cosim.runner import run
    from sea_fmu.cosim.tempdirs import remove_stale
    from sea_fmu.report import hardware_loop as _hardware_loop
    from sea_fmu.report.robustness import robustness_section

    src = Path(scenario_dir) if scenario_dir is not None else scenarios_dir()
    staging = Staging(out_dir)
    remove_stale(".report-", staging.out.parent)  # folders of killed reports (older layout)
    tmp = staging.path
    try:
        stops = {"load_fixed_sine": 2.5, "chirp": None, "chirp_wide": None, "impedance": 2.0,
                 "impulse": 2.0} if quick else {}

        def go(name: str):
            with _progress.phase(f"report: scenario {name}"):
                return run(src / f"{name}.yaml", stop_time=stops.get(name), plots=False,
                           write=False, native=native)

        def section(make, *args, title: str, **kw):
            with _progress.phase(f"report: {title}"):
                return make(*args, **kw)

        two, pi = design_two_dof(), design_pi()
        Ts = 1e-3
        sine, chirp, wide = go("load_fixed_sine"), go("chirp"), go("chirp_wide")
        imp, pulse = go("impedance"), go("impulse")
        Ts = float(sine.scenario.instances["controller"].parameters.get("Ts", Ts))
        sections = [
            section(design_section, two, title="the design beside the paper"),
            section(bandwidth_section, two, pi, chirp, wide, tmp, Ts, fmt=fmt, title="Fig. 10"),
            section(noise_section, two, pi, sine, tmp, Ts, fmt=fmt, title="Fig. 9"),
            section(stiffness_section, two, imp, tmp, fmt=fmt, title="Figs. 8 and 11"),
            section(pulse_section, pulse, tmp, fmt=fmt, title="Fig. 12"),
            section(passivity_section, two, tmp, 100.0, fmt=fmt, title="passivity"),
            section(tradeoff_section, two.sea, tmp, Ts, fmt=fmt,
                    title="the rho / lam / k trade-off"),
            section(robustness_section, tmp, src, quick, fmt=fmt, title="robustness sweeps"),
            section(_hardware_loop.hardware_loop_section, tmp, src, quick, fmt=fmt,
                    title="closing the hardware loop"),
        ]

        m = margins(two)
        head = header_lines("sea-fmu report: the 2-DOF impedance control of a cable-driven "
                            "SEA") + [
            f"Generated from the scenario files in `{_shown(src)}`"
            + (" (quick: shortened runs)" if quick else "") + ". Every number below was "
            "computed by the run that wrote this file.",
            "",
            f"Design at a glance: G1 bandwidth {bandwidth(two.G1)[0] / (2 * np.pi):.2f} Hz, "
            f"Ms {m.Ms:.3f}, loop P C2 gain crossover {m.w_gain_crossover:.3g} rad/s.",
            "",
        ] + contents_lines([s.title for s in sections])
        text = "\n".join(head) + "\n" + "\n".join(s.markdown() for s in sections)
        numbers = {s.title: s.numbers for s in sections}
        (tmp / "report.md").write_text(text)
        (tmp / "numbers.json").write_text(json.dumps(jsonable(numbers), indent=2))
        staging.commit()
        return numbers
    finally:
        staging.discard()


def _shown(path: Path) -> str:
    """``path`` relative to the working directory where it lies below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)
