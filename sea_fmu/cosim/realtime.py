"""Pacing a co-simulation to the wall clock, for runs against hardware or a rig.

A :class:`Pacer` is handed to the master as its per-step progress callback.
Step ``n`` (0-based) has its deadline at ``t_wall0 + (n + 1) h``: after the step
has been computed the pacer waits until then. A step that finishes after its
deadline is an *overrun*; its lateness is how far past the deadline it finished.
Past ``budget`` overruns the run fails with :class:`RealtimeError` rather than
quietly falling behind the clock.
"""

from __future__ import annotations

import contextlib
import gc
import time
from collections.abc import Callable

import numpy as np

from sea_fmu.core.errors import SeaFmuError


@contextlib.contextmanager
def paced_gc():
    """Hold the cyclic garbage collector off during a paced run.

    A collection in the middle of a 1 ms step costs milliseconds; the run's
    objects are frozen first and the collector runs again after the run.
    """
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()


class RealtimeError(SeaFmuError, RuntimeError):
    """The run fell behind the wall clock more often than its overrun budget allows."""


class Pacer:
    """Wait for each step's wall-clock deadline; count and time the overruns.

    Parameters
    ----------
    step : float
        Communication step [s].
    n_steps : int
        Number of steps of the run (sizes the lateness record).
    budget : int
        Overruns allowed before :class:`RealtimeError` is raised.
    spin : float
        The last part of each wait is spent polling the clock [s], for precision.
    clock, sleep : callable
        Time source and sleep (injectable for tests).
    """

    def __init__(self, step: float, n_steps: int, budget: int = 10, spin: float = 2e-4,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep):
        if not step > 0:
            raise ValueError(f"step must be > 0, got {step!r}")
        if budget < 0:
            raise ValueError(f"overrun budget must be >= 0, got {budget!r}")
        self.step, self.budget, self.spin = float(step), int(budget), float(spin)
        self._clock, self._sleep = clock, sleep
        self.lateness = np.zeros(max(int(n_steps), 0))  # [s], <= 0 means on time
        self.n = 0
        self.overruns = 0
        self._t0: float | None = None

    def start(self) -> None:
        """Set the wall-clock origin (called before the first step)."""
        self._t0 = self._clock()

    def __call__(self, steps: int = 1) -> None:
        """Account for ``steps`` completed steps, waiting for the last one's deadline."""
        if self._t0 is None:
            self.start()
        for _ in range(steps):
            deadline = self._t0 + (self.n + 1) * self.step
            now = self._clock()
            late = now - deadline
            if self.n < self.lateness.size:
                self.lateness[self.n] = late
            self.n += 1
            if late > 0:
                self.overruns += 1
                if self.overruns > self.budget:
                    raise RealtimeError(
                        f"fell behind the wall clock: step {self.n} at t = "
                        f"{self.n * self.step:.6g} s finished {late * 1e3:.3f} ms after its "
                        f"deadline; {self.overruns} overruns exceed the budget of {self.budget}")
                continue
            if -late > self.spin:
                self._sleep(-late - self.spin)
            while self._clock() < deadline:
                pass

    def stats(self) -> dict[str, float]:
        """Lateness percentiles [s] (negative: finished early) and the overrun count."""
        late = self.lateness[:self.n]
        if late.size == 0:
            return {"steps": 0, "overruns": 0}
        return {"steps": int(self.n), "overruns": int(self.overruns),
                "lateness_p50": float(np.percentile(late, 50)),
                "lateness_p99": float(np.percentile(late, 99)),
                "lateness_max": float(np.max(late)), "budget": self.budget}


def realtime_summary(f: dict) -> str:
    """The line ``sea-fmu run --realtime`` prints for a run's :meth:`Pacer.stats`."""
    def ms(x):
        return "n/a" if x is None or x != x else format(1e3 * x, ".3f")

    text = f"{f['steps']} steps paced, {f['overruns']} overruns"
    if f["steps"]:
        text += (f" (budget {f['budget']}); lateness p50 {ms(f['lateness_p50'])} ms, p99 "
                 f"{ms(f['lateness_p99'])} ms, max {ms(f['lateness_max'])} ms "
                 "(negative: finished early)")
    return text
