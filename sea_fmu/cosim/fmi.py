"""The one adapter between sea-fmu and fmpy: model descriptions, archives, callbacks.

Everything the co-simulation layer takes from fmpy goes through here, so a change
of fmpy breaks one module (and ``tests/cosim/test_fmi_adapter.py``), not five:

* :func:`model_info` reads an FMU's ``modelDescription.xml`` once per file version
  (one cache for the scenario checks, the plan and the master);
* :func:`extract` unpacks an archive once per process (per file version) into a
  temporary folder removed at exit (``<tmp>/sea-fmu-run-<pid>-XXXXXXXX-<stem>``;
  the folders of killed runs are removed by the next, :mod:`.tempdirs`);
* :func:`callbacks` are the process-wide FMI callbacks, whose one logger routes
  each message to the run that owns the instance (:func:`log_route`); a message
  no run claims goes to :func:`set_unclaimed_handler`'s handler (nothing here
  prints);
* :func:`raw_functions` is the *private* part of fmpy the loop uses
  (``FMU2Slave._functions``: the ctypes functions without fmpy's per-call Python
  wrapper), and :data:`RAW_FUNCTIONS` the names taken from it.

The fmpy versions this is tested with are the range in ``pyproject.toml``.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import shutil
import stat
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.cosim.limits import LimitError, check_fmu_file
from sea_fmu.cosim.tempdirs import make_temp_dir, remove_stale

__all__ = ["FmuReadError", "ModelInfo", "model_info", "extract", "callbacks", "log_route",
           "set_unclaimed_handler", "raw_functions", "is_model_exchange", "RawFunctions",
           "RAW_FUNCTIONS", "Fmu3Slave", "fmi3_logger", "FMI3_TYPES",
           "start_value", "unit_of", "declared_unit", "STATUS", "status_label", "EXTRACT_PREFIX"]

#: FMI 2.0 status names by value.
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: Extracted FMUs go to ``<tmp>/sea-fmu-run-<pid>-XXXXXXXX-<stem>``.
EXTRACT_PREFIX = "sea-fmu-run-"
#: The entries of fmpy's private ``FMU2Slave._functions`` the step loop calls.
RAW_FUNCTIONS = ("fmi2SetReal", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean",
                 "fmi2DoStep")


class FmuReadError(SeaFmuError, ValueError):
    """An FMU cannot be read, or is neither an FMI 2.0 or 3.0 co-simulation FMU nor an
    FMI 2.0 or 3.0 Model Exchange FMU (:mod:`sea_fmu.cosim.me`)."""


def status_label(status: int) -> str:
    """``"OK"`` ... ``"Pending"`` for an FMI status value, else the number."""
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


# ----------------------------------------------------------------------------- descriptions


def start_value(v) -> Any:
    """A ScalarVariable's start value as a Python value of its type (``None`` if none)."""
    s = v.start
    if s is None:
        return None
    try:
        if v.type == "Real":
            return float(s)
        if v.type in ("Integer", "Enumeration"):
            return int(s)
        if v.type == "Boolean":
            return s if isinstance(s, bool) else str(s).lower() in ("true", "1")
    except (TypeError, ValueError):
        return None
    return s


def declared_unit(v) -> str | None:
    """A ScalarVariable's declared unit: its ``unit`` attribute, else its type's."""
    unit = getattr(v, "unit", None) or getattr(getattr(v, "declaredType", None), "unit", None)
    return str(unit) if unit else None


def unit_of(v) -> str:
    """A ScalarVariable's unit: its :func:`declared_unit`, else the ``[...]`` ending its
    description, else ``""``."""
    if v is None:
        return ""
    unit = declared_unit(v)
    if unit:
        return unit
    desc = (v.description or "").rstrip()
    if desc.endswith("]") and "[" in desc:
        return desc[desc.rindex("[") + 1:-1]
    return ""


