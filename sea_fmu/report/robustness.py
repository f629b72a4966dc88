"""The report's robustness section: 2-DOF against PI when the actuator is not Table 1.

:func:`robustness_section` runs the sweeps of ``scenarios/robustness.yaml`` (the
Fig. 9 loop: tracking RMS, command noise, saturation time) and
``scenarios/robustness_impedance.yaml`` (the 1.0 K_s impedance task: rendered
stiffness error) through :mod:`sea_fmu.sweep` -- the plant's parameters drawn by
the file's method around their nominal values, the controller kept at its nominal
design -- and turns their tables into a :class:`~sea_fmu.report.paper.Section`:
the distributions per variant (median, 5 and 95 %, worst), the pass rates against
the files' ``spec:`` limits, the parameter each metric is most sensitive to
(Spearman, the sweep's own :func:`~sea_fmu.sweep.results.sensitivities`), the runs
that failed or went non-finite, and two figures. Every figure is computed here
from the sweeps this call runs; ``quick`` runs fewer samples and says so.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["robustness_section", "linear_stability", "TITLE",
           "QUICK_SAMPLES", "FIG9", "IMPEDANCE"]

#: The section's title (its key in ``numbers.json``).
TITLE = "Beyond the paper: robustness to model mismatch, 2-DOF vs PI"
#: Samples per sweep in ``quick`` mode (instead of the files' own count).
QUICK_SAMPLES = 24
#: Short names of the variants in the tables.
_NAMES = {"two_dof": "2-DOF", "pi": "PI"}


@dataclass(frozen=True)
class Figure:
    """A column of a sweep's table as the report shows it.

    ``value`` maps the column to the shown figure (e.g. ratio -> error in %);
    ``signed`` figures have their worst case at the largest magnitude, the others
    at the largest value.
    """

    label: str
    column: str
    unit: str
    value: Callable[[np.ndarray], np.ndarray] = np.asarray
    signed: bool = False
    log: bool = False


#: The Fig. 9 loop's figures (scenarios/robustness.yaml).
FIG9 = (Figure("tracking RMS", "tracking.rms_error", "N.m"),
        Figure("command noise std", "command_noise.std", "rad/s", log=True),
        Figure("saturation time", "saturation.time_s", "s"))
#: The impedance task's figure (scenarios/robustness_impedance.yaml).
IMPEDANCE = (Figure("rendered stiffness error", "stiffness.ratio", "%",
                    lambda r: 100.0 * (np.asarray(r) - 1.0), signed=True),)


def _distribution(fig: Figure, table, variant: str) -> dict[str, Any]:
    rows = [r for r in table.rows if r["variant"] == variant and r["status"] == "ok"
            and isinstance(r.get(fig.column), int | float)]
    if not rows:
        return {"n": 0, "median": math.nan, "p5": math.nan, "p95": math.nan,
                "worst": math.nan, "worst_sample": None}
    x = fig.value(np.array([r[fig.column] for r in rows], dtype=float))
    i = int(np.argmax(np.abs(x) if fig.signed else x))
    p5, med, p95 = np.percentile(x, [5.0, 50.0, 95.0])
    return {"n": len(rows), "median": float(med), "p5": float(p5), "p95": float(p95),
            "worst": float(x[i]), "worst_sample": int(rows[i]["sample"])}


def _run(path: Path, samples: int | None, folder: Path, workers: int | None,
         progress: bool | None):
    from sea_fmu.sweep.run import LocalExecutor, run_sweep
    from sea_fmu.sweep.spec import load_sweep

    sweep = load_sweep(path, samples=samples)
    res = run_sweep(sweep, folder / path.stem, LocalExecutor(workers), progress=progress,
                    plots=False)
    return sweep, res


def _perturbation(sweep) -> list[str]:
    """``J_A +-20 %`` per swept parameter, from the sweep's resolved bounds."""
    out = []
    for ref in sweep.refs:
        nom, r = sweep.nominal[ref], sweep.resolved[ref]
        name = ref.partition(".")[2]
        if "low" in r and "high" in r and nom:
            lo, hi = 100 * (r["low"] / nom - 1), 100 * (r["high"] / nom - 1)
            out.append(f"{name} {lo:+.0f}/{hi:+.0f} %" if abs(lo + hi) > 1e-9
                       else f"{name} +-{hi:.0f} %")
        elif "std" in r:
            out.append(f"{name} std {r['std']:.3g}")
        else:
            out.append(name)
    return out


