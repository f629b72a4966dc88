"""The master's step loop in compiled code, for runs whose every instance is a native FMU.

:class:`~sea_fmu.cosim.master.Master` steps a run in (generated) Python: about
7 us of master work per macro step, so with the native C FMUs the master, not
the FMUs, sets the pace. Here the same run is stepped by ``cloop_src/cloop.c``,
a C loop over the FMUs' shared libraries with no Python per step, and with the
master's semantics: the same set-up sequence, coupling, connections (``u =
factor * y + offset``), sources (sampled on the whole grid beforehand, as the
master does), recording, status and NaN/inf checks, and error messages
(instance, variable, time) word for word. :func:`compiled_plan` works out the
plan from a :class:`~sea_fmu.cosim.master.Master` (or :func:`build_plan` from
the arguments a Master takes), :func:`run_compiled` runs it.

Only runs whose every instance is a native FMU of :mod:`sea_fmu.fmu.native` are
accepted: those are the FMUs whose behaviour under this loop the tests compare
with the Python master; anything else raises :class:`CompiledLoopUnsupported`,
and the caller runs the Python master instead. The same exception says when the
loop cannot be built (no C compiler, a platform without ``dlopen``).

The loop is compiled at first use with the system C compiler (``$CC`` or
``cc``, as :func:`sea_fmu.fmu.build.c_compiler` finds it), ``-O2 -std=c99
-ffp-contract=off`` (no fused multiply-add: the same rounding as Python), into
``<cache root>/<version>/cloop/cloop-<hash>.so``; the hash covers the source,
the FMI headers, the compiler and the flags, so a changed source or compiler
gives a new file and a file in use is never replaced.

Differences from the master
---------------------------
* Both run the same checked :class:`~sea_fmu.cosim.plan.RunPlan` (the master's
  ``plan``), so what needs no FMU (an unknown variable, a source that is not
  finite) was refused before either starts; a value that cannot be converted is
  raised at the point of the run where the master raises it, after the same FMI
  calls, with the same text.
* Ctrl-C and SIGTERM are deferred as in the master, to the end of the current
  chunk of steps (at most ``CHUNK_STEPS`` steps, a few milliseconds) instead of
  the end of the current step; ``progress`` is called once per chunk. A native FMU
  that waits inside a step (the SeaPlantBridge) sees the signal within one 0.1 s
  slice on the socket the deferral names (:func:`sea_fmu.cosim.interrupt.deferred`),
  fails that step after its STOP, and the run ends as interrupted.
* Messages are cut at 16 KiB (a logged message at 2 KiB, as fmpy's logger does).
* Paced to the wall clock (``pacing``: ``sea-fmu run --realtime``), in C
  (``cloop_src/pace.c``, :class:`CPacer`), where the master's runs use the Python
  :class:`~sea_fmu.cosim.realtime.Pacer`: a call into the loop lasts about 0.1 s and
  ends right after a step's work, with that step's wait left for the next call, so
  what Python does between two calls happens in the step's slack; the record is handed
  to the sink by a thread of its own.

Examples
--------
>>> from sea_fmu.cosim.master import Master                     # doctest: +SKIP
>>> master = Master(instances, connections, sources, record, 0.0, 5.0, 1e-3)  # doctest: +SKIP
>>> plan = compiled_plan(master)   # or CompiledLoopUnsupported: use master.run()  # doctest: +SKIP
>>> time, record = run_compiled(plan)                          # doctest: +SKIP
>>> data = plan.to_structured(time, record)   # what master.run() returns  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import math
import os
import shlex
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from ctypes import POINTER, byref, c_char, c_char_p, c_double, c_int, c_longlong, c_uint, c_void_p
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.sources import Source
from sea_fmu.core.waiting import run_process
from sea_fmu.cosim import fmi, record
from sea_fmu.cosim.interrupt import deferred
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.plan import Connection, InstanceConfig, SimulationError

__all__ = ["CompiledLoopUnsupported", "CompiledPlan", "compiled_plan", "build_plan",
           "run_compiled", "run_as_master", "loop_library_path", "CFLAGS", "CHUNK_STEPS"]

#: Compiler flags of the loop (the compiler is ``$CC`` or ``cc``).
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-pedantic",
          "-ffp-contract=off")
LIBS = ("-ldl", "-lm")
#: Steps per call into the loop when nobody asked for progress (Ctrl-C is acted on
#: between two calls).
CHUNK_STEPS = 1 << 16

_ABI = 2
_MESSAGE_SIZE = 16384
#: Marks a native FMU (sea_fmu.fmu.builder makes them all) in its modelDescription.xml.
_NATIVE_TOOL = "(sea_fmu.fmu.builder)"

# operations of the set-up program (cloop.c)
_CHECK_LOGGED, _SET_REAL, _SET_INTEGER, _SET_BOOLEAN, _SET_STRING = 0, 1, 2, 3, 4
_SETUP_ENTER, _EXIT, _FAIL, _INSTANTIATE = 5, 6, 7, 8
# return codes
_OK, _SIMULATION_ERROR, _PLAN_OP_ERROR, _BAD_PLAN, _NO_MEMORY = 0, 1, 2, 3, 4
_REALTIME_ERROR = 5
#: Longest wait of one paced call into the loop [s] (``WAIT_SLICE``: a signal is acted on
#: within it).
_PACE_SLICE = 0.1


class CompiledLoopUnsupported(SeaFmuError, NotImplementedError):
    """The compiled loop cannot run this (run the Python master instead).

    Attributes
    ----------
    reasons : list of str
        Why, one line per instance or problem.
    """

    def __init__(self, reasons: Sequence[str]):
        self.reasons = list(reasons)
        super().__init__("the compiled loop cannot run this: " + "; ".join(self.reasons))


# ----------------------------------------------------------------------------- C types


def _ptr(ctype):
    return POINTER(ctype)


class _CInstance(ctypes.Structure):
    _fields_ = [
        ("library", c_char_p), ("model_identifier", c_char_p), ("guid", c_char_p),
        ("resource_uri", c_char_p), ("name", c_char_p),
        ("n_vars", c_int), ("var_names", _ptr(c_char_p)),
        ("n_out", c_int), ("out_vr", _ptr(c_uint)), ("out_var", _ptr(c_int)), ("out_slot", c_int),
        ("n_xr", c_int), ("xr_vr", _ptr(c_uint)), ("xr_var", _ptr(c_int)), ("xr_slot", c_int),
        ("n_xi", c_int), ("xi_vr", _ptr(c_uint)), ("xi_slot", _ptr(c_int)),
        ("n_xb", c_int), ("xb_vr", _ptr(c_uint)), ("xb_slot", _ptr(c_int)),
        ("n_in", c_int), ("in_vr", _ptr(c_uint)), ("in_var", _ptr(c_int)), ("in_slot", c_int),
        ("in_src_slot", _ptr(c_int)), ("in_factor", _ptr(c_double)),
        ("in_offset", _ptr(c_double)), ("in_apply", _ptr(c_int)), ("in_source", _ptr(c_int)),
        ("in_why", _ptr(c_char_p)),
    ]


class _COp(ctypes.Structure):
    _fields_ = [("op", c_int), ("inst", c_int), ("vr", c_uint), ("var", c_int),
                ("real", c_double), ("integer", c_int), ("text", c_char_p),
                ("string", c_char_p)]


class _CPlan(ctypes.Structure):
    _fields_ = [
        ("abi", c_int), ("n_inst", c_int), ("inst", _ptr(_CInstance)),
        ("n_ops", c_int), ("ops", _ptr(_COp)),
        ("t0", c_double), ("h", c_double), ("n_steps", c_longlong), ("record_every", c_longlong),
        ("jacobi", c_int), ("order", _ptr(c_int)), ("width", c_int), ("out_width", c_int),
        ("n_src", c_int), ("src", _ptr(_ptr(c_double))),
        ("n_rec", c_int), ("rec_slot", _ptr(c_int)), ("rows", _ptr(c_double)),
        ("h_text", c_char_p),
    ]


class _CError(ctypes.Structure):
    _fields_ = [("code", c_int), ("inst", c_int), ("var", c_int), ("op", c_int),
                ("time", c_double), ("message", c_char * _MESSAGE_SIZE)]


def _array(ctype, values):
    values = list(values)
    return (ctype * max(1, len(values)))(*values)


# ----------------------------------------------------------------------------- building


def loop_source_dir() -> Path:
    """Folder of ``cloop.c`` (package data ``sea_fmu/cosim/cloop_src``)."""
    return Path(__file__).resolve().parent / "cloop_src"


_LIB: Any = None
_LIB_LOCK = threading.Lock()


def loop_library_path() -> Path:
    """The compiled loop's shared library, built first if needed.

    Raises
    ------
    CompiledLoopUnsupported
        If there is no C compiler, the platform has no ``dlopen`` or compiling fails.
    """
    from sea_fmu.fmu.build import c_compiler, compiler_identity, default_cache_dir
    from sea_fmu.fmu.native import NativeBuildError, header_dir, platform_folder

    if sys.platform == "win32":
        raise CompiledLoopUnsupported(["the compiled loop needs dlopen (not on Windows)"])
    cc = c_compiler()
    ident = compiler_identity(cc) if cc is not None else None
    if ident is None:
        raise CompiledLoopUnsupported(["no C compiler: $CC or cc is not on the PATH or does "
                                       "not run (set CC or install cc)"])
    try:
        _, suffix = platform_folder()
        headers = header_dir("2.0")
    except NativeBuildError as exc:
        raise CompiledLoopUnsupported([str(exc)]) from None
    source = loop_source_dir() / "cloop.c"
    h = hashlib.sha256(b"sea-fmu-cloop/1")
    for part in (source.read_bytes(), (loop_source_dir() / "pace.c").read_bytes(),
                 (headers / "fmi2FunctionTypes.h").read_bytes(),
                 (headers / "fmi2TypesPlatform.h").read_bytes(),
                 ident.encode(), " ".join(CFLAGS + LIBS).encode()):
        h.update(hashlib.sha256(part).digest())
    out_dir = default_cache_dir().parent / "cloop"
    target = out_dir / f"cloop-{h.hexdigest()[:16]}{suffix}"
    if target.is_file():
        return target
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CompiledLoopUnsupported([f"cannot create {out_dir}: {exc.strerror or exc}"]) \
            from None
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    cmd = [*cc, *CFLAGS, "-I", str(headers), str(source), "-o", str(tmp), *LIBS]
    try:
        proc = run_process(cmd, timeout=300)
        if proc.returncode != 0:
            raise CompiledLoopUnsupported([f"compiling the loop failed ({shlex.join(cmd)}): "
                                           f"{proc.stderr.strip()}"])
        os.replace(tmp, target)
    except (OSError, subprocess.SubprocessError) as exc:
        raise CompiledLoopUnsupported([f"cannot compile the loop: {exc}"]) from None
    finally:
        tmp.unlink(missing_ok=True)
    return target


def _library():
    """The loaded loop library (built and loaded once per process)."""
    global _LIB
    with _LIB_LOCK:
        if _LIB is None:
            lib = ctypes.CDLL(str(loop_library_path()))
            lib.cloop_abi.restype = c_int
            lib.cloop_abi.argtypes = []
            if lib.cloop_abi() != _ABI:  # pragma: no cover - a stale build under the same hash
                raise CompiledLoopUnsupported([f"the loop library has ABI {lib.cloop_abi()}, "
                                               f"this module needs {_ABI}"])
            lib.cloop_new.restype = c_void_p
            lib.cloop_new.argtypes = [POINTER(_CPlan), POINTER(_CError)]
            for name in ("cloop_init", "cloop_finish"):
                getattr(lib, name).restype = c_int
                getattr(lib, name).argtypes = [c_void_p, POINTER(_CError)]
            lib.cloop_step.restype = c_int
            lib.cloop_step.argtypes = [c_void_p, c_longlong, POINTER(c_longlong),
                                       POINTER(_CError)]
            lib.cloop_set_chunk.restype = c_int
            lib.cloop_set_chunk.argtypes = [c_void_p, _ptr(c_double), c_longlong,
                                            POINTER(_CError)]
            lib.cloop_log_size.restype = c_longlong
            lib.cloop_log_size.argtypes = [c_void_p]
            lib.cloop_log_entry.restype = c_int
            lib.cloop_log_entry.argtypes = [c_void_p, c_longlong, POINTER(c_int),
                                            POINTER(c_int), POINTER(c_char_p),
                                            POINTER(c_char_p)]
            for name in ("cloop_shutdown", "cloop_free"):
                getattr(lib, name).restype = None
                getattr(lib, name).argtypes = [c_void_p]
            _declare_pacer(lib)
            _LIB = lib
        return _LIB


# ----------------------------------------------------------------------------- pacing


class _CPaceConfig(ctypes.Structure):
    _fields_ = [("step", c_double), ("budget", c_longlong), ("window", c_longlong),
                ("rt_priority", c_int), ("signal_fd", c_int), ("slice", c_double)]


class _CPaceStats(ctypes.Structure):
    _fields_ = [("steps", c_longlong), ("overruns", c_longlong), ("p50", c_double),
                ("p99", c_double), ("p999", c_double), ("max", c_double),
                ("max_step", c_longlong), ("exceeded", c_int), ("failed_step", c_longlong),
                ("failed_late", c_double), ("failed_span", c_longlong)]


def _declare_pacer(lib) -> None:
    lib.cloop_pacer_new.restype = c_void_p
    lib.cloop_pacer_new.argtypes = [POINTER(_CPaceConfig)]
    lib.cloop_pacer_start.restype = c_int
    lib.cloop_pacer_start.argtypes = [c_void_p, c_char_p, ctypes.c_size_t]
    lib.cloop_pacer_record.restype = c_int
    lib.cloop_pacer_record.argtypes = [c_void_p, c_longlong, c_int]
    lib.cloop_pacer_pending.restype = c_int
    lib.cloop_pacer_pending.argtypes = [c_void_p]
    lib.cloop_pacer_stats.restype = None
    lib.cloop_pacer_stats.argtypes = [c_void_p, POINTER(_CPaceStats)]
    for name in ("cloop_pacer_stop", "cloop_pacer_free"):
        getattr(lib, name).restype = None
        getattr(lib, name).argtypes = [c_void_p]
    lib.cloop_attach_pacer.restype = c_int
    lib.cloop_attach_pacer.argtypes = [c_void_p, c_void_p]


class CPacer:
    """The compiled loop's pacer (``cloop_src/pace.c``): histogram and overrun budget.

    :func:`run_compiled` makes one per paced run; tests make one to feed it lateness
    (:meth:`record`) without a clock. Freed by :meth:`close` (or when collected).

    Parameters
    ----------
    step : float
        Communication step [s].
    pacing : sea_fmu.cosim.realtime.Pacing
        Budget, window and real-time priority.
    signal_fd : int
        A descriptor that is readable once a signal arrived (-1: none).
    """

    def __init__(self, step: float, pacing: Any, signal_fd: int = -1):
        self._lib = _library()
        self.step, self.pacing = float(step), pacing
        cfg = _CPaceConfig(step, min(pacing.budget, pacing.window), pacing.window,
                           pacing.rt_priority, signal_fd, _PACE_SLICE)
        self._p = self._lib.cloop_pacer_new(byref(cfg))
        if not self._p:
            raise ValueError(f"the C pacer refused step {step!r} s, budget "
                             f"{pacing.budget!r} in {pacing.window!r} steps")
        self.scheduling = "not started"

    def start(self) -> str:
        """Ask for the scheduling (the deadlines count from the first paced call of the
        loop); returns what it got (``"SCHED_FIFO 80, memory locked"``, ...)."""
        buf = ctypes.create_string_buffer(200)
        self._lib.cloop_pacer_start(self._p, buf, len(buf))
        self.scheduling = buf.value.decode("ascii", "replace")
        return self.scheduling

    def record(self, late: float, overrun: bool) -> bool:
        """Account for one step's lateness [s]; True when that broke the budget."""
        return bool(self._lib.cloop_pacer_record(self._p, round(late * 1e9), int(overrun)))

    @property
    def pending(self) -> bool:
        """A wait for a deadline is still to be done (call the loop again)."""
        return bool(self._lib.cloop_pacer_pending(self._p))

    def stats(self) -> dict[str, Any]:
        """The figures (:func:`sea_fmu.cosim.realtime.figures_dict`)."""
        from sea_fmu.cosim.realtime import figures_dict

        s = _CPaceStats()
        self._lib.cloop_pacer_stats(self._p, byref(s))
        failed = None
        if s.exceeded:
            failed = {"step": s.failed_step + 1, "time": (s.failed_step + 1) * self.step,
                      "lateness": s.failed_late, "span": s.failed_span}
        return figures_dict("C", self.scheduling, s.steps, s.overruns,
                            (s.p50, s.p99, s.p999, s.max), self.pacing.budget,
                            self.pacing.window, 1e-6, failed)

    def error(self):
        """The :class:`~sea_fmu.cosim.realtime.RealtimeError` of a broken budget."""
        from sea_fmu.cosim.realtime import RealtimeError, budget_message

        f = self.stats()
        fail = f["failed"]
        return RealtimeError(budget_message(fail["step"], self.step, fail["lateness"],
                                            fail["span"], self.pacing.budget,
                                            self.pacing.window), f)

    def stop(self) -> None:
        """Give the scheduling back (policy, memory lock, timer slack)."""
        if self._p:
            self._lib.cloop_pacer_stop(self._p)

    def close(self) -> None:
        if self._p:
            self._lib.cloop_pacer_free(self._p)
            self._p = None

    def __del__(self):
        self.close()