@dataclass
class ModelInfo:
    """What the scenario checks, the plan and the master know of one FMU.

    Attributes
    ----------
    path : Path
        The FMU file or folder.
    description : fmpy.model_description.ModelDescription
        Its parsed ``modelDescription.xml``.
    variables : dict
        Variable name -> ``fmpy`` ScalarVariable.
    """

    path: Path
    description: Any
    variables: dict[str, Any]

    def outputs(self) -> list[str]:
        """Names of the outputs, in declaration order."""
        return [v.name for v in self.description.modelVariables if v.causality == "output"]

    def parameter_starts(self) -> dict[str, Any]:
        """Parameter name -> start value (:func:`start_value`)."""
        return {name: start_value(v) for name, v in self.variables.items()
                if v.causality == "parameter"}

    def unit(self, name: str) -> str:
        """Unit of a variable (:func:`unit_of`; ``""`` if unknown)."""
        return unit_of(self.variables.get(name))


_INFOS: dict[tuple[str, float, int], ModelInfo] = {}
_FOLDERS: dict[tuple[str, float, int], str] = {}
_TEMP_DIRS: list[str] = []
_LOCK = threading.RLock()


#: Archives that passed :func:`check_fmu_file`, by (path, device, inode, mtime, size):
#: a sweep asks for the same two FMUs several times a run, and scanning a zip's
#: directory each time cost a quarter of a native run; a rebuilt file is a new key.
_CHECKED: set[tuple] = set()


def _key(path: Path) -> tuple[str, float, int]:
    try:
        st = path.stat()
        version = (str(path.resolve()), st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)
        if not stat.S_ISREG(st.st_mode) or version not in _CHECKED:
            check_fmu_file(path)
            if stat.S_ISREG(st.st_mode):
                _CHECKED.add(version)
    except OSError as exc:
        raise FmuReadError(f"cannot open FMU {path}: {exc.strerror or exc}") from None
    except LimitError as exc:
        raise FmuReadError(f"cannot use FMU {path}: {exc}") from None
    return version[0], st.st_mtime, st.st_size


def model_info(path: str | Path) -> ModelInfo:
    """The model description of an FMU, read once per file version.

    Accepted: an FMI 2.0 or 3.0 co-simulation FMU (an FMI 3.0 one with scalar Float64,
    Int32, Boolean, String or Enumeration variables, whose ``type`` is given as the FMI
    2.0 name: ``Real``, ``Integer``, ...; stepped through :class:`Fmu3Slave`), or an
    FMI 2.0 or 3.0 FMU with Model Exchange and no co-simulation (the master integrates
    it through :class:`sea_fmu.cosim.me.MeSlave`).

    Raises
    ------
    FmuReadError
        If the FMU cannot be read or is none of these.
    """
    from fmpy import read_model_description

    path = Path(path)
    key = _key(path)
    with _LOCK:
        info = _INFOS.get(key)
        if info is not None:
            return info
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:  # fmpy raises bare Exceptions on bad archives
            raise FmuReadError(f"cannot read the model description of {path}: {exc}"
                               ) from None
        model_exchange = md.modelExchange is not None and md.coSimulation is None
        if md.fmiVersion not in ("2.0", "3.0"):
            raise FmuReadError(f"{path} is an FMI {md.fmiVersion} FMU; the master runs FMI "
                               f"2.0 and 3.0 FMUs only")
        if not model_exchange and md.coSimulation is None:
            raise FmuReadError(f"{path} supports neither co-simulation nor Model Exchange")
        variables = {v.name: v for v in md.modelVariables}
        if md.fmiVersion == "3.0":
            variables = _fmi2_typed(path, variables)
        info = ModelInfo(path, md, variables)
        _INFOS[key] = info
        return info


#: FMI 3.0 variable types the master handles, as the FMI 2.0 types it treats them as.
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean",
              "String": "String", "Enumeration": "Enumeration"}