def _limit_of(sweep, fig: Figure) -> list[tuple[str | None, float, Figure]]:
    """``(variant, shown value)`` of each spec limit on ``fig``'s column."""
    out = []
    for lim in sweep.section.spec:
        if lim.metric == fig.column:
            for bound in (lim.min, lim.max):
                if bound is not None:
                    out.append((lim.variant, float(fig.value(np.array([bound]))[0]), fig))
    return out


def robustness_section(out: Path, scenario_dir: Path, quick: bool = False,
                       workers: int | None = None, progress: bool | None = None,
                       fmt: str = "png") -> Any:
    """Run the two robustness sweeps and write their section and figures into ``out``.

    Parameters
    ----------
    out : Path
        Folder of the report (``robustness.<fmt>`` and ``robustness_sensitivity.<fmt>``
        go there).
    scenario_dir : Path
        Folder with ``robustness.yaml`` and ``robustness_impedance.yaml``.
    quick : bool
        :data:`QUICK_SAMPLES` samples per sweep instead of the files' own count.
    workers : int, optional
        Local worker processes (default: every core).
    progress : bool, optional
        The sweeps' reporter (:func:`~sea_fmu.sweep.run.run_sweep`; default the current
        one of :mod:`sea_fmu.progress`).
    fmt : {"png", "svg", "pdf"}
        File format of the figures.

    Returns
    -------
    Section
    """
    from sea_fmu.report.paper import Section

    sec = Section(TITLE)
    samples = QUICK_SAMPLES if quick else None
    folder = Path(tempfile.mkdtemp(prefix="sea-fmu-report-sweeps-"))
    try:
        sweeps = [(_run(Path(scenario_dir) / f"{name}.yaml", samples, folder, workers,
                        progress), figs)
                  for name, figs in (("robustness", FIG9), ("robustness_impedance", IMPEDANCE))]
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    numbers: dict[str, Any] = {"quick": quick}
    for (sweep, res), figs in sweeps:
        name = sweep.prepared.scenario.name
        numbers[name] = {
            "samples": sweep.n_samples, "method": sweep.section.method,
            "seed": sweep.section.seed, "runs": len(res.table.rows), "counts": res.counts,
            "distributions": {v: {f.column: _distribution(f, res.table, v) for f in figs}
                              for v in sweep.variants},
            "pass_rates": res.pass_rates,
            # the torque loop of the Fig. 9 sweep (the impedance task adds its outer law)
            **({"linear_stability": {v: linear_stability(sweep, v) for v in sweep.variants}}
               if figs is FIG9 else {}),
            "sensitivity": {v: {f.column: res.sensitivity.get(v, {}).get(f.column, {})
                                for f in figs} for v in sweep.variants},
            "variance_shares": {v: {
                "shares": {f.column: res.variance.get(v, {}).get("shares", {}).get(f.column, {})
                           for f in figs},
                "significant": res.variance.get(v, {}).get("significant", math.nan),
                "bins": res.variance.get(v, {}).get("bins")} for v in sweep.variants}}
    sec.numbers.update(numbers)
    sec.text += _intro(sweeps, quick)
    sec.text += _distribution_table(sweeps, numbers)
    sec.text += _pass_table(sweeps)
    sec.text += _sensitivity_table(sweeps, numbers)
    sec.text += _failures(sweeps)
    sec.text += _stability_text(sweeps, numbers)
    _plot_distributions(sweeps, out / f"robustness.{fmt}", fmt)
    _plot_sensitivity(sweeps, numbers, out / f"robustness_sensitivity.{fmt}", fmt)
    n = sum(s.n_samples for (s, _), _ in sweeps)
    sec.figures += [
        (f"robustness.{fmt}", "Distributions over the perturbed plants (box: 25-75 %, "
                           "whiskers: 5-95 %, points beyond; dashed: spec limits)"),
        (f"robustness_sensitivity.{fmt}", f"Spearman rank correlation of each figure with each "
                                       f"plant parameter ({n} samples in all)")]
    return sec