class _PacedRun:
    """The paced part of :func:`run_compiled`: the pacer attached to the run, the
    status lines, the figures handed to the :class:`~sea_fmu.cosim.realtime.Pacing`."""

    def __init__(self, lib, plan: CompiledPlan, pacing: Any):
        self.lib, self.pacing, self.plan = lib, pacing, plan
        fd = os.environ.get("SEA_FMU_SIGNAL_FD", "")
        self.pacer = CPacer(plan.h, pacing, int(fd) if fd.isdigit() else -1)
        self.next_status = math.inf

    def start(self, run) -> None:
        how = self.pacer.start()
        if self.lib.cloop_attach_pacer(run, self.pacer._p) != _OK:  # pragma: no cover
            raise RuntimeError("the compiled loop refused its pacer")
        if self.pacing.status is not None:
            self.pacing.status(f"realtime: C pacer, {how}")
            self.next_status = time.monotonic() + self.pacing.status_every

    def pending(self) -> bool:
        return self.pacer.pending

    def check(self, code: int) -> int:
        """The loop's return code; the RealtimeError of a broken budget raised."""
        if code == _REALTIME_ERROR:
            raise self.pacer.error()
        return code

    def tick(self) -> None:
        """Between two calls: the status line when it is due."""
        now = time.monotonic()
        if now >= self.next_status:
            from sea_fmu.cosim.realtime import status_line

            self.next_status = now + self.pacing.status_every
            self.pacing.status(status_line(self.pacer.stats(), self.plan.n_steps, self.plan.h))

    def close(self) -> None:
        self.pacer.stop()
        self.pacing.figures = self.pacer.stats()
        self.pacer.close()


