"""Progress of long steps: labelled phases and bars, shown on a terminal only.

The library never prints: it announces what it does through the *current reporter*,
which is silent unless a caller installs another one. ``sea-fmu`` installs
:func:`terminal` for each command, which draws one status line on stderr when stderr
is a terminal and nothing at all otherwise (a pipe, a file, a test's capture)::

    >>> from sea_fmu import progress
    >>> with progress.phase("building SeaPlant FMU"):   # silent: no reporter installed
    ...     pass
    >>> with progress.bar("running two_dof", total=10, unit="step") as update:
    ...     update(10)

The labels nest: a phase inside another is shown after it (``report: Fig. 9 >
running load_fixed_sine: pi 40 % 2000/5000 steps 1.2 s``), so every line says which
scenario, section and phase it belongs to. A reporter only reports in the process
that installed it (a forked sweep worker inherits it and stays silent), and only
from the thread that runs the command.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import TextIO

__all__ = ["Progress", "TerminalProgress", "SILENT", "current", "reporting", "terminal",
           "phase", "bar", "echo"]


class Progress:
    """A reporter that reports nothing (the default; the base of the others)."""

    @contextlib.contextmanager
    def phase(self, label: str) -> Iterator[None]:
        """The ``with`` block is the step ``label``."""
        yield

    @contextlib.contextmanager
    def bar(self, label: str, total: int, unit: str = "") -> Iterator[Callable[[int], None]]:
        """The ``with`` block is the step ``label`` of ``total`` units; it calls the
        function it is given with each number of units done since the last call."""
        yield _ignore

    def echo(self, line: str) -> None:
        """Print ``line`` on stderr without breaking the status line."""
        print(line, file=sys.stderr, flush=True)


def _ignore(n: int) -> None:
    pass


SILENT = Progress()
_CURRENT: contextvars.ContextVar[Progress] = contextvars.ContextVar("sea_fmu_progress",
                                                                     default=SILENT)


def current() -> Progress:
    """The reporter installed by :func:`reporting` (:data:`SILENT` if none)."""
    return _CURRENT.get()


@contextlib.contextmanager
def reporting(reporter: Progress | None) -> Iterator[Progress]:
    """Install ``reporter`` (``None``: keep the current one) for the ``with`` block."""
    if reporter is None:
        yield current()
        return
    token = _CURRENT.set(reporter)
    try:
        yield reporter
    finally:
        _CURRENT.reset(token)


def phase(label: str):
    """:meth:`Progress.phase` of the current reporter."""
    return current().phase(label)


def bar(label: str, total: int, unit: str = ""):
    """:meth:`Progress.bar` of the current reporter."""
    return current().bar(label, total, unit)


def echo(line: str) -> None:
    """:meth:`Progress.echo` of the current reporter."""
    current().echo(line)


def terminal(stream: TextIO | None = None) -> Progress:
    """A :class:`TerminalProgress` on ``stream`` (default stderr) if it is a terminal,
    else :data:`SILENT`: nothing extra goes into a pipe or a file."""
    stream = sys.stderr if stream is None else stream
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError, OSError):
        tty = False
    return TerminalProgress(stream) if tty else SILENT


class TerminalProgress(Progress):
    """One status line on a terminal: the open phases' labels, a bar's share done, the
    time spent in the innermost step; redrawn in place (at most every
    :attr:`REDRAW` seconds, and every :attr:`TICK` seconds while nothing else happens)
    and cleared when the outermost step ends.
    """

    #: Shortest time between two redraws caused by a bar's updates [s].
    REDRAW = 0.1
    #: Time between two redraws of a step that reports nothing (its clock) [s].
    TICK = 0.5

    def __init__(self, stream: TextIO):
        self.stream = stream
        self.pid = os.getpid()
        self.thread = threading.get_ident()
        self._lock = threading.RLock()
        self._stack: list[dict] = []
        self._drawn = 0.0
        self._shown = False
        self._stop: threading.Event | None = None

    def _mine(self) -> bool:
        return os.getpid() == self.pid and threading.get_ident() == self.thread

    @contextlib.contextmanager
    def phase(self, label: str) -> Iterator[None]:
        if not self._mine():
            yield
            return
        with self._step({"label": label, "total": None}):
            yield

    @contextlib.contextmanager
    def bar(self, label: str, total: int, unit: str = "") -> Iterator[Callable[[int], None]]:
        if not self._mine():
            yield _ignore
            return
        step = {"label": label, "total": max(0, int(total)), "done": 0, "unit": unit}

        def update(n: int) -> None:
            step["done"] += n
            now = time.monotonic()
            if now - self._drawn >= self.REDRAW:
                self._draw(now)

        with self._step(step):
            yield update

    def echo(self, line: str) -> None:
        with self._lock:
            self._clear()
            self.stream.write(line + "\n")
            self.stream.flush()
            if self._stack:
                self._draw(time.monotonic())

    @contextlib.contextmanager
    def _step(self, step: dict) -> Iterator[None]:
        step["start"] = time.monotonic()
        with self._lock:
            self._stack.append(step)
            self._draw(step["start"])
            if self._stop is None:
                self._stop = threading.Event()
                threading.Thread(target=self._tick, args=(self._stop,), daemon=True,
                                 name="sea-fmu-progress").start()
        try:
            yield
        finally:
            with self._lock:
                self._stack.remove(step)
                if self._stack:
                    self._draw(time.monotonic())
                else:
                    self._clear()
                    if self._stop is not None:
                        self._stop.set()
                        self._stop = None

    def _tick(self, stop: threading.Event) -> None:
        while not stop.wait(self.TICK):
            with self._lock:
                if not stop.is_set() and self._stack:
                    self._draw(time.monotonic())

    def line(self, now: float) -> str:
        """The status line for the open steps at time ``now``."""
        labels = " > ".join(s["label"] for s in self._stack)
        inner = self._stack[-1]
        spent = f"{now - inner['start']:.1f} s"
        total = inner.get("total")
        if total:
            done = min(inner["done"], total)
            unit = f" {inner['unit']}s" if inner["unit"] else ""
            return f"{labels}  {100 * done / total:3.0f} % {_count(done)}/{_count(total)}" \
                   f"{unit}  {spent}"
        return f"{labels}  {spent}"

    def _draw(self, now: float) -> None:
        with self._lock:
            if not self._stack:
                return
            text = self.line(now)
            width = _columns(self.stream) - 1
            if len(text) > width:
                text = "..." + text[-(width - 3):]
            try:
                self.stream.write("\r" + text + "\x1b[K")
                self.stream.flush()
            except (OSError, ValueError):
                return
            self._drawn, self._shown = now, True

    def _clear(self) -> None:
        if self._shown:
            try:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self._shown = False


def _count(n: int) -> str:
    for size, suffix in ((1_000_000_000, "G"), (1_000_000, "M"), (10_000, "k")):
        if n >= size:
            return f"{n / size:.3g}{suffix}"
    return str(n)


def _columns(stream: TextIO) -> int:
    """The terminal's width (80 where it says none, as a new pseudo-terminal does)."""
    try:
        columns = os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, ValueError, OSError):
        columns = 0
    return columns if columns >= 20 else 80