def _name(v: str) -> str:
    return _NAMES.get(v, v)


def _intro(sweeps, quick: bool) -> list[str]:
    (fig9, _), _ = sweeps[0]
    parts = []
    for (sweep, res), _figs in sweeps:
        parts.append(f"`{sweep.file.name}`: {sweep.n_samples} samples "
                     f"({sweep.section.method}, seed {sweep.section.seed}) x "
                     f"{len(sweep.variants)} variants = {len(res.table.rows)} runs of "
                     f"{sweep.prepared.scenario.time.stop:g} s")
    text = [
        "The paper measures each controller on the nominal actuator only. Here the plant "
        "instance's " + ", ".join(_perturbation(fig9)) + " are drawn around Table 1 while "
        "the controller instance keeps its nominal design (the model-mismatch study: the "
        "controller was designed for an actuator the plant no longer is), and every sample "
        "runs both controllers with the same sensor-noise seed. Sweeps run by this report "
        f"(sea_fmu.sweep, {_kind(sweeps)} FMUs): " + "; ".join(parts) + ".",
    ]
    if quick:
        text[-1] += (f" Quick mode: {QUICK_SAMPLES} samples per sweep instead of the files' "
                     f"own count, so the tails (5/95 %, worst) rest on few runs.")
    text += ["", _tasks(sweeps)]
    return text


def _kind(sweeps) -> str:
    """``native``, ``pythonfmu`` or ``native and pythonfmu``: the FMUs the sweeps ran."""
    kinds = {"native" if inst.native else "pythonfmu" for (sweep, _), _ in sweeps
             for inst in sweep.prepared.scenario.instances.values()}
    return " and ".join(sorted(kinds))


def _tasks(sweeps) -> str:
    """What each sweep's runs do, from their scenarios."""
    (fig9, _), _ = sweeps[0]
    (imp, _), _ = sweeps[1]
    sc, sc_imp = fig9.prepared.scenario, imp.prepared.scenario
    ref = sc.sources["controller.tau_ref"]
    motion = sc_imp.sources["plant.phi_L_in"]
    after = {m.after for m in (*sc.metrics, *sc_imp.metrics)}
    I_d = sc_imp.instances["controller"].parameters["I_d"]
    K_s = imp.nominal.get("plant.K_s") or imp.prepared.infos["plant"].parameter_starts()["K_s"]
    noise = sc.instances["plant"].parameters.get("noise_variance", 0.0)
    return (f"Fig. 9 loop: torque reference {ref.amplitude:g} N.m at {ref.frequency:g} Hz, load "
            f"fixed, feedback noise of variance {noise:g} N.m^2; saturation time: omega_d at the "
            f"controller's omega_max. Impedance task: I_d = {I_d / K_s:.2g} K_s (nominal K_s), "
            f"handle motion {motion.amplitude:g} rad at {motion.frequency:g} Hz; the error is "
            f"rendered stiffness / I_d - 1. Figures after "
            f"{' / '.join(f'{a:g}' for a in sorted(a for a in after if a is not None))} s.")


def _distribution_table(sweeps, numbers) -> list[str]:
    from sea_fmu.report.paper import md_table

    rows = []
    for (sweep, _res), figs in sweeps:
        d = numbers[sweep.prepared.scenario.name]["distributions"]
        for f in figs:
            for v in sweep.variants:
                x = d[v][f.column]
                rows.append([f"{f.label} [{f.unit}]", _name(v), x["median"], x["p5"], x["p95"],
                             x["worst"], f"{x['worst_sample']}" if x["n"] else "n/a", x["n"]])
    return ["", *md_table(["figure", "controller", "median", "5 %", "95 %", "worst",
                           "worst sample", "runs"], rows)]