class _Unpaced:
    """:class:`_PacedRun`'s interface for a run that is not paced."""

    def start(self, run) -> None:
        pass

    def pending(self) -> bool:
        return False

    def check(self, code: int) -> int:
        return code

    def tick(self) -> None:
        pass

    def close(self) -> None:
        pass


# ----------------------------------------------------------------------------- the plan


class _Stop(Exception):
    """The set-up program ends here: the master raises at this point."""


class CompiledPlan:
    """Everything the compiled loop needs for one run (build it with :func:`compiled_plan`).

    Attributes
    ----------
    names : list of str
        Instance names, in declaration order.
    columns : list of (str, str)
        The recorded ``(instance, variable)``, in record order.
    t0, h : float
        Start time and step [s].
    n_steps, record_every : int
        Steps of the run and steps between recorded rows.
    coupling : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    order : list of str
        Stepping order.
    """

    def __init__(self) -> None:
        self.names: list[str] = []
        self.columns: list[tuple[str, str]] = []
        self.t0 = 0.0
        self.h = 0.0
        self.n_steps = 0
        self.record_every = 1
        self.coupling = "gauss-seidel"
        self.order: list[str] = []
        self._var_names: list[list[str]] = []
        self._ops: list[dict[str, Any]] = []
        self._failures: dict[int, BaseException] = {}
        self._keep: list[Any] = []
        self._src_arrays: list[Any] = []
        self._c: _CPlan | None = None
        #: ``(instance, parameter, index of its operation, its variable)`` of every
        #: parameter the set-up program sets (:meth:`with_parameters`).
        self._parameter_ops: list[tuple[str, str, int, Any]] = []
        self._libraries: list[Path] = []
        self._derived: dict[str, Any] | None = None

    @property
    def n_rows(self) -> int:
        """Rows of the record (the row at ``t0`` included)."""
        return self.n_steps // self.record_every + 1

    def to_structured(self, time: np.ndarray, record: np.ndarray) -> np.ndarray:
        """The record as :meth:`Master.run <sea_fmu.cosim.master.Master.run>` returns it.

        Parameters
        ----------
        time : numpy.ndarray
            The times of the rows [s] (as :func:`run_compiled` returns them).
        record : numpy.ndarray
            ``(rows, columns)`` values.

        Returns
        -------
        numpy.ndarray
            Structured array, field ``time`` first, then ``"inst.var"``.
        """
        dtype = [("time", "f8")] + [(f"{i}.{v}", "f8") for i, v in self.columns]
        out = np.empty(len(time), dtype=dtype)
        out["time"] = time
        for j, (i, v) in enumerate(self.columns):
            out[f"{i}.{v}"] = record[:, j]
        return out

    def with_parameters(self, parameters: Mapping[str, Mapping[str, Any]]
                        ) -> CompiledPlan | None:
        """The plan of the same run with other parameter values (a sweep's samples).

        ``parameters`` is ``instance -> {name: value}``, what a master of the run would
        set (its instances' ``parameters``): the same names, in the same order, as this
        plan's master set, other values. The plan returned is the one
        :func:`compiled_plan` makes of that master, without making it: the same set-up
        program with those values, the rest (instances, wiring, record) shared with this
        plan. Two things are done once here instead of at every run:

        * the sources are sampled on the whole grid, in the pieces an unpaced run
          reads them in (the same numbers; a grid of at most :data:`CHUNK_STEPS` steps,
          a longer one is read as it runs);
        * the FMUs' shared libraries are loaded and stay loaded (each run still
          instantiates its FMUs afresh; the loop's ``dlopen`` then finds them loaded
          instead of loading and unloading them: a third of a short run's set-up).

        So run such a plan without progress or pacing (the sources were read as an
        unpaced run reads them).

        Returns
        -------
        CompiledPlan or None
            ``None`` when this plan does not end in a run (its set-up fails), the names
            differ from its own, or a value cannot be converted as its variable takes it:
            make that run's plan from its master then (:func:`compiled_plan`), which
            fails where the master fails, with its words.
        """
        if self._failures or self._c is None:
            return None
        given = [(inst, name) for inst, values in parameters.items() for name in values]
        mine = [(i, n) for i, n, _, _ in self._parameter_ops]
        if sorted(given) != sorted(mine) or any(
                list(parameters.get(inst, {})) != [n for i, n in mine if i == inst]
                for inst in self.names):
            return None
        program = list(self._ops)
        for inst, name, k, var in self._parameter_ops:
            try:
                d = _set_operation(var, parameters[inst][name])
            except Exception:  # the master's error is compiled_plan's to raise
                return None
            if d is None:
                return None
            program[k] = {**program[k], **d}
        shared = self._shared()
        plan = CompiledPlan.__new__(CompiledPlan)
        plan.__dict__.update(self.__dict__)
        plan._ops, plan._failures = program, {}
        c = _CPlan.from_buffer_copy(self._c)  # the pointers of this plan's arrays
        c.n_ops, c.ops = len(program), _c_ops(program)
        arrays = shared["sources"]
        c.src = _array(_ptr(c_double), [a.ctypes.data_as(_ptr(c_double))
                                        if isinstance(a, np.ndarray) else None for a in arrays])
        c.rows = None
        plan._src_arrays = [a if isinstance(a, np.ndarray) else
                            record.GridSignal(a.ref, a.source, a.t0, a.h, a.n_steps)
                            for a in arrays]
        plan._keep = [self._c, self._keep, arrays, shared["libraries"]]
        plan._c = c
        return plan

    def _shared(self) -> dict[str, Any]:
        """What :meth:`with_parameters` shares among its plans (made at its first call)."""
        if self._derived is None:
            n = self.n_steps
            chunk = _unpaced_chunk(self)
            sources = [_sampled_as_read(a, n, chunk) if n < CHUNK_STEPS else a
                       for a in self._src_arrays]
            libraries = []
            for lib in self._libraries:
                try:
                    libraries.append(ctypes.CDLL(str(lib)))
                except OSError:  # the loop's own dlopen says why, at the run
                    pass
            self._derived = {"sources": sources, "libraries": libraries}
        return self._derived


