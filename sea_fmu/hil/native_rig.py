"""The reference virtual rig in C: ``sea-fmu rig --native``.

``sea_fmu/hil/c/rig_posix.c`` serves the native plant model
(``sea_fmu/fmu/c/model/sea_plant_model.c``, the code of the native SeaPlant FMU)
through the rig library ``sea_rig.c`` (protocol v2: sessions bound to their peer,
session id, sequence window, HMAC-SHA256, watchdog, safe stop, as
:class:`~sea_fmu.hil.rig.VirtualRig`). It is a POSIX program (UDP sockets,
``poll``, ``clock_gettime``, ``clock_nanosleep``), compiled at first use with the
system C compiler (:func:`sea_fmu.fmu.build.c_compiler`, ``-O2 -std=c99``: the flags
of the native FMUs, so its plant steps are bit for bit those of the native
SeaPlant FMU) into ``<cache root>/<version>/rig/rig-<hash>``; the hash covers the
sources, the compiler and the flags, so a changed source or compiler gives a new
file and a program in use is never replaced.

The plant is the one :func:`~sea_fmu.hil.rig.rig_plant` builds (the same
parameters, checked by the same code); only the implementation differs. The
native plant's sensor noise has its own generator (xoshiro256**,
``sea_plant_model.h``): with noise on, the C rig gives the native SeaPlant FMU's
noise, not the Python plant's.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import signal
import socket
import subprocess
import tempfile
import threading
from pathlib import Path

from ..core.params import check_integer
from ..core.waiting import held_signals, run_process
from .protocol import HilError, _check_port, check_key, is_loopback
from .rig import RigPlant, RigReport, check_rig_timing

__all__ = ["NativeRigError", "NativeRig", "rig_program", "rig_command", "C_DIR", "CFLAGS",
           "LIBRARY_SOURCES"]

#: Folder of the portable C (package data ``sea_fmu/hil/c``).
C_DIR = Path(__file__).resolve().parent / "c"
#: What a firmware port compiles (see docs/hil_porting.md); headers beside them.
LIBRARY_SOURCES = ("sha256.c", "hil_protocol.c", "sea_rig.c")
_MODEL_DIR = C_DIR.parent.parent / "fmu" / "c" / "model"
_PROGRAM_SOURCES = (*(C_DIR / s for s in LIBRARY_SOURCES), C_DIR / "rig_posix.c",
                    _MODEL_DIR / "sea_plant_model.c")
_HEADERS = (C_DIR / "sha256.h", C_DIR / "hil_protocol.h", C_DIR / "sea_rig.h",
            C_DIR / "sea_digits.h", _MODEL_DIR / "sea_plant_model.h")
#: Compiler flags of the program: those of the native FMUs (``-O2 -std=c99``) and POSIX.
CFLAGS = ("-O2", "-std=c99", "-D_POSIX_C_SOURCE=200809L")
LIBS = ("-lm",)

_LOCK = threading.Lock()


class NativeRigError(HilError, RuntimeError):
    """The C rig cannot be built or started (no compiler, not POSIX, it failed to start)."""


def rig_program() -> Path:
    """The compiled reference rig, built first if needed.

    Raises
    ------
    NativeRigError
        If this is not a POSIX system, there is no C compiler, or compiling fails.
    """
    from sea_fmu.fmu.build import c_compiler, compiler_identity, default_cache_dir

    if os.name != "posix":
        raise NativeRigError("sea-fmu rig --native is a POSIX program (sockets, "
                             "clock_nanosleep); on Windows run the Python rig")
    cc = c_compiler()
    ident = compiler_identity(cc) if cc is not None else None
    if ident is None:
        raise NativeRigError("no C compiler for the native rig: $CC or cc is not on the "
                             "PATH or does not run (set CC or install cc)")
    h = hashlib.sha256(b"sea-fmu-rig/1")
    for path in (*_PROGRAM_SOURCES, *_HEADERS):
        h.update(path.name.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    h.update(ident.encode() + b"\0" + " ".join(CFLAGS + LIBS).encode())
    out_dir = default_cache_dir().parent / "rig"
    target = out_dir / f"rig-{h.hexdigest()[:16]}"
    with _LOCK:
        if target.is_file():
            return target
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise NativeRigError(f"cannot create {out_dir}: {exc.strerror or exc}") from None
        tmp = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        cmd = [*cc, *CFLAGS, "-I", str(C_DIR), "-I", str(_MODEL_DIR),
               *map(str, _PROGRAM_SOURCES), "-o", str(tmp), *LIBS]
        try:
            proc = run_process(cmd, timeout=600)
            if proc.returncode != 0:
                raise NativeRigError(f"compiling the native rig failed ({shlex.join(cmd)}): "
                                     f"{proc.stderr.strip()}")
            os.replace(tmp, target)
        except (OSError, subprocess.SubprocessError) as exc:
            raise NativeRigError(f"cannot compile the native rig: {exc}") from None
        finally:
            tmp.unlink(missing_ok=True)
    return target


def _address(host: str) -> str:
    try:
        return socket.gethostbyname(host)
    except OSError as exc:
        raise HilError(f"cannot resolve the rig's host {host!r}: {exc}") from None


def rig_command(built: RigPlant, *, host: str = "127.0.0.1", port: int = 0,
                key_file: str | os.PathLike | None = None, key: bytes | None = None,
                realtime: bool = False, timeout: float = 1.0, wait: float | None = 10.0,
                reply_delay: float = 0.0, reply_delay_every: int = 0, drop_every: int = 0,
                max_steps: int | None = None, sessions: int | None = None,
                report: str | os.PathLike | None = None) -> list[str]:
    """The command line of the C rig for these settings, checked as VirtualRig checks them.

    Parameters are those of :class:`~sea_fmu.hil.rig.VirtualRig`; ``key`` is the key
    already read from ``key_file`` (:func:`~sea_fmu.hil.protocol.load_key`): the program
    reads the file itself, so the key never appears on a command line. ``sessions``: exit
    after that many sessions (``None``: serve one after another until stopped, as
    ``sea-fmu rig``). ``report``: a JSON file the program writes when it ends (the
    :class:`~sea_fmu.hil.rig.RigReport` fields of the last session, and ``command``).

    Raises
    ------
    HilError
        A non-loopback host without a key, an unresolvable host, or a bad setting
        (named); :class:`NativeRigError` if the program cannot be built.
    """
    key = check_key(key)
    if (key is None) != (key_file is None):
        raise HilError("give the key file and the key read from it (load_key), or neither")
    if key is None and not is_loopback(host):
        raise HilError(f"{host!r} is not a loopback address: a rig binds other addresses "
                       "only with a pre-shared key (sea-fmu rig --key-file), which "
                       "authenticates every datagram")
    timeout, wait, reply_delay = check_rig_timing(timeout, wait, reply_delay)
    args = ["--host", _address(host), "--port", str(_check_port(port, allow_zero=True)),
            "--timeout", repr(timeout), "--wait", repr(0.0 if wait is None else wait),
            "--reply-delay", repr(reply_delay),
            "--reply-delay-every", str(check_integer("reply_delay_every", reply_delay_every,
                                                     minimum=0)),
            "--drop-every", str(check_integer("drop_every", drop_every, minimum=0))]
    if sessions is not None:
        args += ["--sessions", str(check_integer("sessions", sessions, minimum=1))]
    if max_steps is not None:
        args += ["--max-steps", str(check_integer("max_steps", max_steps, minimum=1))]
    if not realtime:
        args.append("--fast")
    if key_file is not None:
        args += ["--key-file", os.fspath(key_file)]
    if report is not None:
        args += ["--report", os.fspath(report)]
    for name, value in built.values.items():
        args += ["--param", f"{name}={float(value)!r}"]
    return [str(rig_program()), *args]


class NativeRig:
    """The C rig in a subprocess, like :class:`~sea_fmu.hil.rig.VirtualRig` started.

    ``NativeRig(built, port=0, ...)`` starts ``rig_posix`` with :func:`rig_command`'s
    arguments (one session by default, as a started VirtualRig served before sessions
    outlived a run) and waits for its "listening" line (bounded by ``start_timeout``);
    :attr:`port` is then the bound port. :meth:`join` waits for the session to end and
    returns its :class:`~sea_fmu.hil.rig.RigReport` (``command`` is the command held at
    the end); :meth:`stop` sends SIGINT (the operator's Ctrl-C).

    Raises
    ------
    NativeRigError
        If the program exits or stays silent instead of listening (its message quoted).
    """

    def __init__(self, built: RigPlant, *, start_timeout: float = 300.0, sessions: int = 1,
                 **settings):
        self._dir = tempfile.TemporaryDirectory(prefix="sea-fmu-rig-")
        self._report = Path(self._dir.name) / "report.json"
        self.proc: subprocess.Popen | None = None
        self.command = 0.0
        self.report = RigReport()
        self.output = ""
        try:
            cmd = rig_command(built, report=self._report, sessions=sessions, **settings)
            with held_signals():  # a Ctrl-C inside Popen is raised once self.proc is known
                self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE,
                                             stderr=subprocess.PIPE, text=True)
            line = self._first_line(start_timeout)
            try:
                self.port = int(line.split("udp://", 1)[1].split()[0].rsplit(":", 1)[1])
            except (IndexError, ValueError):
                raise NativeRigError(f"the native rig did not start: {line.strip()!r} "
                                     f"{self._stderr()}") from None
        except BaseException:  # a bad setting, no start, or Ctrl-C while it starts
            self.close()
            raise

    def _first_line(self, limit: float) -> str:
        got: list[str] = []
        reader = threading.Thread(target=lambda: got.append(self.proc.stdout.readline()),
                                  daemon=True)
        reader.start()
        reader.join(limit)
        return got[0] if got else ""

    def _stderr(self) -> str:
        """What the program wrote on stderr if it ends now (one that closed its output
        is given a few seconds to exit); ``""`` if it still runs, silent."""
        try:
            _, err = self.proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            return ""
        return err.strip()

    def stop(self) -> None:
        """Ask the rig to end (SIGINT, as Ctrl-C): it stops safely and writes its report."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)

    def join(self, timeout: float = 60.0) -> RigReport:
        """Wait (at most ``timeout`` s, then SIGINT) for the rig to end; return the report."""
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            out, err = self.proc.communicate(timeout=timeout)
        self.output = out + err
        try:
            data = json.loads(self._report.read_text())
        except (OSError, ValueError) as exc:
            raise NativeRigError(f"the native rig wrote no report ({exc}); exit "
                                 f"{self.proc.returncode}: {self.output.strip()}") from None
        self.command = float(data.pop("command"))
        self.report = RigReport(**{**data, "stopped": bool(data["stopped"])})
        return self.report

    def close(self) -> None:
        """Stop the rig if it still runs, reap it and remove its folder."""
        if self.proc is None:
            self._dir.cleanup()
            return
        if self.proc.poll() is None:
            self.stop()
            try:
                self.proc.communicate(timeout=60.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.communicate()
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None and not stream.closed:
                stream.close()
        self._dir.cleanup()

    def __enter__(self) -> NativeRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

