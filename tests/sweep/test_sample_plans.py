"""A sweep's samples run on their variant's compiled plan (sea_fmu.sweep.adapter).

Reference: the same sample run the usual way, through :func:`sea_fmu.cosim.runner.run`
(the adapter's path for what the compiled loop cannot run), which the test forces by
turning the plan path off. The rows must be equal, figure for figure and word for
word: the ``ok`` rows of test_sweep's sweep in both variants, and samples the FMU
refuses at initialisation (failed rows with the FMU's message: run again the usual
way).
"""

from __future__ import annotations

import pytest
from test_sweep import write

from sea_fmu.sweep import adapter
from sea_fmu.sweep.spec import load_sweep

pytestmark = pytest.mark.slow  # a few seconds of native runs


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    return load_sweep(write(tmp_path_factory.mktemp("plans")))


def usual(monkeypatch, sweep, overrides, variant):
    with monkeypatch.context() as m:
        m.setattr(adapter, "_run_on_plan", lambda prepared, sample: None)
        return adapter.run_sample(sweep.prepared, overrides, variant)


@pytest.mark.parametrize("index", range(6))
@pytest.mark.parametrize("variant", ["two_dof", "pi"])
def test_a_sample_on_the_plan_gives_the_usual_row(monkeypatch, sweep, index, variant):
    got = adapter.run_sample(sweep.prepared, sweep.overrides(index), variant)
    assert got["status"] == "ok" and got["engine"] == "compiled"
    assert got == usual(monkeypatch, sweep, sweep.overrides(index), variant)


@pytest.mark.parametrize("ref, value", [("plant.J_A", -1.0), ("plant.K_s", 0.0)])
def test_a_sample_the_fmu_refuses_gives_the_usual_row(monkeypatch, sweep, ref, value):
    over = {**sweep.overrides(0), ref: value}
    got = adapter.run_sample(sweep.prepared, over, "two_dof")
    assert got == usual(monkeypatch, sweep, over, "two_dof")
    assert got["status"] == "failed" and got["metrics"] == {}
    assert f"variable '{ref.partition('.')[2]}'" in got["error"]
    assert "fmi2ExitInitializationMode returned fmi2Error" in got["error"]
