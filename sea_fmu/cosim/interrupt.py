"""Ctrl-C and SIGTERM during a run: stop at the end of the step, never inside an FMU call.

A signal that raises inside an FMU call breaks the FMU: a pythonfmu slave runs
in the host's interpreter, so the ``KeyboardInterrupt`` lands in the slave's
code, which pythonfmu turns into ``fmi2Fatal``. So while a run steps,
:func:`deferred` replaces the handlers of SIGINT and SIGTERM by ones that only
*record* the signal; the master polls :attr:`Deferral.signum` after every
macro step and raises :class:`Interrupted` there, between FMI calls, and the
deferral raises it on leaving if the run had ended meanwhile. A second signal
is recorded like the first (it never raises inside an FMU call either); a
single communication step is bounded by the FMUs themselves.

:class:`Interrupted` is a ``KeyboardInterrupt`` that carries the signal number:
``sea-fmu`` exits with ``128 + signum`` (130 for SIGINT, 143 for SIGTERM) after
printing ``sea-fmu: interrupted``.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["Interrupted", "Deferral", "deferred", "SIGNALS"]

#: The signals a run defers (the ones a user or a job scheduler sends to stop it).
SIGNALS = (signal.SIGINT, signal.SIGTERM)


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
    """The state of :func:`deferred`: the first signal received (0: none)."""

    def __init__(self):
        #: ``[signum]``: a one-element list, so generated code can poll ``flag[0]``.
        self.flag = [0]

    @property
    def signum(self) -> int:
        """The first signal received while deferred, or 0."""
        return self.flag[0]

    def raise_if_signalled(self) -> None:
        """Raise :class:`Interrupted` if a signal arrived."""
        if self.flag[0]:
            raise Interrupted(self.flag[0])


@contextlib.contextmanager
def deferred() -> Iterator[Deferral]:
    """Record SIGINT and SIGTERM instead of acting on them, for the ``with`` block.

    On leaving, the previous handlers are restored and, if a signal arrived and
    no other exception is on its way out, :class:`Interrupted` is raised. Outside
    the main thread (where handlers cannot be set) nothing is deferred.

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
        def record(signum, frame):
            if not state.flag[0]:
                state.flag[0] = signum
        try:
            for sig in SIGNALS:
                previous[sig] = signal.signal(sig, record)
        except ValueError:  # pragma: no cover - not the main interpreter
            pass
    try:
        yield state
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
    state.raise_if_signalled()
