"""The report's robustness section (sea_fmu.report.robustness), in quick mode."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from sea_fmu.report.robustness import (
    FIG9,
    IMPEDANCE,
    QUICK_SAMPLES,
    TITLE,
    _distribution,
    _failures,
    robustness_section,
)
from sea_fmu.sweep import adapter
from sea_fmu.sweep.results import significance_level
from sea_fmu.sweep.spec import load_sweep

pytestmark = pytest.mark.slow

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="module")
def section(tmp_path_factory):
    out = tmp_path_factory.mktemp("robustness")
    return out, robustness_section(out, SCENARIOS, quick=True, workers=2)


def test_section_text_figures_and_quick_note(section):
    out, sec = section
    assert sec.title == TITLE
    text = sec.markdown()
    for name, _ in sec.figures:
        assert (out / name).stat().st_size > 1000 and f"]({name})" in text
    assert f"{QUICK_SAMPLES} samples per sweep" in text
    for fig in (*FIG9, *IMPEDANCE):
        assert fig.label in text
    assert "Pass rates" in text and "Most sensitive:" in text and "Stability:" in text
    assert "largest variance share" in text and "Linear check" in text


@pytest.mark.parametrize(("scenario", "figure"),
                         [("robustness", f) for f in FIG9] + [("robustness_impedance", f)
                                                              for f in IMPEDANCE],
                         ids=lambda x: getattr(x, "column", x))
def test_worst_case_is_the_run_of_its_sample(section, scenario, figure):
    """The worst figure is that of a real run: its sample, rerun alone, gives it again."""
    _, sec = section
    sweep = load_sweep(SCENARIOS / f"{scenario}.yaml", samples=QUICK_SAMPLES)
    d = sec.numbers[scenario]["distributions"]
    for variant in sweep.variants:
        x = d[variant][figure.column]
        assert x["n"] == QUICK_SAMPLES
        assert x["p5"] <= x["median"] <= x["p95"]
        row = adapter.run_sample(sweep.prepared, sweep.overrides(x["worst_sample"]), variant)
        assert float(figure.value(np.array([row["metrics"][figure.column]]))[0]) == x["worst"]


def test_pass_rates_agree_with_the_worst_cases(section):
    """Every run passes a ``max`` limit exactly when the worst case does."""
    _, sec = section
    shown = {f.column for f in FIG9 if not f.signed}
    n = sec.numbers["robustness"]
    checked = 0
    for r in n["pass_rates"]:
        if r["metric"] in shown and r["max"] is not None:
            worst = n["distributions"][r["variant"]][r["metric"]]["worst"]
            assert (r["passed"] == r["runs"]) == (worst <= r["max"])
            checked += 1
    assert checked >= 2  # tracking.rms_error in both variants


def test_pi_passes_the_noise_to_the_command_in_every_perturbed_plant(section):
    """Paper Fig. 9 (nominal plant) holds across the sweep: PI's command noise is far above
    the 2-DOF's, and only PI saturates."""
    _, sec = section
    d = sec.numbers["robustness"]["distributions"]
    assert d["pi"]["command_noise.std"]["p5"] > 100 * d["two_dof"]["command_noise.std"]["p95"]
    assert d["two_dof"]["saturation.time_s"]["worst"] < d["pi"]["saturation.time_s"]["median"]


@pytest.mark.parametrize(("variant", "make"), [("two_dof", "design_two_dof"),
                                               ("pi", "design_pi")])
def test_linear_check_of_the_nominal_plant_is_the_design_s_own_loop(section, variant, make):
    """The nominal plant's closed-loop poles are those of the design's characteristic
    polynomial (sea_fmu.core.synthesis), and every perturbed plant stays stable."""
    from sea_fmu.core import synthesis

    _, sec = section
    st = sec.numbers["robustness"]["linear_stability"][variant]
    own = np.max(np.roots(getattr(synthesis, make)().char_poly).real)
    assert st["nominal_max_real"] == pytest.approx(own, rel=1e-9)
    assert st["unstable"] == 0 and st["max_real"] < 0 and st["delay"] == 0.0


@pytest.mark.parametrize("n", [30, 200])
def test_significance_level_is_the_5_percent_tail_of_a_zero_correlation(n):
    """Spearman rho of independent samples: about 5 % of draws exceed the level."""
    from scipy.stats import rankdata

    rng = np.random.default_rng(7)
    x, y = (rankdata(rng.random((4000, n)), axis=1) for _ in range(2))
    x, y = x - x.mean(axis=1, keepdims=True), y - y.mean(axis=1, keepdims=True)
    rho = np.sum(x * y, axis=1) / np.sqrt(np.sum(x * x, axis=1) * np.sum(y * y, axis=1))
    assert np.mean(np.abs(rho) > significance_level(n)) == pytest.approx(0.05, abs=0.012)


def _table(rows):
    return SimpleNamespace(rows=rows)


@pytest.mark.parametrize(("values", "signed", "worst", "sample"), [
    ([1.02, 0.95, 1.01], True, -5.0, 1),    # the largest magnitude of ratio - 1, in %
    ([1.02, 0.99, 1.01], True, 2.0, 0),
])
def test_signed_worst_case_is_the_largest_magnitude(values, signed, worst, sample):
    rows = [{"sample": i, "variant": "v", "status": "ok", "stiffness.ratio": x}
            for i, x in enumerate(values)]
    rows.append({"sample": 9, "variant": "v", "status": "failed", "stiffness.ratio": None})
    d = _distribution(IMPEDANCE[0], _table(rows), "v")
    assert d["worst"] == pytest.approx(worst) and d["worst_sample"] == sample and d["n"] == 3


def test_a_variant_without_finished_runs_has_no_distribution():
    d = _distribution(FIG9[0], _table([{"sample": 0, "variant": "v", "status": "failed"}]), "v")
    assert d["n"] == 0 and math.isnan(d["median"]) and d["worst_sample"] is None


def test_failed_runs_are_listed_with_their_error():
    ok = {"sample": 0, "variant": "pi", "status": "ok", "error": ""}
    bad = {"sample": 3, "variant": "two_dof", "status": "failed",
           "error": "plant: J_A must be positive"}
    sweep = SimpleNamespace(file=Path("robustness.yaml"))
    res = SimpleNamespace(table=_table([ok, bad]))
    lines = _failures([((sweep, res), FIG9)])
    assert "1 of 2 runs" in lines[1] and "1 failed" in lines[1]
    assert "sample 3 2-DOF: failed: plant: J_A must be positive" in lines[2]
    assert "no sample failed" in _failures([((sweep, SimpleNamespace(table=_table([ok]))),
                                             FIG9)])[1]
