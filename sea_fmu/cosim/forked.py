"""A call made later in a child forked now: its imports happen while the parent works.

``sea-fmu run`` draws its figures after the last variant. Importing matplotlib costs
about 0.6 s of CPU, a fifth of a short run, and the figures could not start earlier (each
overlays every variant). So the run forks a child before its first variant
(:meth:`ForkedCall.start`, given the function to call later); the child imports the
drawing modules on the other core while the parent runs, then waits. After the last
variant the parent sends it the arguments (:meth:`ForkedCall.call`, pickled; the child
shares every module and object the parent had when it forked) and waits for the answer:
the return value, or the exception, raised again in the parent.

Only where ``os.fork`` exists and only while the process has one Python thread (a fork
copies only the calling thread: a lock held by another would stay locked in the child);
elsewhere :meth:`ForkedCall.start` returns ``None`` and the caller calls in-process. The
child leaves with ``os._exit``: the parent's exit handlers (removing its temporary
folders) never run in it. It gets SIGINT and SIGTERM at their defaults (unless ignored
from the start, :func:`sea_fmu.core.waiting.ignored_from_start`), so a Ctrl-C to the
process group ends it at once; a parent that dies closes the pipe, which ends it too.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import threading
from collections.abc import Callable
from typing import Any

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.waiting import SIGNALS, ignored_from_start

__all__ = ["ForkedCall", "ForkedCallError"]


class ForkedCallError(SeaFmuError, RuntimeError):
    """The child ended without an answer, or its exception could not be sent back."""


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _read_all(fd: int) -> bytes:
    chunks = []
    while chunk := os.read(fd, 1 << 20):
        chunks.append(chunk)
    return b"".join(chunks)


def _answer(fn: Callable[..., Any], args: tuple, kwargs: dict) -> bytes:
    try:
        return pickle.dumps(("ok", fn(*args, **kwargs)), protocol=pickle.HIGHEST_PROTOCOL)
    except BaseException as exc:  # sent back and raised again in the parent
        try:
            data = pickle.dumps(("error", exc), protocol=pickle.HIGHEST_PROTOCOL)
            pickle.loads(data)  # an exception that cannot be rebuilt is sent as text
            return data
        except Exception:
            return pickle.dumps(("error", ForkedCallError(f"{type(exc).__name__}: {exc}")))


def _child(jobs: int, answers: int, warm: Callable[[], None], fn: Callable[..., Any]) -> None:
    """The child's whole life; it never returns."""
    try:
        for sig in SIGNALS:
            if not ignored_from_start(sig):
                signal.signal(sig, signal.SIG_DFL)
        with contextlib.suppress(Exception):  # the call itself then fails, saying why
            warm()
        try:
            args, kwargs = pickle.loads(_read_all(jobs))
        except Exception:  # no call (the parent closed the pipe) or a broken one
            return
        _write_all(answers, _answer(fn, args, kwargs))
    finally:
        os._exit(0)


class ForkedCall:
    """One call to be made in a child forked at :meth:`start` (module doc)."""

    def __init__(self, pid: int, jobs: int, answers: int):
        self._pid, self._jobs, self._answers = pid, jobs, answers

    @classmethod
    def start(cls, warm: Callable[[], None], fn: Callable[..., Any]) -> ForkedCall | None:
        """Fork a child that runs ``warm()`` (imports) and waits to call ``fn`` with the
        arguments of :meth:`call`; ``None`` where that is not possible or not safe
        (module doc)."""
        if not hasattr(os, "fork") or threading.active_count() != 1:
            return None
        jobs_r, jobs_w = os.pipe()
        answers_r, answers_w = os.pipe()
        try:
            pid = os.fork()
        except OSError:
            for fd in (jobs_r, jobs_w, answers_r, answers_w):
                os.close(fd)
            return None
        if pid == 0:
            os.close(jobs_w)
            os.close(answers_r)
            _child(jobs_r, answers_w, warm, fn)
        os.close(jobs_r)
        os.close(answers_w)
        return cls(pid, jobs_w, answers_r)

    def call(self, *args: Any, **kwargs: Any) -> Any:
        """``fn(*args, **kwargs)`` in the child (the arguments and the result pickled): its
        result, or its exception raised here.

        Raises
        ------
        ForkedCallError
            If the child ended without an answer (killed, crashed), or a second call.
        """
        if self._jobs < 0:
            raise ForkedCallError("a forked call was made already")
        try:
            try:
                _write_all(self._jobs, pickle.dumps((args, kwargs),
                                                    protocol=pickle.HIGHEST_PROTOCOL))
            except BrokenPipeError:
                pass  # the child is gone: said below
            finally:
                os.close(self._jobs)
                self._jobs = -1
            data = _read_all(self._answers)  # to its end: the child has left
        except BaseException:
            self.close()
            raise
        status = self._reap(kill=False)
        if not data:
            raise ForkedCallError(f"the child process that was to do it ended without an "
                                  f"answer ({_describe(status)})")
        kind, value = pickle.loads(data)
        if kind == "error":
            raise value
        return value

    def close(self) -> int | None:
        """End the child (killed if it has not finished) and reap it; its wait status."""
        return self._reap(kill=True)

    def _reap(self, kill: bool) -> int | None:
        for fd in (self._jobs, self._answers):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._jobs = self._answers = -1
        pid, self._pid = self._pid, 0
        if pid <= 0:
            return None
        if kill:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        try:
            return os.waitpid(pid, 0)[1]
        except ChildProcessError:
            return None


def _describe(status: int | None) -> str:
    if status is None:
        return "status unknown"
    if os.WIFSIGNALED(status):
        return f"killed by {signal.Signals(os.WTERMSIG(status)).name}"
    return f"exit status {os.WEXITSTATUS(status)}"