def build_plan(instances: Sequence[InstanceConfig], connections: Sequence[Connection] = (),
               sources: Mapping[tuple[str, str], Source] | None = None,
               record: Sequence[tuple[str, str]] | None = None,
               start: float = 0.0, stop: float = 1.0, step: float = 1e-3,
               output_interval: float | None = None, coupling: str = "gauss-seidel",
               order: Sequence[str] | None = None) -> CompiledPlan:
    """The plan of the run a :class:`~sea_fmu.cosim.master.Master` with these arguments makes.

    The arguments are those of :class:`~sea_fmu.cosim.master.Master` (which checks them
    and derives the Gauss-Seidel order); see :func:`compiled_plan`.

    Raises
    ------
    SimulationError
        On inconsistent settings, as the Master does.
    CompiledLoopUnsupported
        If an instance is not a native FMU.
    """
    return compiled_plan(Master(instances, connections, sources, record, start, stop, step,
                                output_interval, coupling, order))


def compiled_plan(master: Master) -> CompiledPlan:
    """The plan of ``master``'s run for :func:`run_compiled`.

    Nothing is instantiated: the FMUs are read (extracted once per process, as the
    master does) and the sources are sampled on the grid.

    Parameters
    ----------
    master : Master
        A master, as constructed (its checks done, its order derived); not run.

    Returns
    -------
    CompiledPlan

    Raises
    ------
    CompiledLoopUnsupported
        If an instance is a Model Exchange or FMI 3.0 FMU, is not a native FMU of
        :mod:`sea_fmu.fmu.native` (or cannot be read: the master then reports why), or
        its binary for this platform is missing.
    """
    reasons = [] if master.instances else ["the run has no instances"]
    read = []
    for inst in master.instances:
        cfg = inst.cfg
        try:
            info = fmi.model_info(cfg.path)  # as it is now, as the master instantiates it
        except fmi.FmuReadError as exc:
            reasons.append(f"instance {cfg.name!r}: {exc}")
            continue
        md = info.description
        tool = md.generationTool or ""
        if fmi.is_model_exchange(info):
            reasons.append(f"instance {cfg.name!r}: {cfg.path} is a Model Exchange FMU "
                           f"(the compiled loop steps co-simulation FMUs only; the Python "
                           f"master integrates it)")
            continue
        if md.fmiVersion != "2.0":
            reasons.append(f"instance {cfg.name!r}: {cfg.path} is an FMI {md.fmiVersion} "
                           f"FMU (the compiled loop calls the FMI 2.0 API; the Python "
                           f"master steps it)")
            continue
        if not (tool.startswith("sea-fmu ") and tool.endswith(_NATIVE_TOOL)):
            reasons.append(f"instance {cfg.name!r}: {cfg.path} is not a native sea-fmu FMU "
                           f"(generated by {tool or 'an unnamed tool'})")
            continue
        try:
            folder = fmi.extract(cfg.path)
        except fmi.FmuReadError as exc:
            reasons.append(f"instance {cfg.name!r}: {exc}")
            continue
        lib = fmi.platform_library(info)
        if not lib.is_file():
            reasons.append(f"instance {cfg.name!r}: {cfg.path} has no binary for "
                           f"{fmi.platform_name()} ({lib.name})")
            continue
        read.append((cfg, folder, md, lib))
    if reasons:
        raise CompiledLoopUnsupported(reasons)
    return _Builder(master, read).plan