def _pass_table(sweeps) -> list[str]:
    from sea_fmu.report.paper import md_table

    rows = [[f"`{sweep.file.name}`", r["limit"], _name(r["variant"]),
             f"{r['passed']}/{r['runs']}", f"{100 * r['rate']:.1f} %" if r["runs"] else "n/a"]
            for (sweep, res), _ in sweeps for r in res.pass_rates]
    if not rows:
        return []
    return ["", "Pass rates against the scenario files' `spec:` limits (a run that failed "
            "does not pass):", "", *md_table(["sweep", "limit", "controller", "passed",
                                              "rate"], rows)]


def _most(rho: dict[str, float]) -> tuple[str | None, float]:
    finite = {p: r for p, r in rho.items() if r == r}
    if not finite:
        return None, math.nan
    p = max(finite, key=lambda k: abs(finite[k]))
    return p, finite[p]


def _largest_share(shares: dict[str, float], significant: float) -> tuple[str | None, float]:
    """The parameter explaining the largest significant variance share, if any."""
    finite = {p: x for p, x in shares.items() if x == x}
    if not finite:
        return None, math.nan
    p = max(finite, key=finite.get)
    return (p, finite[p]) if finite[p] >= significant else (None, finite[p])


def _sensitivity_table(sweeps, numbers) -> list[str]:
    from sea_fmu.report.paper import md_table
    from sea_fmu.sweep.results import share_bins, share_level, significance_level

    (first, _), _ = sweeps[0]
    params = list(first.refs)
    family = 0.05 / len(params)  # the largest of len(params) figures is tested: Bonferroni
    rows, most, none, bent = [], [], [], []
    levels, eta_levels = set(), set()
    for (sweep, _res), figs in sweeps:
        nums = numbers[sweep.prepared.scenario.name]
        for f in figs:
            for v in sweep.variants:
                rho = nums["sensitivity"][v][f.column]
                var = nums["variance_shares"][v]
                n = nums["distributions"][v][f.column]["n"]
                level, eta_level = significance_level(n, family), share_level(
                    n, share_bins(n), family)
                levels.add(round(level, 3))
                eta_levels.add(round(eta_level, 3))
                p, r = _most(rho)
                q_eta, eta = _largest_share(var["shares"][f.column], eta_level)
                cells = [("**" + f"{rho[q]:+.2f}" + "**" if q == p else f"{rho[q]:+.2f}")
                         if rho.get(q, math.nan) == rho.get(q, math.nan) else "n/a"
                         for q in params]
                if p is None:
                    verdict = "none (constant)"
                elif abs(r) < level:
                    verdict = "none significant"
                else:
                    verdict = p.partition(".")[2]
                shown = (f"{q_eta.partition('.')[2]} ({eta:.2f})" if q_eta else
                         "none significant" if p is not None else "none (constant)")
                rows.append([f.label, _name(v), *cells, verdict, shown])
                who = f"{_name(v)} {f.label}"
                if q_eta:
                    most.append(f"{who}: {q_eta.partition('.')[2]} ({100 * eta:.0f} % of its "
                                f"variance)")
                    if q_eta != p or abs(r) < level:
                        bent.append(f"{who} on {q_eta.partition('.')[2]} (rho "
                                    f"{rho.get(q_eta, math.nan):+.2f})")
                elif p is not None and abs(r) >= level:
                    most.append(f"{who}: {verdict} (rho {r:+.2f})")
                elif p is not None:
                    none.append(who)
    text = ["", "Sensitivity, two measures over the runs that finished: Spearman's rank "
            "correlation of the figure with each plant parameter "
            "(sea_fmu.sweep.results.sensitivities; bold: the largest magnitude), which sees "
            "monotonic relations only; and the share of the figure's variance one parameter "
            "explains alone (eta^2 over equal-count bins, "
            "sea_fmu.sweep.results.variance_shares), which also sees a minimum or maximum "
            f"inside the range. Significant: above what a parameter with no relation reaches "
            f"with probability 5 % / {len(params)} (the largest of {len(params)} is tested): "
            "|rho| " + " / ".join(f"{x:.3f}" for x in sorted(levels)) + ", eta^2 "
            + " / ".join(f"{x:.3f}" for x in sorted(eta_levels)) + " (one-way F test) here. "
            "'n/a': the figure does not vary.", "",
            *md_table(["figure", "controller", *[q.partition(".")[2] for q in params],
                       "largest rho", "largest variance share (eta^2)"], rows), ""]
    text.append("Most sensitive: " + ("; ".join(most) if most else "none significant") + "."
                + (f" Not monotonic (a significant variance share with a small or another "
                   f"rho): {'; '.join(bent)}; e.g. a minimum inside the range (the vs_ plots "
                   f"of `sea-fmu sweep` show the shape)." if bent else "")
                + (f" No significant relation to any plant parameter: {', '.join(none)} "
                   f"(over these ranges the plant does not measurably move them)." if none
                   else ""))
    return text


