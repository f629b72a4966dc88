"""A rig command (``sea-fmu rig`` and later ``sea-fmu rig --native``) run as a process.

:class:`RigProcess` starts the command with ``--port 0`` and reads the port it bound
from its "listening on udp://127.0.0.1:PORT" line; :meth:`RigProcess.finish` waits
for it to exit (it is given ``--sessions N``) and returns its exit code and output,
whose per-session lines ("session K (controller ADDR:PORT) ended: REASON; N steps, ...")
:meth:`RigProcess.session_line` finds by the controller's port. Every wait is a
safety net (:data:`waits.SUBPROCESS`): the process is killed if it outlives it.

:data:`RIG_COMMANDS` is what the HIL tests are parametrised by: the Python rig, and
the C rig (``sea-fmu rig --native``) once it is in the tree.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
import threading

import waits

#: Rig commands the HIL tests run against, by id: the Python rig, and the C rig
#: (``sea-fmu rig --native``, sea_fmu/hil/native_rig.py) where it exists and a C
#: compiler is there to build it.
RIG_COMMANDS = {"python": [sys.executable, "-m", "sea_fmu.cli", "rig"]}
if importlib.util.find_spec("sea_fmu.hil.native_rig") is not None and shutil.which("cc"):
    RIG_COMMANDS["native"] = [sys.executable, "-m", "sea_fmu.cli", "rig", "--native"]


class RigProcess:
    """``command`` + ``--port 0 --fast`` + ``args``, started; :attr:`port` is its port."""

    def __init__(self, command: list[str], *args: str):
        self.proc = subprocess.Popen(
            [*command, "--port", "0", "--fast", "--timeout", str(waits.RIG_WATCHDOG),
             "--wait", str(waits.RIG_FIRST_HELLO), *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self.port = None
        while self.port is None:
            line = self.proc.stdout.readline()
            if not line:
                self.proc.wait(waits.SUBPROCESS)
                raise RuntimeError("the rig exited before listening:\n" + "".join(self.lines))
            self.lines.append(line)
            m = re.search(r"listening on udp://127\.0\.0\.1:(\d+)", line)
            if m:
                self.port = int(m.group(1))
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def finish(self) -> tuple[int, str]:
        """Wait for the rig to exit (safety net: killed after waits.SUBPROCESS)."""
        try:
            self.proc.wait(waits.SUBPROCESS)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(waits.JOIN)
        return self.proc.returncode, self.output

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def session_line(self, controller_port: int) -> str | None:
        """The line of the session opened by the controller at ``controller_port``."""
        for line in self.lines:
            if re.match(rf"session \d+ \(controller [\d.]+:{controller_port}\) ended", line):
                return line
        return None

    def __enter__(self) -> RigProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.kill()