def _set_operation(v, value: Any) -> dict[str, Any] | None:
    """The set-up operation that sets variable ``v`` to ``value`` as the master's
    ``fmi2Set*`` call takes it (``None``: a type no call sets); the conversion's
    ``TypeError``/``ValueError`` (or what else it raises) as the master meets it."""
    if v.type == "Real":
        return {"op": _SET_REAL, "real": (c_double * 1)(*[float(value)])[0],
                "text": f"setting it to {value!r}: fmi2SetReal"}
    if v.type in ("Integer", "Enumeration"):
        return {"op": _SET_INTEGER, "integer": (c_int * 1)(*[int(value)])[0],
                "text": f"setting it to {value!r}: fmi2SetInteger"}
    if v.type == "Boolean":
        return {"op": _SET_BOOLEAN, "integer": (c_int * 1)(*[bool(value)])[0],
                "text": f"setting it to {value!r}: fmi2SetBoolean"}
    if v.type == "String":
        return {"op": _SET_STRING, "string": str(value).encode("utf-8"),
                "text": f"setting it to {value!r}: fmi2SetString"}
    return None


def _c_ops(program: list[dict[str, Any]]):
    """The set-up program as the loop's array of operations."""
    ops = (_COp * max(1, len(program)))()
    for k, d in enumerate(program):
        o = ops[k]
        o.op, o.inst = d["op"], d["inst"]
        o.vr, o.var = d.get("vr", 0), d.get("var", -1)
        o.real, o.integer = d.get("real", 0.0), d.get("integer", 0)
        o.text = d["text"].encode("utf-8") if "text" in d else None
        o.string = d.get("string")
    return ops


def _unpaced_chunk(plan: CompiledPlan) -> int:
    """Steps per call into the loop of a run without progress or pacing (at most
    :data:`CHUNK_STEPS`, and at most the rows of one hand-over)."""
    cap_rows = min(record.CHUNK_ROWS, plan.n_rows)
    return max(1, min(CHUNK_STEPS, cap_rows * plan.record_every))


def _sampled_as_read(values, n_steps: int, chunk: int) -> np.ndarray:
    """A source's values on the whole grid, sampled in the pieces an unpaced run reads
    them in (:class:`_CSources`, calls of ``chunk`` steps): the same calls, so the same
    numbers, for a noise source too (its draws in order)."""
    if not isinstance(values, record.GridSignal):
        return np.asarray(values, dtype=np.float64)
    signal = record.GridSignal(values.ref, values.source, values.t0, values.h,
                               values.n_steps)
    parts, have, first = [], 0, 0
    while True:
        stop = min(n_steps, first + chunk) + 1
        if stop > have:
            parts.append(signal.chunk(have, stop))
            have = stop
        if first >= n_steps:
            break
        first = min(n_steps, first + chunk)
    out = np.concatenate(parts) if len(parts) > 1 else parts[0]
    out.flags.writeable = False
    return out