def _fmi2_typed(path: Path, variables: dict[str, Any]) -> dict[str, Any]:
    """FMI 3.0 variables as FMI 2.0 ScalarVariables: copies whose ``type`` is the FMI 2.0
    name (``Float64`` -> ``Real``, ``Int32`` -> ``Integer``), so the plan, the checks and
    the master treat both versions alike.

    Raises
    ------
    FmuReadError
        If a variable has a type without an FMI 2.0 counterpart (Float32, Int64, Binary,
        Clock, ...) or is an array.
    """
    import copy

    out = {}
    for name, v in variables.items():
        kind = FMI3_TYPES.get(v.type)
        if kind is None or getattr(v, "dimensions", None):
            what = "an array" if kind is not None else f"of type {v.type}"
            raise FmuReadError(f"{path}: variable {name!r} is {what}; the master runs FMI "
                               f"3.0 FMUs whose variables are scalar Float64, Int32, Boolean, "
                               f"String or Enumeration")
        c = copy.copy(v)
        c.type = kind
        out[name] = c
    return out


def _cleanup_temp_dirs() -> None:
    for d in _TEMP_DIRS:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup_temp_dirs)


def _new_temp_dir(suffix: str) -> str:
    """A new folder of this process, removed at exit (call with ``_LOCK`` held)."""
    if not _TEMP_DIRS:  # once per process: folders of killed runs
        remove_stale(EXTRACT_PREFIX)
    folder = str(make_temp_dir(EXTRACT_PREFIX, suffix=suffix))
    _TEMP_DIRS.append(folder)
    return folder


def extract(path: str | Path) -> str:
    """The folder of an FMU's files: an extracted folder as it is, an archive unpacked
    once per process (per file version).

    Raises
    ------
    FmuReadError
        If the FMU cannot be read or unpacked.
    """
    from fmpy import extract as fmpy_extract

    path = Path(path)
    key = _key(path)
    with _LOCK:
        folder = _FOLDERS.get(key)
        if folder is not None:
            return folder
        if path.is_dir():
            folder = str(path)
        else:
            folder = _new_temp_dir(f"-{path.stem}")
            try:
                fmpy_extract(str(path), folder)
            except Exception as exc:  # fmpy raises bare Exceptions
                raise FmuReadError(f"cannot extract FMU {path}: {exc}") from None
        _FOLDERS[key] = folder
        return folder


def forget_extracted() -> None:
    """Forget the extracted folders (as in a new process; for tests)."""
    with _LOCK:
        _FOLDERS.clear()
        _TEMP_DIRS.clear()


# ----------------------------------------------------------------------------- logging

#: Runs currently stepping FMUs: (instance names, handler), newest last.
_ROUTES: list[tuple[frozenset[str], Callable[[str, int, str, str], None]]] = []
_CALLBACKS: Any = None
_LOGGER_FUNC: Any = None  # the ctypes function object, kept alive for the process
_unclaimed_handler: Callable[[str, str, str, str], None] | None = None


def set_unclaimed_handler(handler: Callable[[str, str, str, str], None] | None):
    """Route messages that no run claims to ``handler(instance, status, category,
    message)``; returns the previous handler.

    These are messages of instances made with :func:`callbacks` while no run owns
    them (before or after a run's loop). ``None`` (the default) hands them to
    fmpy's own default printer. FMUs that fmpy runs itself (``fmpy.simulate_fmu``)
    never log through here: they use fmpy's copy of its logging library.
    """
    global _unclaimed_handler
    previous, _unclaimed_handler = _unclaimed_handler, handler
    return previous


def _log_message(env, instance_name, status, category, message) -> None:
    try:
        inst = (instance_name or b"").decode("utf-8", "replace")
        msg = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        for names, handler in reversed(_ROUTES):
            if inst in names:
                handler(inst, int(status), cat, msg)
                return
        if _unclaimed_handler is not None:
            _unclaimed_handler(inst, status_label(status), cat, msg)
        else:
            from fmpy.fmi1 import printLogMessage

            printLogMessage(env, instance_name or b"", status, category or b"",
                            message or b"")
    except Exception:  # a logger must never raise into C
        pass