def _failures(sweeps) -> list[str]:
    lines = []
    total, bad = 0, []
    for (sweep, res), _ in sweeps:
        total += len(res.table.rows)
        bad += [(sweep.file.name, r) for r in res.table.rows if r["status"] != "ok"]
    if not bad:
        return ["", f"Stability: all {total} runs finished with finite figures; no sample "
                "failed, went non-finite or tripped a check (a diverging loop ends as a failed "
                "row: the controller's command limit and the master's finiteness checks stop "
                "it)."]
    counts: dict[str, int] = {}
    for _, r in bad:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    lines += ["", f"Stability: {len(bad)} of {total} runs did not finish with finite figures ("
              + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) + "); the first:"]
    for name, r in bad[:5]:
        lines.append(f"- `{name}` sample {r['sample']} {_name(r['variant'])}: {r['status']}: "
                     f"{r['error']}")
    return lines


def linear_stability(sweep, variant: str) -> dict[str, Any]:
    """Closed-loop poles of the linear loop per sample: the nominal controller on the
    sample's plant.

    The controller's design is synthesised from its parameters in ``variant``
    (:class:`~sea_fmu.core.controller.ControllerConfig`, as the FMU does); each
    sample's plant is :func:`~sea_fmu.core.model.plant_polynomials` of the plant
    instance's parameters with the sample's values laid over them. The loop is the
    continuous-time one: no sampling, no saturation, no input delay.

    Returns
    -------
    dict
        ``max_real`` (largest real part of a closed-loop pole over the samples
        [rad/s]), ``sample`` (where), ``nominal_max_real``, ``unstable`` (samples
        with a pole in the right half-plane) and ``delay`` (the plant's ``T_d`` [s];
        the check ignores it).
    """
    from dataclasses import fields

    from sea_fmu.core.controller import ControllerConfig
    from sea_fmu.core.model import plant_polynomials
    from sea_fmu.core.params import SeaParams
    from sea_fmu.core.synthesis import design
    from sea_fmu.cosim.scenario.fmus import effective_parameters

    prep = sweep.prepared
    run = next(v for v in prep.runs if v.name == variant)
    cfg = ControllerConfig.from_values(effective_parameters(prep.scenario, prep.infos, run,
                                                            "controller"))
    d = design(cfg.structure, cfg.sea, cfg.weights, cfg.gains, cfg.pade_order)
    base = effective_parameters(prep.scenario, prep.infos, run, "plant")
    names = {f.name for f in fields(SeaParams)}

    def worst_pole(values: dict[str, Any]) -> float:
        sea = SeaParams(**{k: float(v) for k, v in values.items() if k in names})
        P = plant_polynomials(sea)
        char = np.polyadd(np.polymul(P.den, d.p), np.polymul(P.num, d.q))
        return float(np.max(np.roots(np.trim_zeros(char, "f")).real))

    reals = [worst_pole({**base, **{r.partition(".")[2]: x for r, x in smp.items()
                                    if r.partition(".")[0] == "plant"}})
             for smp in sweep.samples]
    i = int(np.argmax(reals))
    return {"max_real": reals[i], "sample": i, "nominal_max_real": worst_pole(base),
            "unstable": int(sum(r >= 0 for r in reals)), "delay": float(base.get("T_d", 0.0))}