class _Builder:
    """Mirrors Master._run and _Layout, emitting the set-up program and the layout."""

    def __init__(self, master: Master, read):
        self.m = master
        self.plan = p = CompiledPlan()
        p.names = [i.name for i in master.instances]
        p.t0, p.h, p.n_steps, p.record_every = master.t0, master.h, master.n_steps, \
            master.record_every
        p.coupling, p.order = master.coupling, list(master.order)
        self.cfgs = {cfg.name: cfg for cfg, *_ in read}
        self.read = read
        self.vars = {cfg.name: {v.name: v for v in md.modelVariables} for cfg, _, md, _ in read}
        self.mds = {cfg.name: md for cfg, _, md, _ in read}
        self.index_of = {n: i for i, n in enumerate(p.names)}
        p._var_names = [[v.name for v in md.modelVariables] for _, _, md, _ in read]
        self.var_index = [{n: k for k, n in enumerate(names)} for names in p._var_names]
        self.src_values: dict[tuple[str, str], np.ndarray] = {}
        self.layout: dict[str, Any] | None = None
        try:
            self._program()
            self.layout = self._layout()
        except _Stop:
            pass
        self._to_c()

    # -- the set-up program ----------------------------------------------------------
    def op(self, kind: int, inst: str | None = None, **kw) -> None:
        d = {"op": kind, "inst": -1 if inst is None else self.index_of[inst]}
        d.update(kw)
        self.plan._ops.append(d)

    def fail(self, exc: BaseException):
        self.plan._failures[len(self.plan._ops)] = exc
        self.op(_FAIL)
        raise _Stop

    def var(self, inst: str, name: str):
        v = self.vars[inst].get(name)
        if v is None:
            self.fail(SimulationError(f"no such variable in {self.cfgs[inst].path.name}", inst,
                                      name, self.m.t0))
        return v

    def _program(self) -> None:
        m = self.m
        for name in self.plan.names:
            self.op(_INSTANTIATE, name)
        self.op(_CHECK_LOGGED)
        # the plan's sources: sampled on the grid, finite, each on a Real input
        self.src_values = dict(m.sources)
        for inst in m.instances:
            for name, value in inst.cfg.parameters.items():
                self.plan._parameter_ops.append((inst.name, name, len(self.plan._ops),
                                                 self.vars[inst.name].get(name)))
                self.set_value(inst.name, name, value)
        driven_by_conn = {c.dst for c in m.connections}
        for ref, vals in self.src_values.items():
            if ref not in driven_by_conn:
                self.set_value(ref[0], ref[1], record.first_value(vals))
        self.op(_CHECK_LOGGED)
        for name in self.plan.names:
            self.op(_SETUP_ENTER, name)
        for name in self.plan.names:
            self.op(_EXIT, name)
        self.op(_CHECK_LOGGED)

    def set_value(self, inst: str, name: str, value: Any) -> None:
        """Master._set_value: the FMI call as an operation, or the error it would raise."""
        v = self.var(inst, name)
        t0 = self.m.t0
        try:
            d = _set_operation(v, value)
        except (TypeError, ValueError) as exc:
            self.fail(SimulationError(f"cannot set it to {value!r}: {exc}", inst, name, t0))
        except Exception as exc:  # what the master lets through (e.g. int(inf)), at this point
            self.fail(exc)
        if d is None:
            self.fail(SimulationError(f"cannot set a {v.type} variable", inst, name, t0))
        self.op(d.pop("op"), inst, **d, vr=v.valueReference,
                var=self.var_index[self.index_of[inst]][name])

    # -- the layout (Master's _Layout) -----------------------------------------------
    def _layout(self) -> dict[str, Any]:
        # the plan is checked: Real outputs to Real inputs, recordable columns
        m = self.m
        names = self.plan.names
        by_dst = {c.dst: c for c in m.connections}
        conn_out: dict[str, list[str]] = {n: [] for n in names}
        for c in m.connections:
            if c.src[1] not in conn_out[c.src[0]]:
                conn_out[c.src[0]].append(c.src[1])
        columns = list(m.record)
        rec_by: dict[str, list[str]] = {n: [] for n in names}
        for inst_name, var in columns:
            rec_by[inst_name].append(var)
        driven: dict[str, list[str]] = {n: [] for n in names}
        for ref in list(by_dst) + list(self.src_values):
            if ref[1] not in driven[ref[0]]:
                driven[ref[0]].append(ref[1])
        every: dict[str, list[str]] = {}
        extras: dict[str, list[str]] = {}
        rank = {"Real": 0, "Integer": 1, "Enumeration": 1, "Boolean": 2}
        for n in names:
            outs = list(conn_out[n])
            for v in self.mds[n].modelVariables:
                if v.causality == "output" and v.type == "Real" and v.name not in outs:
                    outs.append(v.name)
            every[n] = outs
            ex = [x for x in rec_by[n] if x not in outs and x not in driven[n]]
            extras[n] = sorted(ex, key=lambda x, n=n: rank[self.vars[n][x].type])
        index: dict[tuple[str, str], int] = {}
        starts: dict[str, dict[str, int]] = {n: {} for n in names}
        pos = 0
        for n in names:
            starts[n]["out"] = pos
            for x in every[n]:
                index[(n, x)] = pos
                pos += 1
        for n in names:
            starts[n]["extra"] = pos
            for x in extras[n]:
                index[(n, x)] = pos
                pos += 1
        out_width = pos
        for n in names:
            starts[n]["in"] = pos
            for x in driven[n]:
                index[(n, x)] = pos
                pos += 1
        self.plan.columns = [tuple(c) for c in columns]
        return {"by_dst": by_dst, "every": every, "extras": extras, "driven": driven,
                "index": index, "starts": starts, "out_width": out_width,
                "width": max(pos, 1), "columns": columns}

    # -- the C structures ----------------------------------------------------------------
    def _to_c(self) -> None:
        p, m = self.plan, self.m
        keep = p._keep
        lay = self.layout
        src_refs = list(self.src_values)
        src_index = {ref: j for j, ref in enumerate(src_refs)}
        insts = (_CInstance * len(self.read))()
        for i, (cfg, folder, md, lib) in enumerate(self.read):
            ci = insts[i]
            name = cfg.name
            vi = self.var_index[i]
            vars_ = self.vars[name]
            ci.library = os.fsencode(str(lib))
            ci.model_identifier = md.coSimulation.modelIdentifier.encode("utf-8")
            ci.guid = md.guid.encode("utf-8")
            ci.resource_uri = Path(folder, "resources").as_uri().encode("utf-8")
            ci.name = name.encode("utf-8")
            names_arr = _array(c_char_p, [s.encode("utf-8") for s in p._var_names[i]])
            keep.append(names_arr)
            ci.n_vars, ci.var_names = len(p._var_names[i]), names_arr
            if lay is None:
                continue
            st = lay["starts"][name]

            def vrs(xs, vars_=vars_):
                return _array(c_uint, [vars_[x].valueReference for x in xs])

            outs = lay["every"][name]
            ci.n_out, ci.out_slot = len(outs), st["out"]
            ci.out_vr, ci.out_var = vrs(outs), _array(c_int, [vi[x] for x in outs])
            ex = lay["extras"][name]
            real = [x for x in ex if vars_[x].type == "Real"]
            ints = [x for x in ex if vars_[x].type in ("Integer", "Enumeration")]
            bools = [x for x in ex if vars_[x].type == "Boolean"]
            index = lay["index"]
            ci.n_xr, ci.xr_slot = len(real), st["extra"]
            ci.xr_vr, ci.xr_var = vrs(real), _array(c_int, [vi[x] for x in real])
            ci.n_xi, ci.xi_vr = len(ints), vrs(ints)
            ci.xi_slot = _array(c_int, [index[(name, x)] for x in ints])
            ci.n_xb, ci.xb_vr = len(bools), vrs(bools)
            ci.xb_slot = _array(c_int, [index[(name, x)] for x in bools])
            ins = lay["driven"][name]
            ci.n_in, ci.in_slot = len(ins), st["in"]
            ci.in_vr, ci.in_var = vrs(ins), _array(c_int, [vi[x] for x in ins])
            src_slot, factor, offset, apply, source, why = [], [], [], [], [], []
            for x in ins:
                ref = (name, x)
                c = lay["by_dst"].get(ref)
                if c is None:
                    src_slot.append(-1)
                    factor.append(1.0)
                    offset.append(0.0)
                    apply.append(0)
                    why.append("its source")
                else:
                    src_slot.append(index[c.src])
                    factor.append(float(c.factor))
                    offset.append(float(c.offset))
                    apply.append((1 if c.factor != 1.0 else 0) | (2 if c.offset != 0.0 else 0))
                    why.append(f"{c.factor!r} * {c.src[0]}.{c.src[1]} + {c.offset!r}"
                               + (" plus its source" if ref in m.sources else ""))
                source.append(src_index.get(ref, -1))
            ci.in_src_slot = _array(c_int, src_slot)
            ci.in_factor, ci.in_offset = _array(c_double, factor), _array(c_double, offset)
            ci.in_apply, ci.in_source = _array(c_int, apply), _array(c_int, source)
            ci.in_why = _array(c_char_p, [w.encode("utf-8") for w in why])
        ops = _c_ops(p._ops)
        c = _CPlan()
        c.abi, c.n_inst, c.inst = _ABI, len(self.read), insts
        c.n_ops, c.ops = len(p._ops), ops
        c.t0, c.h, c.n_steps, c.record_every = p.t0, p.h, p.n_steps, p.record_every
        c.jacobi = 1 if p.coupling == "jacobi" else 0
        c.order = _array(c_int, [self.index_of[n] for n in p.order])
        c.width = lay["width"] if lay is not None else 1
        c.out_width = lay["out_width"] if lay is not None else 0
        arrays = [self.src_values[ref] for ref in src_refs] if lay is not None else []
        c.n_src = len(arrays)
        c.src = _array(_ptr(c_double), [a.ctypes.data_as(_ptr(c_double))
                                        if isinstance(a, np.ndarray) else None for a in arrays])
        keep.extend(arrays)
        p._src_arrays = arrays
        rec = [lay["index"][tuple(col)] for col in lay["columns"]] if lay is not None else []
        c.n_rec, c.rec_slot = len(rec), _array(c_int, rec)
        c.h_text = format(p.h, "g").encode("ascii")
        keep.extend([insts, ops])
        p._c = c
        p._libraries = [lib for *_, lib in self.read]
        if lay is None:
            p.columns = [tuple(col) for col in (m.record or [])]


