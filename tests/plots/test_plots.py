"""sea_fmu.plots: the figures of runs, sweeps and the report.

What is checked: the figure files each shipped scenario kind writes (one per metric that
draws, over every variant); units on every axis that shows numbers; one line per variant
in the overlay (and the reference once); the wording where the -3 dB bandwidth is not
reached; the metric window and markers named in the legend; --plot-format writes that
format and a bad one is exit 2 naming the option; matplotlib is imported only where a
figure is made (fresh interpreters); passivity's symmetric-log panels; the sweep's axes
carry units; decimation keeps a noisy signal's extremes.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sea_fmu import plots
from sea_fmu.cosim.runner import run, write_plots

pytestmark = pytest.mark.slow  # co-simulations and interpreters in subprocesses

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
UNIT = re.compile(r"\[[^\]]+\]")

#: scenario -> (stop time [s] or None, the figure files it writes). The metrics that draw
#: nothing (noise, saturation) have no file.
EXPECTED = {
    "load_fixed_sine": (1.5, ["tracking.png"]),
    "chirp": (None, ["frf.png", "tracking.png"]),
    "impedance": (1.5, ["stiffness.png", "torque_tracking.png"]),
    "impulse": (None, ["decay.png"]),
    "identify_chirp": (2.0, ["tracking.png"]),
}
_RUNS: dict[str, object] = {}


def result(name: str):
    """The scenario's run (native FMUs, nothing written), once per session."""
    if name not in _RUNS:
        _RUNS[name] = run(SCENARIOS / f"{name}.yaml", stop_time=EXPECTED[name][0],
                          plots=False, write=False, progress=False, native=True)
    return _RUNS[name]


