"""``sea_fmu.cosim.forked``: the call made in a child forked before the runs (the figures).

The child's answer is the call's result or its exception; a child that dies is an error
naming how; the child never runs the parent's exit handlers; with a second thread alive
no child is forked. Through ``sea-fmu run``'s path: the figures the child draws are the
bytes the same drawing gives in the parent (same machine, same run), a figure that fails
in the child fails the run as it would in-process, leaving ``--out`` as it was.
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import tempfile
import threading
from pathlib import Path

import pytest

from sea_fmu.cosim.forked import ForkedCall, ForkedCallError

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="os.fork is POSIX only")

ROOT = Path(__file__).resolve().parents[2]
_WARMED = []


def _warm() -> None:
    _WARMED.append(os.getpid())


def _pid_and_warmed(x: int) -> tuple[int, int, list[int]]:
    return os.getpid(), x * 2, list(_WARMED)


def _fail(text: str) -> None:
    raise ValueError(text)


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


class _Unpicklable(Exception):
    """Carries a lock: no pickler can send it (not even tblib's, which another test's
    import of distributed installs for every exception class in this process)."""


def _fail_unpicklable() -> None:
    exc = _Unpicklable("1 and 2")
    exc.lock = threading.Lock()
    raise exc


def test_the_call_runs_in_the_child_after_its_warm_up():
    fc = ForkedCall.start(_warm, _pid_and_warmed)
    assert fc is not None
    pid, doubled, warmed = fc.call(21)
    assert pid != os.getpid() and doubled == 42
    assert warmed == [pid]  # warm() ran in the child, before the call
    assert _WARMED == []  # and not here


def test_its_exception_is_raised_here():
    fc = ForkedCall.start(_warm, _fail)
    with pytest.raises(ValueError, match="figure 3 failed"):
        fc.call("figure 3 failed")


def test_an_exception_that_cannot_be_sent_back_is_sent_as_text():
    fc = ForkedCall.start(_warm, _fail_unpicklable)
    with pytest.raises(ForkedCallError, match="_Unpicklable: 1 and 2"):
        fc.call()


def test_a_child_that_dies_is_an_error_saying_how():
    fc = ForkedCall.start(_warm, _die)
    with pytest.raises(ForkedCallError, match="ended without an answer .killed by SIGKILL"):
        fc.call()


def test_one_call_only_and_close_reaps_a_child_never_called():
    fc = ForkedCall.start(_warm, _pid_and_warmed)
    fc.call(1)
    with pytest.raises(ForkedCallError, match="already"):
        fc.call(1)
    idle = ForkedCall.start(_warm, _pid_and_warmed)
    pid = idle._pid
    idle.close()
    with pytest.raises(ChildProcessError):  # reaped: no zombie left
        os.waitpid(pid, os.WNOHANG)


def test_the_child_never_runs_the_parents_exit_handlers():
    folder = Path(tempfile.mkdtemp(prefix="sea-fmu-forked-test-"))
    atexit.register(shutil.rmtree, folder, True)
    try:
        ForkedCall.start(_warm, _pid_and_warmed).call(0)
        assert folder.is_dir()  # the child left with os._exit
    finally:
        atexit.unregister(shutil.rmtree)
        shutil.rmtree(folder, ignore_errors=True)


def test_with_a_second_thread_alive_no_child_is_forked():
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert ForkedCall.start(_warm, _pid_and_warmed) is None
    finally:
        stop.set()
        t.join()


# ----------------------------------------------------------------------------- sea-fmu run
def test_the_figures_drawn_in_the_child_are_those_drawn_here(tmp_path):
    from sea_fmu.cosim.runner import run, write_plots

    res = run(ROOT / "scenarios" / "load_fixed_sine.yaml", tmp_path / "out", progress=False,
              native=True)
    assert (tmp_path / "out" / "tracking.png").is_file()
    here = tmp_path / "here"
    here.mkdir()
    assert write_plots(res, here) == ["tracking.png"]
    assert (tmp_path / "out" / "tracking.png").read_bytes() == (here / "tracking.png").read_bytes()


def test_a_figure_that_fails_in_the_child_fails_the_run_and_leaves_out_as_it_was(
        tmp_path, monkeypatch):
    from sea_fmu import plots
    from sea_fmu.cosim.runner import VariantFailedError, run

    def broken(*args, **kwargs):
        raise ValueError("the tracking figure cannot be drawn")

    monkeypatch.setattr(plots, "metric_figure", broken)  # the forked child has it too
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    with pytest.raises((ValueError, VariantFailedError), match="cannot be drawn"):
        run(ROOT / "scenarios" / "load_fixed_sine.yaml", out, progress=False, native=True)
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]
    assert (out / "metrics.json").read_text() == "{}"