@contextlib.contextmanager
def log_route(names: Iterable[str], handler: Callable[[str, int, str, str], None]
              ) -> Iterator[None]:
    """Send the messages of the instances ``names`` to ``handler(instance, status,
    category, message)`` while the block runs."""
    route = (frozenset(names), handler)
    _ROUTES.append(route)
    try:
        yield
    finally:
        _ROUTES.remove(route)


def callbacks():
    """The process-wide FMI callbacks, created once and never freed.

    An FMU logs through a variadic C function, which ctypes cannot be: fmpy's small
    C library formats the message and calls *one* global pointer to a Python logger,
    the one of the last callbacks registered with it. ``fmpy.simulate_fmu(logger=f)``
    registers its own and frees it on return, so every later message of an FMU
    that logs through that library calls freed memory (a segfault of the host
    process, found in the test suite). sea-fmu's FMUs log through a private copy of
    that library (:func:`_private_logger_proxy`), which only these callbacks
    register with: there is one logger, it lives as long as the process, and it
    dispatches to the running masters by instance name.
    """
    global _CALLBACKS, _LOGGER_FUNC
    with _LOCK:
        if _CALLBACKS is None:
            from fmpy import calloc, free
            from fmpy.fmi2 import (
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )

            cb = fmi2CallbackFunctions()
            _LOGGER_FUNC = fmi2CallbackLoggerTYPE(_log_message)
            cb.logger = _LOGGER_FUNC
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            proxy = _private_logger_proxy()
            if proxy is not None:
                proxy(ctypes.byref(cb))  # cb.logger is now the proxy's formatter
            _CALLBACKS = cb
    return _CALLBACKS


def _private_logger_proxy():
    """``addLoggerProxy`` of a copy of fmpy's logging library that only this process's
    :func:`callbacks` use, or ``None`` where fmpy has no such library (the messages
    then keep their printf placeholders, as with fmpy itself).

    A shared library loaded from a second path is a second copy, with its own global
    logger pointer that no other caller in the process can overwrite or leave
    dangling."""
    import fmpy

    name = "logging" + fmpy.sharedLibraryExtension
    source = Path(fmpy.__file__).parent / "logging" / fmpy.platform / name
    if not source.is_file():
        return None
    copy = Path(_new_temp_dir("-logging")) / name  # the mapping outlives the file on POSIX
    shutil.copyfile(source, copy)
    add = ctypes.CDLL(str(copy)).addLoggerProxy
    add.argtypes, add.restype = [ctypes.c_void_p], None
    return add


# ----------------------------------------------------------------------------- instances


def is_model_exchange(info: ModelInfo) -> bool:
    """True if ``info``'s FMU is Model Exchange only (run through a MeSlave)."""
    md = info.description
    return md.modelExchange is not None and md.coSimulation is None


def instantiate(info: ModelInfo, name: str, settings: Any = None):
    """An ``fmpy.fmi2.FMU2Slave`` of ``info``'s FMU, instantiated with logging on; for an
    FMI 3.0 co-simulation FMU an :class:`Fmu3Slave`; for a Model Exchange FMU a
    :class:`sea_fmu.cosim.me.MeSlave` (:func:`sea_fmu.cosim.me.instantiate`, integrating
    with ``settings``, a :class:`~sea_fmu.cosim.me.MeSettings`, default CVODE).

    The FMU is read again if the file changed since ``info`` was read (a rebuild
    of a built-in FMU), so the GUID and the binary always belong together.

    Raises
    ------
    FmuReadError
        If the archive cannot be unpacked.
    Exception
        What fmpy raises when the library cannot be loaded or ``fmi2Instantiate``
        fails (the FMU object is freed first).
    """
    from fmpy.fmi2 import FMU2Slave

    # the file as it is now (a build may have replaced it since it was checked): its
    # description and its binary belong together, the GUID is checked by the FMU
    info = model_info(info.path)
    if is_model_exchange(info):
        from sea_fmu.cosim import me

        return me.instantiate(info, name, settings)
    if info.description.fmiVersion == "3.0":
        slave = Fmu3Slave(info.description, extract(info.path), name)
        try:
            slave.instantiate()
        except Exception:
            with contextlib.suppress(Exception):
                slave.freeLibrary()
            raise
        return slave
    folder = extract(info.path)
    md = info.description
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    try:
        fmu.instantiate(callbacks=callbacks(), loggingOn=True)
    except Exception:
        with contextlib.suppress(Exception):
            fmu.freeLibrary()
        raise
    return fmu


