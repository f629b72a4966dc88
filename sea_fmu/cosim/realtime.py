"""Pacing a co-simulation to the wall clock, for runs against hardware or a rig.

A :class:`Pacer` is handed to the master as its per-step progress callback.
Step ``n`` (0-based) has its deadline at ``t_wall0 + (n + 1) h``: after the step
has been computed the pacer waits until then. A step that finishes after its
deadline is an *overrun*; its lateness is how far past the deadline it finished.
Past ``budget`` overruns the run fails with :class:`RealtimeError` rather than
quietly falling behind the clock.

The pacer's memory does not grow with the run: lateness is counted in a fixed
histogram of :data:`RESOLUTION` (1 us) bins from ``-step`` to :data:`SPAN` (1 s)
past the deadline (beyond: one overflow bin), so the percentiles are exact to
1 us (the upper edge of the bin holding the rank); the maximum is exact. A run
that lasts longer than ``status_every`` seconds of wall time hands a status line
(steps done, overruns, worst lateness so far) to ``status`` every
``status_every`` seconds.

The wait for a deadline sleeps in slices of at most
:data:`~sea_fmu.core.waiting.WAIT_SLICE` (0.1 s) and ends early when the run has a
deferred SIGINT or SIGTERM pending (:func:`sea_fmu.core.waiting.pending_signal`), so
a run paced with a long step stops within 0.1 s of the signal, at the end of the
step.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Callable

import numpy as np

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.waiting import WAIT_SLICE, pending_signal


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


#: Width of a lateness histogram bin [s].
RESOLUTION = 1e-6
#: Lateness counted in bins up to this far past the deadline [s] (beyond: overflow).
SPAN = 1.0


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
    status : callable, optional
        Receives a status line (:meth:`status_line`) every ``status_every`` seconds
        of wall time.
    status_every : float
        Wall time between status lines [s].
    """

    def __init__(self, step: float, n_steps: int, budget: int = 10, spin: float = 2e-4,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep,
                 status: Callable[[str], None] | None = None, status_every: float = 10.0):
        if not step > 0:
            raise ValueError(f"step must be > 0, got {step!r}")
        if budget < 0:
            raise ValueError(f"overrun budget must be >= 0, got {budget!r}")
        self.step, self.budget, self.spin = float(step), int(budget), float(spin)
        self._clock, self._sleep = clock, sleep
        self.n_steps = max(int(n_steps), 0)
        # bin b counts lateness in (low + (b-1) r, low + b r]; bin 0 anything lower,
        # the last bin anything above SPAN
        self._low = -self.step
        self._bins = int(math.ceil((SPAN - self._low) / RESOLUTION))
        self.histogram = np.zeros(self._bins + 2, dtype=np.int64)
        self.late_max = -math.inf
        self.n = 0
        self.overruns = 0
        self._t0: float | None = None
        self._status, self._status_every = status, float(status_every)
        self._next_status = math.inf

    def start(self) -> None:
        """Set the wall-clock origin (called before the first step)."""
        self._t0 = self._clock()
        if self._status is not None:
            self._next_status = self._t0 + self._status_every

    def __call__(self, steps: int = 1) -> None:
        """Account for ``steps`` completed steps, waiting for the last one's deadline."""
        if self._t0 is None:
            self.start()
        for _ in range(steps):
            deadline = self._t0 + (self.n + 1) * self.step
            now = self._clock()
            late = now - deadline
            self._count(late)
            self.n += 1
            if now >= self._next_status:
                self._next_status = now + self._status_every
                self._status(self.status_line())
            if late > 0:
                self.overruns += 1
                if self.overruns > self.budget:
                    raise RealtimeError(
                        f"fell behind the wall clock: step {self.n} at t = "
                        f"{self.n * self.step:.6g} s finished {late * 1e3:.3f} ms after its "
                        f"deadline; {self.overruns} overruns exceed the budget of {self.budget}")
                continue
            self._wait(deadline, now)  # early if a signal is pending: the run stops after it

    def _wait(self, deadline: float, now: float) -> int:
        """Sleep in slices until ``spin`` before ``deadline``, then poll the clock.

        The clock is read as before slicing (once before the sleep, then while
        spinning) when the sleep fits in one slice. Returns the pending signal that
        ended the wait early, or 0.
        """
        left = deadline - now - self.spin
        while left > 0.0:
            signum = pending_signal()
            if signum:
                return signum
            if left <= WAIT_SLICE:
                self._sleep(left)
                break
            self._sleep(WAIT_SLICE)
            left = deadline - self._clock() - self.spin
        while self._clock() < deadline:
            pass
        return 0

    def _count(self, late: float) -> None:
        b = math.ceil((late - self._low) / RESOLUTION)
        self.histogram[min(max(b, 0), self._bins + 1)] += 1
        if late > self.late_max:
            self.late_max = late

    def percentile(self, q: float) -> float:
        """Lateness below which ``q`` % of the steps finished [s], to :data:`RESOLUTION`
        (the upper edge of the bin holding that rank; the maximum past :data:`SPAN`)."""
        if self.n == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.n))
        b = int(np.searchsorted(np.cumsum(self.histogram), rank))
        if b > self._bins:
            return self.late_max
        return min(self._low + b * RESOLUTION, self.late_max)

    def status_line(self) -> str:
        """Steps done, overruns and the worst lateness so far."""
        worst = "n/a" if self.n == 0 else format(1e3 * self.late_max, ".3f")
        return (f"paced {self.n} of {self.n_steps} steps ({self.n * self.step:.6g} s), "
                f"{self.overruns} overruns (budget {self.budget}), worst lateness {worst} ms")

    def stats(self) -> dict[str, float]:
        """Lateness percentiles [s] (negative: finished early) and the overrun count."""
        if self.n == 0:
            return {"steps": 0, "overruns": 0}
        return {"steps": int(self.n), "overruns": int(self.overruns),
                "lateness_p50": float(self.percentile(50)),
                "lateness_p99": float(self.percentile(99)),
                "lateness_max": float(self.late_max), "budget": self.budget,
                "lateness_resolution": RESOLUTION}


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