def _stability_text(sweeps, numbers) -> list[str]:
    parts = []
    for (sweep, _), _ in sweeps[:1]:  # the Fig. 9 sweep: the torque loop alone
        for v in sweep.variants:
            st = numbers[sweep.prepared.scenario.name]["linear_stability"][v]
            parts.append(f"{_name(v)}: {st['unstable']} of {sweep.n_samples} samples with a "
                         f"pole in the right half-plane, the largest real part "
                         f"{st['max_real']:.3g} rad/s (sample {st['sample']}; nominal plant "
                         f"{st['nominal_max_real']:.3g} rad/s)")
    delay = {numbers[s.prepared.scenario.name]["linear_stability"][v]["delay"]
             for (s, _), _ in sweeps[:1] for v in s.variants}
    note = "" if delay == {0.0} else (f" The plant's input delay T_d = "
                                     f"{', '.join(f'{x:g}' for x in sorted(delay))} s is left "
                                     f"out of this check.")
    return ["", "Linear check of the same samples (the nominal controller on each sample's "
            "plant, continuous time, no saturation): " + "; ".join(parts) + "." + note]


def _plot_distributions(sweeps, path: Path, fmt: str = "png") -> None:
    from matplotlib.figure import Figure as MplFigure

    from sea_fmu.plots import style

    panels = [(sweep, res, f) for (sweep, res), figs in sweeps for f in figs]
    fig = MplFigure(figsize=(3.4 * len(panels), 3.6), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (sweep, res, f) in zip(axes, panels, strict=True):
        data, labels = [], []
        for v in sweep.variants:
            col = [r[f.column] for r in res.table.rows if r["variant"] == v
                   and r["status"] == "ok" and isinstance(r.get(f.column), int | float)]
            data.append(f.value(np.array(col, dtype=float)) if col else np.array([np.nan]))
            labels.append(_name(v))
        ax.boxplot(data, whis=(5, 95), flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(labels) + 1), labels)
        positive = all(np.all(d[np.isfinite(d)] > 0) for d in data)
        if f.log and positive:
            ax.set_yscale("log")
        for k, (variant, value, _) in enumerate(_limit_of(sweep, f)):
            who = "" if variant is None else " " + _name(variant)
            ax.axhline(value, ls="--", lw=0.8, color="tab:red", label=None if k else f"spec{who}")
        if _limit_of(sweep, f):
            ax.legend(fontsize=7, loc="best")
        ax.set_title(f.label, fontsize=10)
        ax.set_ylabel(f"[{f.unit}]")
        ax.grid(True, alpha=0.3)
    style.save(fig, path, fmt)


def _plot_sensitivity(sweeps, numbers, path: Path, fmt: str = "png") -> None:
    from matplotlib.figure import Figure as MplFigure

    from sea_fmu.plots import style

    (first, _), _ = sweeps[0]
    params = list(first.refs)
    rows, labels = [], []
    for (sweep, _res), figs in sweeps:
        s = numbers[sweep.prepared.scenario.name]["sensitivity"]
        for f in figs:
            for v in sweep.variants:
                rows.append([s[v][f.column].get(q, math.nan) for q in params])
                labels.append(f"{f.label}, {_name(v)}")
    m = np.array(rows, dtype=float)
    fig = MplFigure(figsize=(7.5, 0.45 * len(rows) + 1.4), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(np.ma.masked_invalid(m), cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
    ax.set_xticks(range(len(params)), [q.partition(".")[2] for q in params])
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            dark = np.isfinite(m[i, j]) and abs(m[i, j]) > 0.6
            ax.text(j, i, "n/a" if not np.isfinite(m[i, j]) else f"{m[i, j]:+.2f}",
                    ha="center", va="center", fontsize=7, color="white" if dark else "black")
    fig.colorbar(im, ax=ax, label="Spearman rho [1]")
    style.save(fig, path, fmt)
