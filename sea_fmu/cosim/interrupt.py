"""Ctrl-C and SIGTERM during a run: stop at the end of the step, never inside an FMU call.

A signal that raises inside an FMU call breaks the FMU: a pythonfmu slave runs
in the host's interpreter, so the ``KeyboardInterrupt`` lands in the slave's
code, which pythonfmu turns into ``fmi2Fatal``. So while a run steps,
:func:`deferred` replaces the handlers of SIGINT and SIGTERM by ones that only
*record* the signal; the master polls :attr:`Deferral.signum` after every
macro step and raises :class:`Interrupted` there, between FMI calls, and the
deferral raises it on leaving if the run had ended meanwhile. A second signal
is recorded like the first (it never raises inside an FMU call either).

A wait inside an FMU call (the HIL bridge waiting for its rig's reply) would
hold the step for as long as it waits; every wait of sea-fmu waits in slices
of at most 0.1 s and asks the installed handler whether a signal is pending
(:mod:`sea_fmu.core.waiting`: the recording handler carries the attribute
``pending_signal``), so it ends within a slice. A native FMU's wait (the native
SeaPlantBridge) cannot ask Python: while deferred, Python's C-level handler also
writes each signal's number on a socket that the environment variable
``SEA_FMU_SIGNAL_FD`` names, which the FMU polls with its own socket. Such an FMU then fails its
step, and a run that fails while a signal is pending stops as interrupted: on
leaving :func:`deferred`, :class:`Interrupted` replaces any ``Exception`` on its
way out (chained to it) when a signal arrived.

:class:`Interrupted` is a ``KeyboardInterrupt`` that carries the signal number:
``sea-fmu`` exits with ``128 + signum`` (130 for SIGINT, 143 for SIGTERM) after
printing ``sea-fmu: interrupted``.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import threading
from collections.abc import Iterator

from sea_fmu.core.waiting import SIGNALS, ignored_from_start

__all__ = ["Interrupted", "Deferral", "deferred", "SIGNALS", "SIGNAL_FD_ENV"]

#: Environment variable naming, while a run is deferred, the socket on which Python's
#: C-level signal handler writes each signal's number (``SEA_LINK_SIGNAL_ENV`` of
#: ``sea_fmu/fmu/c/model/sea_bridge_link.h``).
SIGNAL_FD_ENV = "SEA_FMU_SIGNAL_FD"


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal.

    Attributes
    ----------
    signum : int
        The signal (``signal.SIGINT`` or ``signal.SIGTERM``).
    """

    def __init__(self, signum: int = signal.SIGINT):
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)


class Deferral:
    """The state of :func:`deferred`: the first signal received (0: none).

    It is also the handler :func:`deferred` installs: calling it records the
    signal, and its ``pending_signal`` attribute
    (:data:`sea_fmu.core.waiting.PENDING_ATTRIBUTE`) tells a wait that one is
    pending.
    """

    def __init__(self):
        #: ``[signum]``: a one-element list, so generated code can poll ``flag[0]``.
        self.flag = [0]

    def __call__(self, signum, frame) -> None:
        if not self.flag[0]:
            self.flag[0] = signum

    @property
    def pending_signal(self) -> int:
        """The signal recorded (0: none), for :func:`sea_fmu.core.waiting.pending_signal`."""
        return self.flag[0]

    @property
    def signum(self) -> int:
        """The first signal received while deferred, or 0."""
        return self.flag[0]

    def raise_if_signalled(self) -> None:
        """Raise :class:`Interrupted` if a signal arrived."""
        if self.flag[0]:
            raise Interrupted(self.flag[0])


@contextlib.contextmanager
def _signal_socket() -> Iterator[None]:
    """Python's C-level handler writes each signal's number on a socket
    (:func:`signal.set_wakeup_fd`) that :data:`SIGNAL_FD_ENV` names: a native FMU
    waiting inside one FMI call (the native SeaPlantBridge, in slices of 0.1 s) sees a
    deferred SIGINT or SIGTERM at once, while no Python handler can run until the call
    returns. POSIX, main thread only; elsewhere nothing is set."""
    if threading.current_thread() is not threading.main_thread() or os.name != "posix":
        yield
        return
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    try:
        previous = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    except ValueError:  # pragma: no cover - not the main interpreter
        reader.close()
        writer.close()
        yield
        return
    before = os.environ.get(SIGNAL_FD_ENV)
    os.environ[SIGNAL_FD_ENV] = str(reader.fileno())
    try:
        yield
    finally:
        signal.set_wakeup_fd(previous)
        if before is None:
            os.environ.pop(SIGNAL_FD_ENV, None)
        else:
            os.environ[SIGNAL_FD_ENV] = before
        reader.close()
        writer.close()


@contextlib.contextmanager
def deferred() -> Iterator[Deferral]:
    """Record SIGINT and SIGTERM instead of acting on them, for the ``with`` block.

    On leaving, the previous handlers are restored and, if a signal arrived,
    :class:`Interrupted` is raised, in place of an ``Exception`` on its way out
    (a failure while a signal is pending is reported as the interruption, the
    failure chained as its cause; a ``KeyboardInterrupt`` or ``SystemExit`` goes
    on). Outside the main thread (where handlers cannot be set) nothing is
    deferred, nor is a signal the process was started with ignored
    (:func:`sea_fmu.core.waiting.ignored_from_start`): it stays ignored.

    Examples
    --------
    >>> with deferred() as d:
    ...     pass  # FMI calls here are never interrupted
    >>> d.signum
    0
    """
    state = Deferral()
    previous: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        try:
            for sig in SIGNALS:
                if not ignored_from_start(sig):  # a background job's SIGINT stays ignored
                    previous[sig] = signal.signal(sig, state)
        except ValueError:  # pragma: no cover - not the main interpreter
            pass
    try:
        with _signal_socket():
            yield state
    except Exception as exc:
        if state.flag[0]:
            raise Interrupted(state.flag[0]) from exc
        raise
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
    state.raise_if_signalled()
