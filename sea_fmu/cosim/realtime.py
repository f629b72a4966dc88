"""Pacing a co-simulation to the wall clock, for runs against hardware or a rig.

Two pacers keep the same rules: the compiled loop's, in C (``cloop_src/pace.c``,
for runs whose every FMU is native: :func:`sea_fmu.cosim.compiled.run_compiled`
with a :class:`Pacing`), and :class:`Pacer`, handed to the Python master as its
per-step progress callback (the pythonfmu FMUs).

Step ``n`` (0-based) has its deadline at ``t_wall0 + (n + 1) h``: after the step
has been computed the pacer waits until then, and the next step starts. The
step's *lateness* is how late after its deadline the next step could start: the
wake-up latency of the wait, or, for a step whose work ended past its deadline
(an *overrun*), how far past it the work ended. The overrun budget is a rate:
more than ``budget`` overruns in any ``window`` consecutive steps
(:class:`OverrunWindow`) fail the run with :class:`RealtimeError` rather than let
it quietly fall behind the clock; isolated overruns (the scheduler's hiccups on a
busy machine) are counted and reported. The defaults (:data:`DEFAULT_BUDGET` in
:data:`DEFAULT_WINDOW`) are explained there.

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
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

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


#: Overruns allowed in any :data:`DEFAULT_WINDOW` consecutive steps. Measured on this
#: 2-core machine at a load average of 12-16 (8 other sessions building and testing),
#: Fig. 9 at 1 kHz paced in C: with SCHED_FIFO (``--rt-priority 80``) 4-20 overruns in
#: 10,000 steps, isolated or in bursts of up to ~12 (a stall of the whole process for
#: up to ~10 ms: the steps missed are then run back to back, each an overrun); with
#: SCHED_OTHER 5 % of the steps, in bursts, more than 100 in some windows of 1000
#: steps; a run that cannot keep up at all overruns every step. 50 in 1000 (5 %)
#: passes the SCHED_FIFO runs with room for a 50 ms stall, stops a run that cannot
#: keep up within 51 steps, and fails a SCHED_OTHER run on a machine this busy, which
#: does not keep the 1 kHz clock (its figures are reported all the same).
DEFAULT_BUDGET = 50
#: The window of the overrun budget [steps] (1 s at 1 kHz).
DEFAULT_WINDOW = 1000
#: The largest overrun budget (the C pacer keeps the steps of the last ``budget``
#: overruns; a larger budget is a typo, not a setting).
MAX_BUDGET = 100_000
#: The highest SCHED_FIFO priority (Linux: 1..99).
MAX_RT_PRIORITY = 99


class RealtimeError(SeaFmuError, RuntimeError):
    """The run fell behind the wall clock more often than its overrun budget allows.

    Attributes
    ----------
    figures : dict or None
        The pacer's figures at the failure (as :meth:`Pacer.stats`).
    """

    def __init__(self, message: str, figures: dict[str, Any] | None = None):
        super().__init__(message)
        self.figures = figures


class OverrunWindow:
    """The overrun budget: at most ``budget`` overruns in any ``window`` consecutive steps.

    The C pacer applies the same rule (``pace_budget_exceeded`` in ``pace.c``).

    Parameters
    ----------
    budget : int
        Overruns allowed in a window (0: none at all).
    window : int
        Steps of the window (>= 1). With ``window`` at least the run's steps the
        budget is a count from the first step.

    Examples
    --------
    >>> w = OverrunWindow(1, 10)
    >>> [w.exceeded(n) for n in (3, 20, 25)]   # 20 and 25: two overruns in 6 steps
    [None, None, 6]
    """

    def __init__(self, budget: int, window: int):
        if budget < 0:
            raise ValueError(f"overrun budget must be >= 0, got {budget!r}")
        if window < 1:
            raise ValueError(f"overrun window must be >= 1 step, got {window!r}")
        self.budget, self.window = int(budget), int(window)
        self._last: deque[int] = deque(maxlen=max(self.budget, 1))

    def exceeded(self, n: int) -> int | None:
        """An overrun at step ``n`` (increasing): ``None`` within the budget, else the
        steps spanned by the ``budget + 1`` overruns that break it."""
        if self.budget == 0:
            return 1
        if self.budget >= self.window:
            return None  # budget + 1 overruns never fit in a window
        if len(self._last) == self.budget and n - self._last[0] < self.window:
            return n - self._last[0] + 1
        self._last.append(n)
        return None


def budget_message(step: int, h: float, late: float, span: int, budget: int,
                   window: int) -> str:
    """The failure of a run whose overruns broke the budget (both pacers' words).

    ``step`` is 1-based, ``late`` [s] how far past its deadline it finished, ``span``
    the steps spanned by the ``budget + 1`` overruns."""
    return (f"fell behind the wall clock: step {step} at t = {step * h:.6g} s finished "
            f"{late * 1e3:.3f} ms after its deadline; {budget + 1} overruns in {span} "
            f"step{'s' if span != 1 else ''} exceed the budget of {budget} in any "
            f"{window} steps")


@dataclass
class Pacing:
    """How a run is paced (both pacers), and what the pacer found (:attr:`figures`).

    Parameters
    ----------
    budget, window : int
        The overrun budget (:class:`OverrunWindow`).
    rt_priority : int
        C pacer only: 0 leaves the scheduling as it is; 1..99 asks for SCHED_FIFO
        at that priority and locked memory (where permitted; :attr:`figures` says
        which it got).
    status : callable, optional
        Receives the line saying how the run is paced, then a status line
        (:func:`status_line`) every ``status_every`` seconds of wall time.
    """

    budget: int = DEFAULT_BUDGET
    window: int = DEFAULT_WINDOW
    rt_priority: int = 0
    status: Callable[[str], None] | None = None
    status_every: float = 10.0
    #: The pacer's figures (:meth:`Pacer.stats`), also after a failed run; None before.
    figures: dict[str, Any] | None = field(default=None)

    def __post_init__(self):
        OverrunWindow(self.budget, self.window)  # checks both
        if not 0 <= self.rt_priority <= MAX_RT_PRIORITY:
            raise ValueError(f"real-time priority must be 0..{MAX_RT_PRIORITY}, "
                             f"got {self.rt_priority!r}")


def figures_dict(pacer: str, scheduling: str, steps: int, overruns: int,
                 percentiles: tuple[float, float, float, float], budget: int,
                 window: int, resolution: float, failed: dict | None) -> dict[str, Any]:
    """The ``realtime`` figures of a paced run (metrics.json), from either pacer.

    ``percentiles``: lateness p50, p99, p99.9 and max [s]."""
    out: dict[str, Any] = {"kind": "realtime", "pacer": pacer, "scheduling": scheduling,
                           "steps": int(steps), "overruns": int(overruns),
                           "budget": int(budget), "window": int(window)}
    if steps:
        p50, p99, p999, late_max = (float(x) for x in percentiles)
        out.update(lateness_p50=p50, lateness_p99=p99, lateness_p999=p999,
                   lateness_max=late_max, lateness_resolution=resolution)
    out["failed"] = failed
    return out


def status_line(f: dict[str, Any], n_steps: int, step: float) -> str:
    """Steps done, overruns and the worst lateness so far, from :func:`figures_dict`."""
    worst = "n/a" if not f["steps"] else format(1e3 * f["lateness_max"], ".3f")
    return (f"paced {f['steps']} of {n_steps} steps ({f['steps'] * step:.6g} s), "
            f"{f['overruns']} overruns (budget {f['budget']} in any {f['window']} steps), "
            f"worst lateness {worst} ms")


class Pacer:
    """Wait for each step's wall-clock deadline; count and time the overruns.

    Parameters
    ----------
    step : float
        Communication step [s].
    n_steps : int
        Number of steps of the run (for the status line).
    budget : int
        Overruns allowed in any ``window`` consecutive steps (:class:`OverrunWindow`)
        before :class:`RealtimeError` is raised.
    spin : float
        The last part of each wait is spent polling the clock [s], for precision.
    clock, sleep : callable
        Time source and sleep (injectable for tests).
    status : callable, optional
        Receives a status line (:meth:`status_line`) every ``status_every`` seconds
        of wall time.
    status_every : float
        Wall time between status lines [s].
    window : int
        Steps of the budget's window.
    """

    def __init__(self, step: float, n_steps: int, budget: int = DEFAULT_BUDGET,
                 spin: float = 2e-4,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep,
                 status: Callable[[str], None] | None = None, status_every: float = 10.0,
                 window: int = DEFAULT_WINDOW):
        if not step > 0:
            raise ValueError(f"step must be > 0, got {step!r}")
        self.rule = OverrunWindow(budget, window)
        self.step, self.budget, self.spin = float(step), int(budget), float(spin)
        self.window = int(window)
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
        self.failed: dict[str, Any] | None = None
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
            overrun = now > deadline
            if not overrun:  # early if a signal is pending: the run stops after it
                self._wait(deadline, now)
                now = self._clock()
            late = now - deadline
            self._count(late)
            self.n += 1
            if now >= self._next_status:
                self._next_status = now + self._status_every
                self._status(self.status_line())
            if overrun:
                self.overruns += 1
                span = self.rule.exceeded(self.n - 1)
                if span is not None:
                    self.failed = {"step": self.n, "time": self.n * self.step,
                                   "lateness": late, "span": span}
                    raise RealtimeError(budget_message(self.n, self.step, late, span,
                                                       self.budget, self.window),
                                        self.stats())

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
        return status_line(self.stats(), self.n_steps, self.step)

    def stats(self) -> dict[str, Any]:
        """The run's figures (:func:`figures_dict`): lateness percentiles [s] and the
        overruns, the budget, and the failure (step, time, lateness, span) if any."""
        pct = tuple(self.percentile(q) for q in (50, 99, 99.9)) + (self.late_max,)
        return figures_dict("Python", "SCHED_OTHER (the Python pacer)", self.n,
                            self.overruns, pct, self.budget, self.window, RESOLUTION,
                            self.failed)


def realtime_summary(f: dict) -> str:
    """The line ``sea-fmu run --realtime`` prints for a run's figures (:func:`figures_dict`)."""
    def ms(x):
        return "n/a" if x is None or x != x else format(1e3 * x, ".3f")

    how = f.get("pacer", "Python")
    text = (f"{f['steps']} steps paced ({how} pacer, {f.get('scheduling', 'SCHED_OTHER')}), "
            f"{f['overruns']} overruns (budget {f['budget']} in any "
            f"{f.get('window', f['steps'])} steps)")
    if f["steps"]:
        text += (f"; lateness p50 {ms(f['lateness_p50'])} ms, p99 {ms(f['lateness_p99'])} "
                 f"ms, p99.9 {ms(f.get('lateness_p999'))} ms, max {ms(f['lateness_max'])} ms")
    if f.get("failed"):
        text += f"; failed at step {f['failed']['step']}"
    return text