# ----------------------------------------------------------------------------- running


def _raise(plan: CompiledPlan, err: _CError):
    code = err.code
    if code == _PLAN_OP_ERROR:
        raise plan._failures[err.op]
    message = err.message.decode("utf-8", "replace")
    if code == _SIMULATION_ERROR:
        inst = plan.names[err.inst] if 0 <= err.inst < len(plan.names) else None
        var = plan._var_names[err.inst][err.var] if inst is not None and err.var >= 0 else None
        t = err.time if math.isfinite(err.time) else None
        raise SimulationError(message, inst, var, t)
    if code == _NO_MEMORY:
        raise MemoryError(message)
    raise RuntimeError(f"the compiled loop refused its plan (a bug in "  # pragma: no cover
                       f"sea_fmu.cosim.compiled): {message}")


def _collect_log(lib, run, plan: CompiledPlan, log: list) -> None:
    inst, status = c_int(), c_int()
    category, message = c_char_p(), c_char_p()
    for k in range(lib.cloop_log_size(run)):
        if lib.cloop_log_entry(run, k, byref(inst), byref(status), byref(category),
                               byref(message)):
            s = status.value
            label = fmi.status_label(s)
            log.append((plan.names[inst.value], label,
                        (category.value or b"").decode("utf-8", "replace"),
                        (message.value or b"").decode("utf-8", "replace")))


