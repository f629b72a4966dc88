"""A compiled plan run again with other parameter values (CompiledPlan.with_parameters).

Reference: the plan :func:`sea_fmu.cosim.compiled.compiled_plan` makes of a fresh
:class:`~sea_fmu.cosim.master.Master` with those values. The derived plan must give
that plan's record bit for bit (the loop does the same operations on the same
numbers), with its sources sampled once in the pieces a run reads them in (a noise
source, and a run longer than one hand-over of rows), and must decline (``None``)
whatever it cannot derive, so the caller builds that plan the usual way and gets the
master's error in the master's words.
"""

from __future__ import annotations

import numpy as np
import pytest

from sea_fmu.core.sources import Noise, Sine, Sum
from sea_fmu.cosim import compiled, record
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.plan import Connection, InstanceConfig, SimulationError

H = 1e-3
CONNECTIONS = [Connection(("ctrl", "omega_d"), ("plant", "omega_d")),
               Connection(("plant", "tau_L_meas"), ("ctrl", "tau_meas")),
               Connection(("plant", "phi_L"), ("ctrl", "phi_L_meas"))]
#: A sine reference with sensor-like noise added (a lazy, seeded source read in order).
SOURCES = {("ctrl", "tau_ref"): Sum([Sine(0.02, 2.0), Noise(std=1e-3, seed=7)])}
RECORD = [("ctrl", "tau_ref"), ("plant", "tau_L"), ("ctrl", "omega_d"), ("plant", "omega_cmd")]

pytestmark = pytest.mark.slow  # a few seconds of native runs


def master(native_fmus, plant: dict, ctrl: dict | None = None, stop: float = 0.3) -> Master:
    """The Fig. 9 loop, controller first, with these parameters."""
    return Master([InstanceConfig("ctrl", native_fmus["SeaController"],
                                  ctrl if ctrl is not None else {"mode": 0, "structure": 0}),
                   InstanceConfig("plant", native_fmus["SeaPlant"], plant)],
                  CONNECTIONS, SOURCES, RECORD, 0.0, stop, H)


def params(m: Master) -> dict[str, dict]:
    return {i.name: dict(i.cfg.parameters) for i in m.instances}


def run(plan: compiled.CompiledPlan) -> np.ndarray:
    return compiled.run_compiled(plan, sink=record.ArraySink(record.record_dtype(plan.columns),
                                                             plan.n_rows))


NOMINAL = {"load_mode": 0, "noise_variance": 0.01, "J_A": 7.1e-4, "K_s": 0.05, "seed": 1}
#: Other plants: inertia and stiffness +-20 %, another noise seed of the plant's sensor.
SAMPLES = [{**NOMINAL, "J_A": 7.1e-4 * 1.2, "K_s": 0.05 * 0.8, "seed": 2},
           {**NOMINAL, "J_A": 7.1e-4 * 0.8, "K_s": 0.05 * 1.2, "seed": 3},
           dict(NOMINAL)]


@pytest.mark.parametrize("stop", [0.3, 5.0], ids=["one-hand-over", "two-hand-overs"])
@pytest.mark.parametrize("k", range(len(SAMPLES)))
def test_a_derived_plan_records_what_a_fresh_plan_records(native_fmus, stop, k):
    # 5 s = 5001 rows: more than record.CHUNK_ROWS, so the loop is called twice and the
    # sources are read in two pieces
    assert (round(stop / H) + 1 > record.CHUNK_ROWS) == (stop == 5.0)
    template = compiled.compiled_plan(master(native_fmus, NOMINAL, stop=stop))
    fresh = master(native_fmus, SAMPLES[k], stop=stop)
    derived = template.with_parameters(params(fresh))
    assert derived is not None
    got, want = run(derived), run(compiled.compiled_plan(fresh))
    assert got.dtype == want.dtype
    for name in want.dtype.names:
        assert np.array_equal(got[name], want[name]), name
    if SAMPLES[k] != NOMINAL:  # the values did change the run
        assert not np.array_equal(got["plant.tau_L"], run(template)["plant.tau_L"])


def test_a_derived_plan_runs_again_alike(native_fmus):
    template = compiled.compiled_plan(master(native_fmus, NOMINAL))
    derived = template.with_parameters(params(master(native_fmus, SAMPLES[0])))
    first, again = run(derived), run(derived)
    for name in first.dtype.names:
        assert np.array_equal(first[name], again[name]), name


@pytest.mark.parametrize("change", ["a name more", "a name less", "another order"])
def test_other_names_are_declined(native_fmus, change):
    template = compiled.compiled_plan(master(native_fmus, NOMINAL))
    p = params(master(native_fmus, NOMINAL))
    if change == "a name more":
        p["plant"]["b_f"] = 5e-3
    elif change == "a name less":
        del p["plant"]["K_s"]
    else:
        p["plant"] = dict(reversed(list(p["plant"].items())))
    assert template.with_parameters(p) is None


@pytest.mark.parametrize("value", ["heavy", None, [7e-4]])
def test_a_value_the_variable_does_not_take_is_declined_and_the_master_says_why(
        native_fmus, value):
    template = compiled.compiled_plan(master(native_fmus, NOMINAL))
    p = params(master(native_fmus, NOMINAL))
    p["plant"]["J_A"] = value
    assert template.with_parameters(p) is None
    with pytest.raises(SimulationError, match=r"plant\.J_A is Real: expected a number") as exc:
        master(native_fmus, {**NOMINAL, "J_A": value})
    assert (exc.value.instance, exc.value.variable) == ("plant", "J_A")


def test_a_value_the_fmu_refuses_fails_the_derived_run_as_the_fresh_one(native_fmus):
    template = compiled.compiled_plan(master(native_fmus, NOMINAL))
    bad = master(native_fmus, {**NOMINAL, "J_A": -1.0})
    derived = template.with_parameters(params(bad))
    assert derived is not None  # a number: the FMU refuses it at initialisation

    def failure(plan):
        with pytest.raises(SimulationError) as exc:
            run(plan)
        return str(exc.value), exc.value.instance, exc.value.variable, exc.value.time

    got = failure(derived)
    assert got == failure(compiled.compiled_plan(bad))
    assert "J_A" in got[0]