@dataclass(frozen=True)
class RawFunctions:
    """The ctypes FMI functions of one instance (``status = f(component, ...)``)."""

    component: Any
    set_real: Any
    get_real: Any
    get_int: Any
    get_bool: Any
    do_step: Any


def raw_functions(fmu) -> RawFunctions:
    """The instance's FMI functions without fmpy's per-call wrapper (private fmpy API:
    ``FMU2Slave._functions``, a dict of ctypes functions by FMI name); a
    :class:`sea_fmu.cosim.me.MeSlave`'s own (:meth:`~sea_fmu.cosim.me.MeSlave.
    raw_functions`)."""
    from sea_fmu.cosim.me import MeSlave

    if isinstance(fmu, MeSlave | Fmu3Slave):
        return fmu.raw_functions()
    f = fmu._functions
    return RawFunctions(fmu.component, f["fmi2SetReal"], f["fmi2GetReal"],
                        f["fmi2GetInteger"], f["fmi2GetBoolean"], f["fmi2DoStep"])


def fmi3_logger(name: str) -> Callable[[Any, int, bytes, bytes], None]:
    """An FMI 3.0 ``logMessage`` callback for the instance ``name``: its messages go
    where an FMI 2.0 instance's go (:func:`log_route`; FMI 3.0 messages carry no
    instance name, so the callback adds it)."""
    encoded = name.encode("utf-8")

    def log(env, status, category, message) -> None:
        _log_message(env, encoded, status, category, message)

    return log