def run_compiled(plan: CompiledPlan, progress: Callable[[int], None] | None = None,
                 progress_every: int = 0, log: list | None = None, sink: Any = None,
                 pacing: Any = None) -> Any:
    """Run ``plan`` in the compiled loop.

    The loop records into a buffer of :data:`~sea_fmu.cosim.record.CHUNK_ROWS` rows,
    handed to ``sink`` whenever a call into the loop returns (the sources are read
    :data:`CHUNK_STEPS` steps at a time likewise), so the run's memory does not grow
    with its length.

    Parameters
    ----------
    plan : CompiledPlan
        From :func:`compiled_plan` (a plan may be run any number of times).
    progress : callable, optional
        Called with the number of steps done since the previous call.
    progress_every : int
        Steps between progress calls (default: about 1 % of the run).
    log : list, optional
        Receives ``(instance, status, category, message)`` for every message the
        FMUs logged (as :attr:`Master.log <sea_fmu.cosim.master.Master.log>`), also
        when the run fails.
    sink : optional
        Receives the record in chunks, as structured arrays (:mod:`sea_fmu.cosim.record`);
        then its ``result()`` is returned instead of ``(time, record)``.
    pacing : sea_fmu.cosim.realtime.Pacing, optional
        Pace the steps to the wall clock in C (:class:`CPacer`, ``cloop_src/pace.c``):
        the record is the same bit for bit; the pacer's figures go into
        ``pacing.figures``, also when the run fails. Each call into the loop returns
        within 0.1 s (``WAIT_SLICE``), so a signal is acted on within that.

    Returns
    -------
    time : numpy.ndarray
        ``(rows,)`` times of the recorded rows [s], ``t0`` first.
    record : numpy.ndarray
        ``(rows, len(plan.columns))`` recorded values (row ``r`` as the master's).

    Raises
    ------
    SimulationError
        If an FMU fails or produces NaN/inf, with the master's message.
    sea_fmu.cosim.interrupt.Interrupted
        On SIGINT or SIGTERM, between two chunks of steps, after terminating and
        freeing every instance.
    CompiledLoopUnsupported
        If the loop cannot be built.
    sea_fmu.cosim.realtime.RealtimeError
        Paced, when the overruns break the budget.
    """
    lib = _library()
    c = plan._c
    pairs = sink is None
    dtype = record.record_dtype(plan.columns)
    if pairs:
        sink = record.ArraySink(dtype, plan.n_rows)
    N, k = plan.n_steps, plan.record_every
    if progress is not None:
        chunk = int(progress_every) if progress_every > 0 else max(1, N // 100)
    else:
        chunk = CHUNK_STEPS
    cap_rows = min(record.CHUNK_ROWS, plan.n_rows)
    chunk = max(1, min(chunk, cap_rows * k, CHUNK_STEPS))  # a call writes at most cap_rows rows
    if pacing is not None:  # a paced call lasts at most a slice: read no more sources
        chunk = min(chunk, int(_PACE_SLICE / plan.h) + 2)
    feed = _CSources(plan, chunk)
    hand_over = _HandOver((cap_rows, 1 + c.n_rec), dtype, sink) if pacing is None else \
        _BackgroundHandOver((cap_rows, 1 + c.n_rec), dtype, sink, pacing.rt_priority)
    c.rows = hand_over.ptr
    err = _CError()
    with deferred() as deferral:
        run = lib.cloop_new(byref(c), byref(err))
        if not run:
            _raise(plan, err)
        paced = _PacedRun(lib, plan, pacing) if pacing is not None else _Unpaced()
        try:
            if lib.cloop_init(run, byref(err)) != _OK:
                _raise(plan, err)
            done, last = c_longlong(0), 0
            paced.start(run)
            while done.value < N or paced.pending():
                feed.refill(done.value, min(N, done.value + chunk) + 1)
                if lib.cloop_set_chunk(run, hand_over.ptr, feed.base, byref(err)) != _OK:
                    _raise(plan, err)  # pragma: no cover - the arguments are checked here
                hand_over.start()
                if paced.check(lib.cloop_step(run, chunk, byref(done), byref(err))) != _OK:
                    _raise(plan, err)
                paced.tick()
                hand_over(-(-done.value // k) - (-(-last // k)))
                deferral.raise_if_signalled()
                if progress is not None:
                    progress(done.value - last)
                last = done.value
            feed.refill(N, N + 1)
            if lib.cloop_set_chunk(run, hand_over.ptr, feed.base, byref(err)) != _OK:
                _raise(plan, err)  # pragma: no cover
            hand_over.start()
            if lib.cloop_finish(run, byref(err)) != _OK:
                _raise(plan, err)
            hand_over(1 if N % k == 0 else 0)
            hand_over.flush()
        finally:
            hand_over.close()
            paced.close()
            lib.cloop_shutdown(run)  # first: what the FMUs log while terminating is kept
            if log is not None:
                _collect_log(lib, run, plan, log)
            lib.cloop_free(run)
            c.rows = None
    out = sink.result()
    if pairs:
        values = [out[n] for n in dtype.names[1:]]
        return out["time"].copy(), (np.column_stack(values) if values
                                    else np.empty((out.shape[0], 0)))
    return out


class _HandOver:
    """The first rows of the loop's buffer to the sink, as the record's structured rows.

    The loop writes rows of ``1 + n_rec`` doubles (time, then the columns in record
    order) into the buffer at :attr:`ptr`: the layout of the record's dtype, so each
    chunk is a view, not a copy.
    """

    def __init__(self, shape: tuple[int, int], dtype: np.dtype, sink: Any):
        self.rows = np.zeros(shape)
        self.ptr = self.rows.ctypes.data_as(_ptr(c_double))
        self.view = self.rows.view(dtype).reshape(shape[0])
        self.sink = sink

    def __call__(self, n_rows: int) -> None:
        if n_rows:
            self.sink.write(self.view[:n_rows])

    def start(self) -> None:
        """The loop is about to be called (the rows handed over may be written now)."""

    def flush(self) -> None:
        """Every row handed over is in the sink."""

    def close(self) -> None:
        """After the run, however it ended."""


def _writer_priority(priority: int) -> None:
    """The record writer of a run paced at SCHED_FIFO ``priority`` runs at SCHED_FIFO
    too (where permitted), one below: preempted while it holds the GIL, it would hold
    up the paced thread when that next needs the GIL (a priority inversion; on a
    loaded machine, for tens of milliseconds)."""
    if priority > 1 and hasattr(os, "sched_setscheduler"):
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority - 1))


class _BackgroundHandOver:
    """:class:`_HandOver` for a paced run: two buffers, and the sink written by a
    thread of its own while the loop fills the other buffer (the GIL is released
    in the loop), so that writing the record (a CSV line costs microseconds of Python)
    is not in the paced thread's way between two calls: the rows of a call are
    written from the :meth:`start` of the next one (just before the loop releases the
    GIL), while the loop fills the other buffer. The rows reach the sink in order; an
    error of the sink is raised by the call after, or :meth:`flush`."""

    def __init__(self, shape: tuple[int, int], dtype: np.dtype, sink: Any,
                 rt_priority: int = 0):
        from concurrent.futures import ThreadPoolExecutor

        self.buffers = [_HandOver(shape, dtype, sink), _HandOver(shape, dtype, sink)]
        self.futures: list[Any] = [None, None]
        self.cur = 0
        self.ready: tuple[int, int] | None = None
        self.ptr = self.buffers[0].ptr
        self.pool = ThreadPoolExecutor(1, thread_name_prefix="sea-fmu-record",
                                       initializer=_writer_priority, initargs=(rt_priority,))

    def __call__(self, n_rows: int) -> None:
        if not n_rows:
            return  # the buffer is still free
        self.ready = (self.cur, n_rows)
        self.cur ^= 1
        self._wait(self.cur)  # the other buffer's rows are in the sink: free to fill
        self.ptr = self.buffers[self.cur].ptr

    def start(self) -> None:
        if self.ready is not None:
            i, n_rows = self.ready
            self.ready = None
            self.futures[i] = self.pool.submit(self.buffers[i], n_rows)

    def _wait(self, i: int) -> None:
        future, self.futures[i] = self.futures[i], None
        if future is not None:
            future.result()

    def flush(self) -> None:
        self.start()
        self._wait(self.cur ^ 1)
        self._wait(self.cur)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class _CSources:
    """The plan's sources for the loop: the sampled arrays themselves (``base`` 0), or
    buffers refilled in place from lazy :class:`~sea_fmu.cosim.record.GridSignal`\\ s.

    The buffers hold a window of steps ``base .. have-1``. A call's window overlaps the
    next one's by the step a call ends on (and a paced call may end before its chunk's
    last step, at the end of a slice), so a refill keeps the samples it still needs and
    samples only the steps after the window: each step once, in order, as a noise
    source must be read."""

    def __init__(self, plan: CompiledPlan, chunk: int):
        self.arrays = plan._src_arrays
        self.lazy = any(isinstance(a, record.GridSignal) for a in self.arrays)
        self.base = 0
        self.have = 0
        self.buffers = [np.zeros(chunk + 1) for _ in self.arrays] if self.lazy else []
        if self.lazy:
            for m, buf in enumerate(self.buffers):
                plan._c.src[m] = buf.ctypes.data_as(_ptr(c_double))

    def refill(self, first: int, stop: int) -> None:
        """Steps ``first .. stop-1`` into the buffers (nothing for sampled arrays)."""
        if not self.lazy or stop <= self.have:
            return
        keep = max(0, self.have - first)
        for vals, buf in zip(self.arrays, self.buffers, strict=True):
            if keep:
                buf[:keep] = buf[first - self.base:self.have - self.base]
            buf[keep:stop - first] = record.source_chunk(vals, first + keep, stop)
        self.base, self.have = first, stop


def run_as_master(master: Master, progress: Callable[[int], None] | None = None,
                  progress_every: int = 0, sink: Any = None, pacing: Any = None) -> Any:
    """``master.run()`` in the compiled loop: the same array, ``master.log`` filled alike.

    ``sink`` receives the record in chunks, as :meth:`Master.run
    <sea_fmu.cosim.master.Master.run>`'s does (then its ``result()`` is returned).

    Raises
    ------
    CompiledLoopUnsupported
        Before anything runs, if the loop cannot run ``master``'s instances.
    SimulationError, sea_fmu.cosim.interrupt.Interrupted
        As :meth:`Master.run <sea_fmu.cosim.master.Master.run>`.
    """
    plan = compiled_plan(master)
    master.log.clear()
    if sink is None:
        sink = record.ArraySink(record.record_dtype(plan.columns), plan.n_rows)
    return run_compiled(plan, progress, progress_every, log=master.log, sink=sink,
                        pacing=pacing)
