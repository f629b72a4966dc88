"""The Python wall-clock pacer (the pythonfmu path), on a simulated clock (no test depends
on real timing). The C pacer and the rule both keep: tests/cosim/test_realtime_c.py."""

import pytest

from sea_fmu.cosim.realtime import Pacer, RealtimeError


class FakeClock:
    """A clock that advances by the compute time of each step and by sleeps."""

    def __init__(self, compute):
        self.t = 0.0
        self.compute = list(compute)  # compute time of each step [s]

    def __call__(self):
        return self.t

    def sleep(self, dt):
        assert dt >= 0
        self.t += dt


def run(pacer, clock, n):
    pacer.start()
    for k in range(n):
        clock.t += clock.compute[k]  # the step's work
        pacer(1)


def spin_free(clock):
    # the pacer polls the clock while spinning; make polling advance it
    def tick():
        clock.t += 1e-6
        return clock.t
    return tick


def test_on_time_steps_wait_for_their_deadline():
    clock = FakeClock([2e-4] * 50)
    pacer = Pacer(1e-3, 50, budget=0, clock=spin_free(clock), sleep=clock.sleep)
    run(pacer, clock, 50)
    s = pacer.stats()
    assert s["overruns"] == 0 and s["steps"] == 50
    assert clock.t == pytest.approx(50 * 1e-3, abs=2e-5)  # paced to the clock
    # lateness: how late after its deadline the next step starts; here the spin's polling
    # (1 us per reading: at most 2 readings past the deadline)
    assert 0 <= s["lateness_p50"] <= s["lateness_max"] <= 2.5e-6


def test_overruns_are_counted_and_timed():
    compute = [2e-4] * 20
    compute[5] = 3.5e-3  # one step takes 3.5 steps' time
    clock = FakeClock(compute)
    pacer = Pacer(1e-3, 20, budget=10, clock=spin_free(clock), sleep=clock.sleep)
    run(pacer, clock, 20)
    s = pacer.stats()
    # step 5 ends at 8.5 ms (deadline 6 ms); steps 6, 7, 8 end at 8.7, 8.9, 9.1 ms against
    # deadlines 7, 8, 9 ms; step 9 ends at 9.3 ms, before its 10 ms deadline: 4 overruns
    assert s["overruns"] == 4
    assert s["lateness_max"] == pytest.approx(3.5e-3 + 5e-3 - 6e-3, abs=2e-5)


def test_budget_exceeded_fails_clearly():
    clock = FakeClock([1.5e-3] * 20)  # every step is too slow
    pacer = Pacer(1e-3, 20, budget=3, clock=spin_free(clock), sleep=clock.sleep)
    with pytest.raises(RealtimeError, match="budget of 3 in any 1000 steps") as info:
        run(pacer, clock, 20)
    assert "step 4" in str(info.value) and "4 overruns in 4 steps" in str(info.value)
    assert info.value.figures["failed"]["step"] == 4 and info.value.figures["overruns"] == 4


def test_the_budget_is_a_rate_not_a_count_from_the_first_step():
    """One slow step in every 100 (each: 1 overrun) for 2000 steps: 20 overruns pass a
    budget of 2 in any 100 steps, where a count from the first step would fail at the 3rd;
    the same run with a window of 2000 steps fails there."""
    compute = [1.5e-3 if k % 100 == 50 else 2e-4 for k in range(2000)]
    clock = FakeClock(compute)
    pacer = Pacer(1e-3, 2000, budget=2, window=100, clock=spin_free(clock),
                  sleep=clock.sleep)
    run(pacer, clock, 2000)
    assert pacer.stats()["overruns"] == 20 and pacer.stats()["failed"] is None
    clock = FakeClock(compute)
    pacer = Pacer(1e-3, 2000, budget=2, window=2000, clock=spin_free(clock),
                  sleep=clock.sleep)
    with pytest.raises(RealtimeError, match="step 251 "):
        run(pacer, clock, 2000)


@pytest.mark.parametrize("kwargs", [{"step": 0.0, "n_steps": 1},
                                    {"step": 1e-3, "n_steps": 1, "budget": -1},
                                    {"step": 1e-3, "n_steps": 1, "window": 0}])
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        Pacer(**kwargs)


def test_realtime_run_reports_its_lateness():
    # behaviour only: every step paced and accounted for (no timing is asserted)
    from pathlib import Path

    from sea_fmu.cosim.runner import run, summary_lines

    path = Path(__file__).resolve().parents[2] / "scenarios" / "load_fixed_sine.yaml"
    res = run(path, stop_time=0.1, write=False, progress=False, variants=["two_dof"],
              realtime=True, overrun_budget=100)
    rt = res["two_dof"].metrics["realtime"]
    assert rt["steps"] == 100 and rt["budget"] == 100 and rt["pacer"] == "Python"
    assert rt["lateness_p50"] <= rt["lateness_p99"] <= rt["lateness_p999"] \
        <= rt["lateness_max"]
    assert any("realtime: 100 steps paced" in line for line in summary_lines(res))