def figures(res):
    """Metric name -> the figure sea_fmu.plots draws for it (kinds that draw)."""
    out = {}
    for name, m in res.scenario.active_metrics():
        fig = plots.metric_figure(m.kind, m, name, list(res.variants.values()), res.units,
                                  res.scenario.name)
        if fig is not None:
            out[name] = fig
    return out


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_scenario_kind_writes_one_figure_per_drawing_metric(name, tmp_path):
    names = write_plots(result(name), tmp_path)
    assert sorted(names) == EXPECTED[name][1]
    assert sorted(p.name for p in tmp_path.iterdir()) == EXPECTED[name][1]
    for n in names:
        assert (tmp_path / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _shows_labels(axis) -> bool:
    """Whether an axis draws its tick labels (hidden on shared inner axes)."""
    return axis._major_tick_kw.get("label1On", True)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_axis_that_shows_numbers_carries_a_unit(name):
    """An axis whose tick labels are shown has a label with its [unit]."""
    checked = 0
    for metric, fig in figures(result(name)).items():
        for ax in fig.axes:
            if not ax.get_visible():
                continue
            for axis, label in ((ax.xaxis, ax.get_xlabel()), (ax.yaxis, ax.get_ylabel())):
                if _shows_labels(axis):
                    assert UNIT.search(label), (metric, ax.get_title(), label)
                    checked += 1
    assert checked >= 2


def test_tracking_units_are_the_interfaces():
    res = result("load_fixed_sine")
    fig = figures(res)["tracking"]
    top, *rest = fig.axes
    assert res.units["plant.tau_L"] == "N.m" and "[N.m]" in top.get_ylabel()
    assert res.units["controller.omega_d"] == "rad/s"
    assert "controller.omega_d [rad/s]" in [a.get_ylabel() for a in rest]
    assert all(a.get_xlabel() in ("", "time [s]") for a in fig.axes)


@pytest.mark.parametrize("name, metric, n, references", [
    ("load_fixed_sine", "tracking", 2, 1),      # one tau_ref for both controllers
    ("impedance", "torque_tracking", 12, 12)])  # tau_d = I_d (phi_Ld - phi_L): each its own
def test_the_overlay_has_one_line_per_variant_and_each_reference_once(name, metric, n,
                                                                      references):
    res = result(name)
    top = figures(res)[metric].axes[0]
    labels = [ln.get_label() for ln in top.get_lines()]
    variants = list(res.variants)
    assert len(variants) == n
    for v in variants:
        assert sum(lab.startswith(f"{v}: RMS error") for lab in labels) == 1, (v, labels)
    dashed = [ln for ln in top.get_lines() if ln.get_linestyle() == "--"]
    assert len(dashed) == references and len(top.get_lines()) == n + references
    legend = [t.get_text() for t in top.figure.legends[0].get_texts()] if n > 3 else \
        [t.get_text() for t in top.get_legend().get_texts()]
    assert sum(t.startswith("reference ") for t in legend) == 1


def test_commands_share_one_scale_in_the_paper_layout():
    """Fig. 9b/c: each controller's command in its own panel, on the same y limits."""
    fig = figures(result("load_fixed_sine"))["tracking"]
    cmd = [a for a in fig.axes if a.get_title().endswith("controller.omega_d")]
    assert [a.get_title() for a in cmd] == ["two_dof: controller.omega_d",
                                            "pi: controller.omega_d"]
    assert cmd[0].get_ylim() == cmd[1].get_ylim()
    pi_peak = np.max(np.abs(result("load_fixed_sine")["pi"].data["controller.omega_d"]))
    assert cmd[0].get_ylim()[1] >= pi_peak  # the 2-DOF panel is on the PI's scale


def test_the_window_and_the_summary_lines_are_in_the_legend():
    res = result("load_fixed_sine")
    top = figures(res)["tracking"].axes[0]
    texts = [t.get_text() for t in top.get_legend().get_texts()]
    assert "outside the metric window (figures from t >= 1 s)" in texts
    f = res["two_dof"].metrics["tracking"]
    line = next(t for t in texts if t.startswith("two_dof: "))
    assert f"{f['rms_error']:.4g} N.m" in line and "% of the reference RMS" in line


def test_chirp_bandwidth_not_reached_is_worded_as_the_summary_line():
    from sea_fmu.analysis.metrics.frf import NOT_REACHED
    from sea_fmu.cosim.runner import summary_lines

    res = result("chirp")
    mag = figures(res)["frf"].axes[0]
    texts = [t.get_text() for t in mag.figure.legends[0].get_texts()]
    words = NOT_REACHED.format(f_max=res["default"].metrics["frf"]["band_hz"][-1])
    assert any(words in t for t in texts), texts
    assert any(words in line for line in summary_lines(res))
    assert any("G1's -3 dB bandwidth" in t or "theory G1" in t for t in texts)
    assert any(t.startswith("default: -3 dB below the lowest bin's gain") for t in texts)


def test_log_frequency_ticks_are_one_two_five_without_minor_labels():
    """The chirp's 0.1-5 Hz band had overlapping minor tick labels."""
    fig = figures(result("chirp"))["frf"]
    for ax in fig.axes:
        ticks = list(ax.get_xticks())
        assert ticks == [0.1, 0.2, 0.5, 1.0, 2.0, 5.0]
        assert not [t for t in ax.get_xminorticklabels() if t.get_text()]


def test_damping_extrema_are_explained():
    texts = [t.get_text() for t in
             figures(result("impulse"))["decay"].axes[0].get_legend().get_texts()]
    assert "extrema the decay is measured from" in texts
    assert "outside the metric window (figures from t >= 0.51 s)" in texts


@pytest.mark.parametrize("fmt, magic", [("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_plot_format_writes_that_format(fmt, magic, tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "sea_fmu.cli", "run",
                        str(SCENARIOS / "load_fixed_sine.yaml"), "--native", "--stop-time",
                        "1.2", "--plot-format", fmt, "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    figs = sorted(p.name for p in out.iterdir() if p.suffix in (".png", ".svg", ".pdf"))
    assert figs == [f"tracking.{fmt}"]
    assert (out / f"tracking.{fmt}").read_bytes().startswith(magic)


@pytest.mark.parametrize("command", [
    ["run", "SCEN"], ["sweep", "SWEEP"], ["report", "--quick"]])
def test_a_bad_plot_format_is_exit_2_naming_the_option(command, tmp_path):
    args = [{"SCEN": str(SCENARIOS / "load_fixed_sine.yaml"),
             "SWEEP": str(SCENARIOS / "robustness.yaml")}.get(a, a) for a in command]
    r = subprocess.run([sys.executable, "-m", "sea_fmu.cli", *args, "--plot-format", "gif",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 2
    assert "--plot-format" in r.stderr and "'gif'" in r.stderr and "png" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_the_library_refuses_a_bad_format_before_running(tmp_path):
    with pytest.raises(plots.PlotFormatError, match="expected one of png, svg, pdf, got 'gif'"):
        run(SCENARIOS / "load_fixed_sine.yaml", out_dir=tmp_path / "o", plot_format="gif",
            progress=False)
    assert not (tmp_path / "o").exists()
    assert isinstance(plots.PlotFormatError("x"), ValueError)


def test_computing_metrics_and_running_without_plots_never_import_matplotlib(tmp_path):
    """A fresh interpreter: import sea_fmu, the metrics, the plots package itself, a run
    with plots=False that writes its files, and the CLI with --no-plots."""
    code = f"""
import sys
import sea_fmu, sea_fmu.plots, sea_fmu.analysis.metrics, sea_fmu.sweep.plots
from sea_fmu.cosim.runner import run
res = run({str(SCENARIOS / 'load_fixed_sine.yaml')!r}, out_dir='lib', stop_time=1.2,
          plots=False, progress=False, native=True)
assert res['pi'].metrics['tracking']['rms_error'] > 0
from sea_fmu.cli.app import app
try:
    app(['run', {str(SCENARIOS / 'impulse.yaml')!r}, '--native', '--no-plots', '--out',
         'cli'])
except SystemExit as exc:
    assert exc.code in (0, None), exc.code
print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))
"""
    r = _python(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"
    assert not list((tmp_path / "lib").glob("*.png"))
    assert json.loads((tmp_path / "cli" / "metrics.json").read_text())


@pytest.mark.parametrize("second_thread", [False, True], ids=["forked", "in-process"])
def test_a_run_with_plots_imports_matplotlib_where_it_draws(tmp_path, second_thread):
    """The check above can fail: the figures are drawn in a child forked before the runs
    (sea_fmu.cosim.forked), so the run's own process imports matplotlib only where it
    draws them itself (a second thread alive: no fork)."""
    code = f"""
import sys, threading
from sea_fmu.cosim.runner import run
stop = threading.Event()
if {second_thread}:
    threading.Thread(target=stop.wait).start()
run({str(SCENARIOS / 'impulse.yaml')!r}, out_dir='o', progress=False, native=True)
stop.set()
print('matplotlib' in sys.modules, 'matplotlib.pyplot' in sys.modules)
"""
    r = _python(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(second_thread), "False"]  # never pyplot
    assert (tmp_path / "o" / "decay.png").is_file()


def test_passivity_panels_are_symmetric_log_with_the_active_half_shaded(tmp_path):
    from sea_fmu.core.synthesis import design_two_dof
    from sea_fmu.report.paper import passivity_section

    sec = passivity_section(design_two_dof(), tmp_path, 100.0, fmt="svg")
    assert sec.figures[0][0] == "passivity.svg" and (tmp_path / "passivity.svg").is_file()
    from sea_fmu.core.impedance import CompensatorKind, compensator, rendered_impedance
    from sea_fmu.plots.report import ACTIVE_COLOUR, passivity

    two = design_two_dof()
    w = np.logspace(-2, 4, 300)
    f = w / (2 * np.pi)
    paper = [(f"{r}", f, rendered_impedance(two, r * two.sea.K_s,
                                            compensator(two, CompensatorKind.PAPER))(1j * w)
              .imag / w) for r in (0.2, 1.4)]
    none = [(f"{r}", f, rendered_impedance(two, r * two.sea.K_s, None)(1j * w).imag / w)
            for r in (0.2, 1.4)]
    fig = passivity([("none", none), ("paper", paper)], tmp_path / "p.png", "png")
    a_none, a_paper = fig.axes
    assert a_none.get_yscale() == a_paper.get_yscale() == "symlog"
    lo_paper = min(float(np.min(y)) for _, _, y in paper)
    assert -2e-3 < lo_paper < -1e-4       # the compensator's negative damping, ~ -1e-3
    # its own axis, not the uncompensated port's (~1 N.m.s/rad)
    assert a_paper.get_ylim()[1] < 0.1 < a_none.get_ylim()[1]
    assert a_paper.get_ylim()[0] <= lo_paper
    # the transform makes -1e-3 a visible share of the panel's height (was ~0.1 %)
    y0, y1 = (a_paper.transData.transform((1.0, v))[1] for v in (0.0, lo_paper))
    height = a_paper.bbox.height
    assert abs(y1 - y0) > 0.15 * height
    shaded = [p for p in a_paper.patches
              if np.allclose(p.get_facecolor()[:3], _rgb(ACTIVE_COLOUR))]
    assert len(shaded) == 1
    assert any("active" in t.get_text() for t in fig.legends[0].get_texts())


def _rgb(colour: str) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(colour)


def test_sweep_axes_carry_units(tmp_path):
    from sea_fmu.plots.sweep import write_figures
    from sea_fmu.sweep.plots import varying_metrics
    from sea_fmu.sweep.run import LocalExecutor, run_sweep
    from sea_fmu.sweep.spec import load_sweep

    sweep = load_sweep(SCENARIOS / "robustness.yaml", samples=4, stop_time=1.5)
    res = run_sweep(sweep, tmp_path / "s", LocalExecutor(1), progress=False, plots=False)
    drawn = {}
    write_figures(res.table, sweep, res.pass_rates, tmp_path, varying_metrics(res.table),
                  "png", lambda fig, path: drawn.__setitem__(path.name, fig))
    vs = drawn["vs_tracking.rms_error.png"]
    xlabels = [a.get_xlabel() for a in vs.axes if a.get_visible()]
    assert "plant.J_A [kg.m2]" in xlabels and "plant.K_s [N.m/rad]" in xlabels
    assert vs.axes[0].get_ylabel() == "tracking.rms_error [N.m]"
    assert drawn["hist_command_noise.std.png"].axes[0].get_xlabel() == \
        "command_noise.std [rad/s]"
    if "hist_saturation.time_s.png" in drawn:
        assert drawn["hist_saturation.time_s.png"].axes[0].get_xlabel() == \
            "saturation.time_s [s]"
    for name, fig in drawn.items():
        for ax in fig.axes:
            if ax.get_visible() and ax.get_xlabel():
                assert UNIT.search(ax.get_xlabel()), (name, ax.get_xlabel())


def test_figure_units_follow_the_metric_and_the_interface():
    from sea_fmu.analysis.metrics import column_unit

    res = result("impedance")
    metrics = dict(res.scenario.active_metrics())
    u = res.units
    assert column_unit("stiffness.K", metrics, u) == "N.m/rad"
    assert column_unit("stiffness.theory.K", metrics, u) == "N.m/rad"
    assert column_unit("stiffness.r2", metrics, u) == "1"
    assert column_unit("torque_tracking.rms_error", metrics, u) == "N.m"
    assert column_unit("torque_tracking.command_rms", metrics, u) == "rad/s"
    assert column_unit("torque_tracking.n_samples", metrics, u) == "1"
    assert column_unit("plant.phi_L", metrics, u) == "rad"
    # the summary lines take their units from the same rules
    from sea_fmu.analysis.metrics import KINDS

    for v in res.variants.values():
        assert re.match(r"K = \S+ N\.m/rad, ",
                        KINDS["stiffness"].summary(v.metrics["stiffness"], u))
        assert re.match(r"RMS error \S+ N\.m, ",
                        KINDS["tracking"].summary(v.metrics["torque_tracking"], u))


def test_decimation_keeps_the_extremes_and_the_order():
    from sea_fmu.plots.style import MAX_POINTS, decimate

    t = np.arange(100_001) * 1e-4
    y = np.sin(2 * np.pi * t) + np.random.default_rng(1).normal(0, 0.3, t.size)
    z = 2 * y
    td, yd, zd = decimate(t, y, z)
    assert td.size <= MAX_POINTS and np.all(np.diff(td) > 0)
    assert yd.max() == y.max() and yd.min() == y.min()
    assert np.array_equal(zd, 2 * yd)           # the others at the same samples
    short = decimate(t[:50], y[:50])
    assert np.array_equal(short[1], y[:50])     # nothing to reduce
