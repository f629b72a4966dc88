"""Progress on long steps (sea_fmu.progress, issue 26 item 2): on a terminal only.

The reporter's status line on a stream that says it is a terminal; silence by default,
in a pipe, in another thread and in a forked child; then ``sea-fmu run`` with stderr on
a pseudo-terminal (the pty module) against the same command with stderr in a pipe: the
labels (building an FMU, each variant's run, the plots) appear on the terminal only, and
the exit codes are the same.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from sea_fmu import progress

ROOT = Path(__file__).resolve().parents[2]
SINE = ROOT / "scenarios" / "load_fixed_sine.yaml"


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_library_is_silent_by_default():
    assert progress.current() is progress.SILENT
    assert progress.terminal(io.StringIO()) is progress.SILENT  # not a terminal: silent
    with progress.phase("building SeaPlant FMU"), progress.bar("x", 3) as update:
        update(3)


def test_the_status_line_names_every_open_step_and_is_cleared_at_the_end():
    stream = Tty()
    rep = progress.terminal(stream)
    assert isinstance(rep, progress.TerminalProgress)
    with progress.reporting(rep):
        with progress.phase("report: Fig. 9"):
            with progress.bar("running load_fixed_sine: pi", 5000, "step") as update:
                update(2000)
                line = rep.line(rep._stack[-1]["start"])
    assert line.startswith("report: Fig. 9 > running load_fixed_sine: pi   40 % 2000/5000 "
                           "steps  0.0 s"), line
    text = stream.getvalue()
    assert "report: Fig. 9" in text and "running load_fixed_sine: pi" in text
    assert text.endswith("\r\x1b[K")  # nothing left on the terminal
    assert progress.current() is progress.SILENT  # the reporter was for the block only


def test_other_threads_and_forked_children_stay_silent():
    stream = Tty()
    rep = progress.TerminalProgress(stream)

    def other():
        with rep.phase("from another thread"):
            pass

    t = threading.Thread(target=other)
    t.start()
    t.join()
    assert stream.getvalue() == ""
    rep.pid = -1  # as in a forked worker: not the process that installed it
    with rep.phase("from a child"):
        pass
    assert stream.getvalue() == ""


def run_cli(args: list[str], tty: bool, env: dict[str, str]) -> tuple[int, str]:
    """``sea-fmu`` with stderr on a pseudo-terminal (``tty``) or a pipe: exit code, stderr."""
    cmd = [sys.executable, "-m", "sea_fmu.cli", *args]
    if not tty:
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
        return p.returncode, p.stderr
    import pty

    master, slave = pty.openpty()
    import fcntl
    import struct
    import termios

    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 50, 200, 0, 0))  # 200 columns
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=slave, env=env, cwd=ROOT)
    os.close(slave)
    chunks: list[bytes] = []

    def read():  # drain the terminal while the command runs (its buffer is small)
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the command closed its end
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=read)
    reader.start()
    code = proc.wait()
    reader.join()
    os.close(master)
    return code, b"".join(chunks).decode(errors="replace")


@pytest.mark.slow
def test_labels_on_a_terminal_none_in_a_pipe_and_the_same_exit_codes(tmp_path):
    """A first run (an empty FMU cache: the FMUs are built) of two variants with plots:
    on a terminal, stderr names the FMU being built, each variant's run, its metrics and
    the plots;
    in a pipe, stderr has none of them (nor a carriage return). A bad --out is exit 2
    either way, a good run exit 0."""
    labels = ("building SeaPlant FMU", "running load_fixed_sine: two_dof",
              "load_fixed_sine: two_dof: metrics", "running load_fixed_sine: pi",
              "load_fixed_sine: plots")
    codes = {}
    for tty in (True, False):
        env = {**os.environ, "SEA_FMU_CACHE": str(tmp_path / f"cache-{tty}")}
        code, err = run_cli(["run", str(SINE), "--stop-time", "1.2", "--out",
                             str(tmp_path / f"res-{tty}")], tty, env)
        assert "Traceback" not in err, err
        for label in labels:
            assert (label in err) == tty, (tty, label, err[-2000:])
        assert ("\r" in err) == tty
        (tmp_path / "afile").write_text("x")
        bad, _ = run_cli(["run", str(SINE), "--out", str(tmp_path / "afile")], tty, env)
        codes[tty] = (code, bad)
    assert codes[True] == codes[False] == (0, 2)
