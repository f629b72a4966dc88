"""Metric ``saturation``: time and fraction a command spends at its limit."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from sea_fmu.analysis import metrics
from sea_fmu.analysis.metrics.base import MetricError
from sea_fmu.analysis.metrics.saturation import Spec, saturation
from sea_fmu.core.sources import grid
from sea_fmu.cosim.runner import run
from sea_fmu.cosim.scenario.load import parse_scenario
from sea_fmu.cosim.scenario.schema import ScenarioError

H = 1e-3


@pytest.mark.parametrize(("signal", "n_sat", "episodes", "longest"), [
    ([0.0, 1.0, 2.0, 2.0, 1.0, -2.0, -2.0, -2.0, 0.0, 2.0], 6, 3, 3),
    ([2.0, 2.0, 0.0, 0.0], 2, 1, 2),          # saturated from the first sample
    ([0.0, 1.9, -1.9, 0.0], 0, 0, 0),         # close to the limit is not at it
    ([-2.0, -2.0, -2.0, -2.0], 4, 1, 4),      # all the time, negative side
])
def test_counts_time_fraction_and_episodes(signal, n_sat, episodes, longest):
    x = np.asarray(signal)
    s = saturation(x, grid(0.0, H, x.size), 2.0)
    assert (s.n_saturated, s.episodes, s.n_samples) == (n_sat, episodes, x.size)
    assert s.time_s == pytest.approx(n_sat * H, rel=1e-12)
    assert s.longest_s == pytest.approx(longest * H, rel=1e-12)
    assert s.fraction == n_sat / x.size


def test_a_clipped_sine_spends_the_expected_time_at_the_limit():
    """|A sin| >= L for a fraction 1 - (2/pi) asin(L/A) of the time."""
    t = grid(0.0, H, 100_000)
    A, L = 100.0, 50.0
    x = np.clip(A * np.sin(2 * np.pi * 2.0 * t), -L, L)
    s = saturation(x, t, L)
    per_period = round(1 / (2.0 * H))
    # each of the two stretches a period is exact to one sample
    assert s.fraction == pytest.approx(1 - 2 / np.pi * np.arcsin(L / A), abs=2 / per_period)
    assert s.episodes == 2 * 2 * 100  # two per period, 2 Hz for 100 s


def test_tolerance_widens_the_band_at_the_limit():
    t = grid(0.0, H, 3)
    x = np.array([0.0, 50.0 * (1 - 1e-6), 50.0])
    assert saturation(x, t, 50.0).n_saturated == 1
    assert saturation(x, t, 50.0, tolerance=1e-5).n_saturated == 2


@pytest.mark.parametrize(("limit", "t", "match"), [
    (0.0, grid(0.0, H, 4), "positive"),
    (float("nan"), grid(0.0, H, 4), "positive"),
    (1.0, np.array([0.0, 1e-3, 3e-3, 4e-3]), "uniformly"),
    (1.0, np.array([0.0]), "two samples"),
])
def test_bad_limits_and_grids_are_refused(limit, t, match):
    with pytest.raises(MetricError, match=match):
        saturation(np.zeros(t.size), t, limit)


def test_the_limit_is_read_from_the_run_parameters():
    t = grid(0.0, H, 5)
    data = np.zeros(5, dtype=[("time", float), ("c.u", float)])
    data["time"], data["c.u"] = t, [0.0, 3.0, -3.0, 1.0, 0.0]
    spec = Spec(kind="saturation", signal="c.u", limit="c.u_max")
    for u_max, n in ((3.0, 2), (1.0, 3)):
        ctx = metrics.Context(lambda inst, u=u_max: {"u_max": u} if inst == "c" else {})
        f, _ = metrics.compute(spec, data, ctx)
        assert (f["limit"], f["n_saturated"]) == (u_max, n)
    assert "saturation" in metrics.KINDS


SCENARIO = {
    "name": "sat",
    "time": {"start": 0.0, "stop": 0.3, "step": 0.001},
    "instances": {
        "controller": {"fmu": "SeaController", "native": True,
                       "parameters": {"mode": 0, "structure": 0}},
        "plant": {"fmu": "SeaPlant", "native": True, "parameters": {"load_mode": 0}},
    },
    "connections": [
        {"from": "controller.omega_d", "to": "plant.omega_d"},
        {"from": "plant.tau_L_meas", "to": "controller.tau_meas"},
    ],
    # a 0.033 N.m step asks for more than omega_max at first (controller.py)
    "sources": {"controller.tau_ref": {"kind": "step", "height": 0.033, "start": 0.05}},
    "record": ["controller.omega_d"],
    "variants": {"nominal": {}, "tight": {"controller.omega_max": 20.0}},
    "metrics": [{"kind": "saturation", "name": "sat", "signal": "controller.omega_d",
                 "limit": "controller.omega_max"}],
}


def test_a_step_run_measures_each_variant_against_its_own_limit():
    import yaml

    res = run(parse_scenario(yaml.safe_dump(SCENARIO)), write=False, progress=False,
              plots=False)
    nominal, tight = res["nominal"].metrics["sat"], res["tight"].metrics["sat"]
    assert tight["limit"] == 20.0 and nominal["limit"] > tight["limit"]
    assert 0 < nominal["time_s"] < tight["time_s"]
    cmd = res["tight"].data["controller.omega_d"]
    assert tight["n_saturated"] == np.count_nonzero(np.abs(cmd) >= 20.0 * (1 - 1e-9))


@pytest.mark.parametrize(("field", "value", "match"), [
    ("limit", "nowhere.omega_max", "nowhere"),
    ("tolerance", 1.5, "tolerance"),
    ("signal", "omega_d", "instance.variable"),
])
def test_bad_specs_are_scenario_errors(field, value, match):
    import yaml

    d = copy.deepcopy(SCENARIO)
    d["metrics"][0][field] = value
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(yaml.safe_dump(d))