class Fmu3Slave:
    """An FMI 3.0 co-simulation FMU (fmpy's ``FMU3Slave``) with the calls the master
    makes of an ``FMU2Slave``.

    ``setReal``/``getReal`` are ``fmi3SetFloat64``/``fmi3GetFloat64``,
    ``setInteger``/``getInteger`` ``Int32``; ``setupExperiment`` keeps the start and
    stop time for ``fmi3EnterInitializationMode``; ``doStep`` is ``fmi3DoStep``
    (no event mode, no early return: the FMU was instantiated without them), and
    an FMU that asks to terminate is an error.
    """

    def __init__(self, md, unzip_dir: str, instance_name: str):
        from fmpy.fmi3 import FMU3Slave

        self.md = md
        self.instance_name = instance_name
        self.fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self._times: tuple[Any, float, Any] = (None, 0.0, None)

    def instantiate(self) -> None:
        self.fmu.instantiate(loggingOn=True, logMessage=fmi3_logger(self.instance_name))

    @property
    def component(self):
        return self.fmu.component

    def setupExperiment(self, tolerance=None, startTime: float = 0.0, stopTime=None) -> None:
        self._times = (tolerance, float(startTime), stopTime)

    def enterInitializationMode(self) -> None:
        tol, start, stop = self._times
        self.fmu.enterInitializationMode(tolerance=tol, startTime=start, stopTime=stop)

    def exitInitializationMode(self) -> None:
        self.fmu.exitInitializationMode()

    def terminate(self) -> None:
        self.fmu.terminate()

    def freeInstance(self) -> None:
        self.fmu.freeInstance()  # fmpy frees the library too

    def freeLibrary(self) -> None:
        self.fmu.freeLibrary()

    def setReal(self, vr, values) -> None:
        self.fmu.setFloat64(vr, values)

    def getReal(self, vr) -> list[float]:
        return self.fmu.getFloat64(vr)

    def setInteger(self, vr, values) -> None:
        self.fmu.setInt32(vr, values)

    def getInteger(self, vr) -> list[int]:
        return self.fmu.getInt32(vr)

    def setBoolean(self, vr, values) -> None:
        self.fmu.setBoolean(vr, values)

    def getBoolean(self, vr) -> list[bool]:
        return self.fmu.getBoolean(vr)

    def setString(self, vr, values) -> None:
        self.fmu.setString(vr, values)

    def raw_functions(self) -> RawFunctions:
        """The FMI 3.0 ctypes functions in the FMI 2.0 shapes the step loop calls
        (``nValues`` added; Boolean values converted from ``fmi3Boolean``)."""
        f = self.fmu._functions
        set_f, get_f = f["fmi3SetFloat64"], f["fmi3GetFloat64"]
        get_i, get_b, step = f["fmi3GetInt32"], f["fmi3GetBoolean"], f["fmi3DoStep"]
        event, stop, early, last = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(),
                                    ctypes.c_double())
        out = [ctypes.byref(x) for x in (event, stop, early, last)]

        def set_real(c, vr, n, buf):
            return set_f(c, vr, n, buf, n)

        def get_real(c, vr, n, buf):
            return get_f(c, vr, n, buf, n)

        def get_int(c, vr, n, buf):
            return get_i(c, vr, n, buf, n)

        def get_bool(c, vr, n, buf):
            tmp = (ctypes.c_bool * max(1, n))()
            status = get_b(c, vr, n, tmp, n)
            for i in range(n):
                buf[i] = 1 if tmp[i] else 0
            return status

        def do_step(c, t, h, flag):
            status = step(c, t, h, bool(flag), *out)
            if status <= 1 and stop.value:
                _log_message(None, self.instance_name.encode("utf-8"), 3, b"logStatusError",
                             f"fmi3DoStep at t = {t:.9g} s asked to terminate the "
                             f"simulation".encode())
                return 3
            return status

        return RawFunctions(self.fmu.component, set_real, get_real, get_int, get_bool,
                            do_step)


def value_references(info: ModelInfo, names: list[str]):
    """A ctypes array of the value references of ``names`` (at least one element)."""
    from fmpy.fmi2 import fmi2ValueReference

    v = info.variables
    return (fmi2ValueReference * max(1, len(names)))(*[v[n].valueReference for n in names])


def real_array(n: int):
    """A zeroed ctypes ``fmi2Real[n]``."""
    from fmpy.fmi2 import fmi2Real

    return (fmi2Real * n)()


def int_array(n: int):
    """A zeroed ctypes ``fmi2Integer[max(1, n)]``."""
    from fmpy.fmi2 import fmi2Integer

    return (fmi2Integer * max(1, n))()


def bool_array(n: int):
    """A zeroed ctypes ``fmi2Boolean[max(1, n)]``."""
    from fmpy.fmi2 import fmi2Boolean

    return (fmi2Boolean * max(1, n))()


def call_exception() -> type[Exception]:
    """fmpy's exception for an FMI call that returned an error status (``.status``,
    ``.function``)."""
    from fmpy.fmi1 import FMICallException

    return FMICallException


def platform_library(info: ModelInfo) -> Path:
    """The path the FMU's shared library for this platform has once extracted."""
    from fmpy import platform as fmpy_platform
    from fmpy import sharedLibraryExtension

    md = info.description
    ident = (md.coSimulation or md.modelExchange).modelIdentifier
    return Path(extract(info.path), "binaries", fmpy_platform,
                ident + sharedLibraryExtension).absolute()


def platform_name() -> str:
    """fmpy's name of this platform (``linux64``, ...)."""
    from fmpy import platform as fmpy_platform

    return fmpy_platform
