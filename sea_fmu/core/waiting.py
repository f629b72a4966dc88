"""How sea-fmu waits: in slices of at most :data:`WAIT_SLICE`, so a signal is acted on.

Every blocking wait of sea-fmu (the HIL bridge waiting for the rig's reply, the
rig waiting for a request, pacing its replies or joining its threads, the
real-time pacer waiting for a step's deadline) waits in slices of at most
:data:`WAIT_SLICE` = 0.1 s. Between two slices

* the Python signal handlers have run: a slice interrupted by a signal returns
  to the interpreter, and a signal the kernel gave to another thread is handled
  by the main thread at the latest when its slice ends;
* the wait asks whether a *deferred* signal is pending (:func:`pending_signal`)
  and, if one is, ends at once.

A run of sea-fmu defers SIGINT and SIGTERM (:mod:`sea_fmu.cosim.interrupt`): the
handler it installs records the signal instead of raising, so that no FMI call
is interrupted, and the run stops at the end of the step. A wait inside an FMU
call (the bridge's) would hold that step for as long as the wait lasts; asking
the handler lets the wait end within one slice instead. The handler is found
through :func:`signal.getsignal`, not through module state: an FMU runs its own
copy of this package (:mod:`sea_fmu.fmu.build` bundles the core under a name of
its own) in the host's interpreter, so modules are not shared with the host but
the process's signal handlers are. A handler that defers carries the attribute
:data:`PENDING_ATTRIBUTE` (``pending_signal``: the signal it recorded, 0 if none);
any other handler (Python's default, a handler that raises) reports nothing.

Waits outside FMU calls (a sweep waiting for its workers, a compiler run at first
use) go through :func:`wait_for` and :func:`run_process`: they wait in the same
slices and *raise* :class:`SignalPending` (a ``KeyboardInterrupt`` carrying the
signal, so ``sea-fmu`` exits ``128 + signum``) when a deferred signal is pending;
a handler that raises (outside a run) does so itself between two slices. Never
call them inside an FMU call, where raising would break the FMU.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

__all__ = ["WAIT_SLICE", "SIGNALS", "PENDING_ATTRIBUTE", "SignalPending", "pending_signal",
           "ignored_from_start", "held_signals",
           "sleep", "wait_event", "join_thread", "wait_for", "run_process", "call_in_threads"]

#: Longest single blocking call of any wait [s]: a signal is acted on within it.
WAIT_SLICE = 0.1
#: The signals a run defers (the ones a user or a job scheduler sends to stop it).
SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Attribute of a deferring signal handler: the signal it recorded (0: none).
PENDING_ATTRIBUTE = "pending_signal"

T = TypeVar("T")

#: The signals of :data:`SIGNALS` this process was started with ignored (see
#: :func:`ignored_from_start`), noted at the first call.
_IGNORED_FROM_START: frozenset[int] | None = None

#: Set while :func:`call_in_threads` abandons its calls: every :func:`run_process`
#: then kills its process at its next slice and raises.
_ABANDON = threading.Event()


class SignalPending(KeyboardInterrupt):
    """A wait of :func:`wait_for` or :func:`run_process` ended by a deferred signal.

    Attributes
    ----------
    signum : int
        The signal (``signal.SIGINT`` or ``signal.SIGTERM``).
    """

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)


def ignored_from_start(sig: int) -> bool:
    """Whether this process was started with ``sig`` ignored, so it keeps ignoring it.

    A shell starts a background job and ``nohup`` its command with SIGINT (and
    SIGQUIT) ignored: such a process must not be stopped by that signal, and its
    runs and sweep workers must not act on it either (no interrupted rows in a sweep
    that goes on). sea-fmu installs its own handlers only for the signals this is
    False for. The dispositions are noted at the first call (the CLI's start, a
    sweep worker's start), before sea-fmu has set any handler.
    """
    global _IGNORED_FROM_START
    if _IGNORED_FROM_START is None:
        _IGNORED_FROM_START = frozenset(
            s for s in SIGNALS if signal.getsignal(s) is signal.SIG_IGN)
    return sig in _IGNORED_FROM_START


@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """Hold SIGINT and SIGTERM for the ``with`` block; deliver them after it.

    For a block that must not be cut in two, such as starting a child process and
    noting its ``Popen`` (a signal raised inside ``Popen`` leaves the child running
    with no handle to stop it). A signal that arrives in the block is recorded; on
    leaving, the previous handlers are restored and each recorded signal is raised
    again (:func:`signal.raise_signal`), so they act on it then, when the caller can
    clean up. Outside the main thread (where handlers cannot be set) nothing is held,
    nor is a signal the process was started with ignored (:func:`ignored_from_start`).

    Examples
    --------
    >>> with held_signals():
    ...     pass  # a Ctrl-C here is raised on leaving the block
    """
    held: list[int] = []
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in SIGNALS:
            if not ignored_from_start(sig):
                previous[sig] = signal.signal(sig, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        for sig in dict.fromkeys(held):  # once each, in the order they came
            signal.raise_signal(sig)


def pending_signal() -> int:
    """The signal a deferring handler of SIGINT or SIGTERM has recorded, or 0.

    Examples
    --------
    >>> pending_signal()
    0
    """
    for sig in SIGNALS:
        n = getattr(signal.getsignal(sig), PENDING_ATTRIBUTE, 0)
        if n:
            return int(n)
    return 0


def sleep(seconds: float) -> int:
    """Sleep ``seconds`` in slices of at most :data:`WAIT_SLICE`.

    Returns
    -------
    int
        0 after the full time; the pending signal if one ended the sleep early.
    """
    end = time.monotonic() + seconds
    while True:
        n = pending_signal()
        if n:
            return n
        left = end - time.monotonic()
        if left <= 0.0:
            return 0
        time.sleep(min(left, WAIT_SLICE))


def wait_event(event: threading.Event, seconds: float) -> bool:
    """``event.wait(seconds)`` in slices; True if the event is set, False on timeout or
    when a pending signal ended the wait early."""
    end = time.monotonic() + seconds
    while not event.is_set():
        left = end - time.monotonic()
        if left <= 0.0 or pending_signal():
            break
        event.wait(min(left, WAIT_SLICE))
    return event.is_set()


def join_thread(thread: threading.Thread, seconds: float) -> bool:
    """``thread.join(seconds)`` in slices; True if the thread has ended."""
    end = time.monotonic() + seconds
    while thread.is_alive():
        left = end - time.monotonic()
        if left <= 0.0:
            break
        thread.join(min(left, WAIT_SLICE))
    return not thread.is_alive()


def wait_for(ready: Callable[[float], T], seconds: float | None = None) -> T | None:
    """Wait until ``ready`` says so, in slices: the one loop of every sliced wait.

    Parameters
    ----------
    ready : callable
        ``ready(slice)`` blocks for at most ``slice`` seconds (<= :data:`WAIT_SLICE`)
        and returns a true value when the wait is over (e.g.
        ``lambda s: concurrent.futures.wait(fs, s, FIRST_COMPLETED).done``).
    seconds : float, optional
        Longest wait [s]; ``None``: until ``ready`` returns a true value.

    Returns
    -------
    The first true value of ``ready``, or ``None`` when ``seconds`` have passed.

    Raises
    ------
    SignalPending
        When a deferred SIGINT/SIGTERM is pending (checked before every slice).

    Examples
    --------
    >>> wait_for(lambda s: 42)
    42
    >>> wait_for(lambda s: time.sleep(s), 0.01) is None
    True
    """
    end = None if seconds is None else time.monotonic() + seconds
    while True:
        n = pending_signal()
        if n:
            raise SignalPending(n)
        left = WAIT_SLICE if end is None else min(end - time.monotonic(), WAIT_SLICE)
        if left <= 0.0:
            return None
        result = ready(left)
        if result:
            return result


def run_process(cmd: Sequence[str], timeout: float, **popen: Any) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)`` in slices.

    The process is waited for in :func:`wait_for`'s slices, so a deferred signal
    ends the wait within :data:`WAIT_SLICE` (Python's own ``subprocess.run``
    waits in one call: under :func:`sea_fmu.cosim.interrupt.deferred` a SIGTERM
    would wait for the compiler, up to ``timeout``). On a timeout, a signal or any
    other exception the process is killed and reaped before the exception goes on.

    Raises
    ------
    subprocess.TimeoutExpired
        After ``timeout`` seconds (as ``subprocess.run``).
    SignalPending
        When a deferred signal is pending.
    OSError
        When the command cannot be started.
    """
    output: list[tuple[str, str]] = []

    def finished(s: float) -> bool:
        if _ABANDON.is_set():
            raise subprocess.SubprocessError("abandoned: the caller was interrupted")
        try:
            output.append(proc.communicate(timeout=s))
        except subprocess.TimeoutExpired:
            return False
        return True

    with subprocess.Popen(list(cmd), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, **popen) as proc:
        try:
            if not wait_for(finished, timeout):
                raise subprocess.TimeoutExpired(list(cmd), timeout)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
    stdout, stderr = output[0]
    return subprocess.CompletedProcess(list(cmd), proc.returncode, stdout, stderr)


def call_in_threads(calls: Sequence[Callable[[], T]],
                    max_workers: int | None = None) -> list[concurrent.futures.Future]:
    """Run ``calls`` in threads (``max_workers``, default one each) and wait for all, in slices.

    A signal handler runs in the main thread only, and a deferred signal is seen
    only by the waits that ask: threads waiting for compilers (:func:`run_process`)
    would wait them out. So the caller's thread waits here in :func:`wait_for`'s
    slices, and when that wait ends by an exception (a handler's ``Interrupted``, a
    :class:`SignalPending`) the calls are abandoned: every :func:`run_process` (this
    process's, in any thread) kills its process within a slice and raises, so the
    threads end at once; then the exception goes on.

    Returns
    -------
    list of concurrent.futures.Future
        One per call, in order, all done.
    """
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=max_workers or len(calls) or 1)
    try:
        futures = [pool.submit(call) for call in calls]
        wait_for(lambda s: not concurrent.futures.wait(futures, s).not_done)
    except BaseException:
        _ABANDON.set()
        try:
            pool.shutdown(wait=True, cancel_futures=True)
        finally:
            _ABANDON.clear()
        raise
    pool.shutdown(wait=True)
    return futures
