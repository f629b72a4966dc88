"""FMI plumbing shared by the sea-fmu slaves: no physics here.

:class:`SeaSlaveBase` registers the variables of one table of
:mod:`sea_fmu.core.interface` (value reference = row), keeps their values, checks the
communication points, builds the core object when the FMU leaves
initialisation mode and saves/restores the complete state. A subclass names
its table (``MODEL``) and implements ``_build``, ``_step``, ``_core_state`` and
``_set_core_state``; those only move values between FMI variables and a core
object of :mod:`sea_fmu`.

Errors and the pythonfmu 0.7 binary
-----------------------------------
The pythonfmu C++ wrapper turns *any* Python exception into ``fmi2Fatal`` and
releases the Python slave object while the host still holds the instance: a
later call can then crash the host (measured: segmentation fault after the
next garbage collection). The only non-OK status a Python slave can return
safely is ``fmi2Discard`` from ``doStep`` (``do_step`` returning ``False``).
So no method here lets an exception escape: every rejection is logged with
status ``fmi2Error`` (category ``logStatusError``, message naming the instance,
the variable and, for time problems, both times), and

* a bad parameter found in ``exitInitializationMode`` puts the instance in a
  failed state; every later ``doStep`` returns ``fmi2Discard`` and logs the
  reason again;
* a bad input (NaN/inf) or a step at the wrong time or of the wrong size makes
  that ``doStep`` return ``fmi2Discard`` with the state untouched;
* an output or a core state that is not finite after a step fails the step
  (``fmi2Discard``, the reason naming instance, variable and time) and the
  instance (as a bad parameter does), instead of publishing it;
* illegal ``fmi2Set*`` calls (an output, a constant, a fixed parameter after
  initialisation, a wrong type, anything after ``fmi2Terminate``) and
  ``fmi2Get*`` of an unknown value reference are logged and ignored;
  ``doStep`` and ``exitInitializationMode`` after ``fmi2Terminate`` likewise.

Outputs keep their last valid values, so they are never NaN.

Where the status comes from
---------------------------
On Linux the build (:mod:`sea_fmu.fmu.build`) ships a small C guard library in
front of pythonfmu's binary (``sea_fmu/fmu/guard_src/fmi2_guard.c``). It
enforces the FMI 2.0 co-simulation state machine, checks pointers and FMU
states before pythonfmu sees them, and turns a call during which this code
logged a message with status ``fmi2Error`` into an ``fmi2Error`` return (a
``doStep`` the slave refused stays ``fmi2Discard``). So the rejections above
reach the host as the statuses FMI prescribes; without the guard (Windows, or
no C compiler at build time) they are logged only, and this module's own
checks are what stands between the host and a wrong result. The guard always
runs the slave with logging on and forwards messages of status ``fmi2Error``
and above even when the host switched logging off; without it, logging must
be switched on by the host (``loggingOn``) or pythonfmu drops every message.
"""

from __future__ import annotations

import atexit
import ctypes
import json
import math
import sys
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, ParseError, SubElement
from xml.etree.ElementTree import parse as parse_xml

from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from sea_fmu.core import __version__, interface
from sea_fmu.core.errors import SeaFmuError

_STATE_FORMAT = 1
#: Relative tolerance on a fixed communication step size.
STEP_RTOL = 1e-9
#: Tolerance on the communication point: a fraction of the step plus a relative part.
TIME_STEP_FRACTION = 1e-6
TIME_RTOL = 1e-9

_CONVERT = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


class NonFiniteError(SeaFmuError, ArithmeticError):
    """A value the FMU would publish or keep is NaN or infinite.

    Attributes
    ----------
    field : str
        Name of the output or state variable.
    value : float
        Its value.
    """

    def __init__(self, field: str, value: float):
        self.field, self.value = field, value
        super().__init__(f"{field} = {value!r} is not finite")


def check_finite(pairs) -> None:
    """Raise :class:`NonFiniteError` for the first ``(name, value)`` that is not finite."""
    for name, value in pairs:
        if not math.isfinite(value):
            raise NonFiniteError(name, value)


def _parse_start(type_: str, text: str) -> Any:
    if type_ == "Boolean":
        if text not in ("true", "false", "1", "0"):
            raise ValueError(f"not a Boolean: {text!r}")
        return text in ("true", "1")
    return _CONVERT[type_](text)


def declared_starts(resources: str | None, table) -> dict[str, Any]:
    """Start values of the parameters and inputs the FMU's own modelDescription.xml declares.

    The interface table gives the defaults; a copy of the FMU whose
    modelDescription carries other start values (an SSP export does this, so
    that importers that ignore parameter bindings still run the scenario's
    values) starts from those, as FMI prescribes. Values that do not parse are
    left at the table's default.
    """
    if not resources:
        return {}
    try:
        root = parse_xml(Path(resources).parent / "modelDescription.xml").getroot()
    except (OSError, ParseError):
        return {}
    settable = {v.name: v for v in table if v.causality in ("parameter", "input")}
    out = {}
    for sv in root.iter("ScalarVariable"):
        v = settable.get(sv.get("name"))
        node = None if v is None else sv.find(v.type)
        if node is not None and node.get("start") is not None:
            try:
                out[v.name] = _parse_start(v.type, node.get("start"))
            except ValueError:
                continue
    return out


def _compensate_stolen_reference(cls) -> None:
    """Give back the reference pythonfmu 0.7's binary steals at each fmi2Instantiate.

    Its class lookup (``findClass`` in PySlaveInstance.cpp) calls ``Py_DECREF`` on
    the slave module's ``__dict__``, a borrowed reference: each instantiation
    leaves that dict one reference short (measured: after ``gc.collect()`` its
    reference count falls one further below its referrers per instance), so
    with enough instances the interpreter frees it while it is in use. One extra
    reference per instance created by the binary cancels it; where the binary
    does not steal (``fmi2Reset``, a fixed pythonfmu) the only cost is a dict
    that is never freed.
    """
    module = sys.modules.get(cls.__module__)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))


_EXIT_GUARDED: set[str] = set()


def _guard_exit(resources: str | None, model_identifier: str) -> None:
    """Let the FMU library drop its interpreter state before the process exits.

    pythonfmu 0.7's binary (Linux) keeps a static ``std::shared_ptr<PyState>``
    and also resets it in a library destructor that runs *after* the static
    was destroyed: a use-after-free in the exit handlers (valgrind: "Invalid
    read ... in finalizePythonInterpreter"), seen as "corrupted double-linked
    list" and exit status 134 in a few runs in 100, after all results are
    written. Calling the library's own ``finalizePythonInterpreter`` from a
    Python ``atexit`` handler resets the pointer while it is still alive; the
    two late resets then find it empty. Only in a Python host (the process's
    interpreter was started by a command line, ``sys.orig_argv``): when the
    binary itself initialised Python it finalises it from that reset.
    """
    if not sys.platform.startswith("linux") or not resources or not getattr(sys, "orig_argv", None):
        return
    folder = Path(resources).parent / "binaries" / "linux64"
    lib = folder / f"{model_identifier}_pythonfmu.so"  # behind the guard library (build.py)
    if not lib.is_file():
        lib = folder / f"{model_identifier}.so"
    try:
        key = str(lib.resolve(strict=True))
        if key in _EXIT_GUARDED:
            return
        reset = ctypes.CDLL(key).finalizePythonInterpreter  # the already loaded library
    except (OSError, AttributeError):
        return
    reset.restype, reset.argtypes = None, []
    atexit.register(reset)
    _EXIT_GUARDED.add(key)


class _UnitReal(Real):
    """pythonfmu's Real plus the FMI ``unit`` attribute."""

    def __init__(self, name: str, unit: str | None = None, **kwargs):
        super().__init__(name, **kwargs)
        self._unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        if self._unit:
            node.find("Real").set("unit", self._unit)
        return node


_PYTHONFMU_TYPE = {"Real": _UnitReal, "Integer": Integer, "Boolean": Boolean, "String": String}


class SeaSlaveBase(Fmi2Slave):
    """Base of the SeaPlant, SeaController and HumanArm slaves (see the module notes)."""

    #: Name of the model in :data:`sea_fmu.core.interface.MODELS`; set by the subclass.
    MODEL = ""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if "logger" in kwargs:  # created by the pythonfmu binary, not the builder
            _compensate_stolen_reference(type(self))
            _guard_exit(self.resources, self.modelName)
        model = interface.MODELS[self.MODEL]
        table, (stop, step) = model.table, model.experiment
        self.description = model.description
        self.author = "sea-fmu developers"
        self.license = "MIT"
        self.version = __version__
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=stop,
                                                    step_size=step)
        self._table = table
        self._v: dict[str, Any] = {v.name: v.start for v in table}
        if "logger" in kwargs:  # instantiated by a host: its modelDescription is authoritative
            self._v.update(declared_starts(self.resources, table))
        self._v["sea_fmu_version"] = self.version
        self._by_vr = dict(enumerate(table))
        self._params = tuple(v.name for v in table if v.causality == "parameter")
        self._real_out = {vr: v.name for vr, v in enumerate(table) if v.type == "Real"}
        self._real_in = {vr: v.name for vr, v in enumerate(table)
                         if v.type == "Real" and v.causality == "input"}
        self._real_outputs = tuple(v.name for v in table
                                   if v.type == "Real" and v.causality == "output")
        for vr, v in enumerate(table):
            self.register_variable(self._fmi_variable(v), nested=False)
            assert self.vars[vr].name == v.name
        self._core: Any = None
        self._built_params: dict[str, Any] | None = None
        self._initialized = False
        self._terminated = False
        self._error: str | None = None
        self._t0 = 0.0
        self._t_base = 0.0   # time of the last change of step size [s]
        self._n = 0          # steps of size _h since _t_base
        self._h: float | None = None

    # ------------------------------------------------------------ registration
    def _fmi_variable(self, v: interface.Variable):
        kwargs = dict(causality=Fmi2Causality[v.causality],
                      variability=Fmi2Variability[v.variability],
                      description=v.description,
                      getter=lambda name=v.name: self._v[name])
        if v.initial is not None:
            kwargs["initial"] = Fmi2Initial[v.initial]
        if v.type == "Real":
            kwargs["unit"] = v.unit
        return _PYTHONFMU_TYPE[v.type](v.name, **kwargs)

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """pythonfmu's model description plus the ``UnitDefinitions`` of the used units."""
        root = super().to_xml(model_options or {})
        units = Element("UnitDefinitions")
        for name in dict.fromkeys(v.unit for v in self._table if v.unit is not None):
            unit = SubElement(units, "Unit", {"name": name})
            exponents = interface.UNITS[name]
            if exponents:
                SubElement(unit, "BaseUnit", {k: str(e) for k, e in exponents.items()})
        root.insert(1, units)  # schema order: CoSimulation, UnitDefinitions, ...
        index = {v.name: i + 1 for i, v in enumerate(self._table)}  # 1-based, as in FMI
        feedthrough = interface.MODELS[self.MODEL].feedthrough
        for unknown in root.findall("ModelStructure/Outputs/Unknown"):
            name = self._table[int(unknown.get("index")) - 1].name
            unknown.set("dependencies", " ".join(str(index[i]) for i in feedthrough.get(name, ())))
        return root

    # ------------------------------------------------------------ logging
    def _log(self, message: str, status: Fmi2Status = Fmi2Status.error) -> None:
        try:
            self.log(f"{self.MODEL} '{self.instance_name}': {message}", status)
        except Exception:  # never let logging break a call
            pass

    def _fail(self, message: str) -> None:
        """Put the instance in the failed state (every doStep is then discarded)."""
        self._error = message
        self._initialized = False
        self._log(message)

    # ------------------------------------------------------------ get / set
    def _get_checked(self, vrs, type_: str) -> list:
        out = []
        for vr in vrs:
            v = self._by_vr.get(vr)
            if v is None or v.type != type_:
                self._log(f"fmi2Get{type_}: value reference {vr} is not a {type_} variable")
                out.append(_CONVERT[type_]("" if type_ == "String" else 0))
                continue
            out.append(_CONVERT[type_](self._v[v.name]))
        return out

    def get_real(self, vrs):
        try:
            v, names = self._v, self._real_out
            return [float(v[names[vr]]) for vr in vrs]
        except Exception:
            return self._get_checked(vrs, "Real")

    def get_integer(self, vrs):
        return self._get_checked(vrs, "Integer")

    def get_boolean(self, vrs):
        return self._get_checked(vrs, "Boolean")

    def get_string(self, vrs):
        return self._get_checked(vrs, "String")

    def _set_checked(self, vrs, values, type_: str) -> None:
        if self._terminated:
            self._log(f"fmi2Set{type_} after fmi2Terminate; ignored")
            return
        changed_input = False
        for vr, value in zip(vrs, values, strict=False):
            try:
                v = self._by_vr.get(vr)
                if v is None or v.type != type_:
                    self._log(f"fmi2Set{type_}: value reference {vr} is not a {type_} variable")
                elif v.causality == "input":
                    self._v[v.name] = _CONVERT[type_](value)
                    changed_input = True
                elif v.causality == "parameter":
                    if self._initialized or self._error is not None:
                        self._log(f"{v.name} is a fixed parameter: it cannot change after "
                                  "initialisation; ignored")
                    else:
                        self._v[v.name] = _CONVERT[type_](value)
                else:
                    self._log(f"{v.name} is a {v.variability} {v.causality} variable and "
                              "cannot be set; ignored")
            except Exception as exc:
                self._log(f"fmi2Set{type_} of value reference {vr}: {exc!r}; ignored")
        if changed_input:
            self._inputs_changed()

    def set_real(self, vrs, values):
        names, v = self._real_in, self._v
        if self._terminated:
            self._set_checked(vrs, values, "Real")
            return
        try:  # fast path: Real inputs only
            for vr, value in zip(vrs, values, strict=False):
                v[names[vr]] = value
        except KeyError:  # something else among them: check (and log) each one
            self._set_checked(vrs, values, "Real")
            return
        self._inputs_changed()

    def set_integer(self, vrs, values):
        self._set_checked(vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set_checked(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._set_checked(vrs, values, "String")

    # ------------------------------------------------------------ life cycle
    def setup_experiment(self, start_time: float = 0.0, stop_time=None, tolerance=None):
        try:
            t0 = float(start_time)
            if not math.isfinite(t0):
                raise ValueError(f"must be finite, got {t0!r}")
        except (TypeError, ValueError) as exc:
            self._fail(f"startTime: {exc}")
            return
        self._t0 = self._t_base = t0

    def enter_initialization_mode(self):
        pass

    def exit_initialization_mode(self):
        if self._terminated or self._initialized:
            self._log("exitInitializationMode " + ("after fmi2Terminate" if self._terminated
                                                    else "twice") + "; ignored")
            return
        if self._error is not None:
            self._log(self._error)
            return
        try:
            self._build()
            check_finite((name, self._v[name]) for name in self._real_outputs)
        except NonFiniteError as exc:
            self._fail(f"bad parameter: the initial output {exc}")
            return
        except (SeaFmuError, ValueError, TypeError) as exc:
            self._fail(f"bad parameter: {exc}")
            return
        except Exception as exc:
            self._fail(f"initialisation failed: {type(exc).__name__}: {exc}")
            return
        self._built_params = {name: self._v[name] for name in self._params}
        self._t_base, self._n, self._h = self._t0, 0, self._initial_step()
        self._initialized = True
        self._inputs_changed()

    def terminate(self):
        self._terminated = True

    # ------------------------------------------------------------ time
    def time(self) -> float:
        """Current communication point ``t_base + n h`` [s] (an integer step count)."""
        return self._t_base if self._h is None else self._t_base + self._n * self._h

    def _check_step(self, t: float, h: float) -> str | None:
        """Reason to reject ``doStep(t, h)``, or ``None``."""
        if not 0.0 < h < math.inf:
            return f"communication step size must be finite and > 0, got {h!r} s"
        expected = self._t_base if self._h is None else self._t_base + self._n * self._h
        if not abs(t - expected) <= TIME_STEP_FRACTION * h + TIME_RTOL * abs(expected):
            return (f"doStep at currentCommunicationPoint = {t!r} s, but the FMU is at "
                    f"t = {expected!r} s")
        return None

    def _advance(self, h: float) -> None:
        if self._h is None or abs(h - self._h) > STEP_RTOL * self._h:
            self._t_base, self._n, self._h = self.time(), 0, h
        self._n += 1

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if not self._initialized:
                if self._terminated:
                    self._log(f"doStep at t = {current_time!r} s after fmi2Terminate")
                else:
                    self._log(f"doStep at t = {current_time!r} s rejected: {self._error}"
                              if self._error else "doStep before exitInitializationMode")
                return False
            problem = self._check_step(current_time, step_size)
            if problem is not None:
                self._log(problem)
                return False
            self._step(current_time, step_size)
            self._advance(step_size)
            self._after_step()
            return True
        except NonFiniteError as exc:  # the core's state is lost: outputs kept, instance failed
            self._fail(f"doStep from t = {current_time!r} s to "
                       f"{current_time + step_size!r} s failed: {exc} (outputs kept at "
                       f"t = {current_time!r} s; restore a saved FMU state or reset)")
            return False
        except ValueError as exc:  # a bad input (ParameterError...), checked before any change
            self._log(f"doStep at t = {current_time!r} s rejected: {exc}")
            return False
        except Exception as exc:
            self._fail(f"doStep at t = {current_time!r} s failed: {type(exc).__name__}: {exc}")
            return False

    # ------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {
                "format": _STATE_FORMAT,
                "model": self.MODEL,
                "values": dict(self._v),
                "clock": {"t0": self._t0, "t_base": self._t_base, "n": self._n, "h": self._h},
                "initialized": self._initialized,
                "error": self._error,
                "core": self._core_state() if self._initialized else None,
            }
        except Exception as exc:
            self._log(f"fmi2GetFMUstate failed: {type(exc).__name__}: {exc}")
            return {"format": _STATE_FORMAT, "model": self.MODEL, "invalid": repr(exc)}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:  # read everything first: a malformed state leaves the instance untouched
            if not isinstance(state, dict):
                raise ValueError("not a state of this FMU")
            if state.get("model") != self.MODEL or state.get("format") != _STATE_FORMAT:
                raise ValueError(state.get("invalid") or "not a state of this FMU "
                                 f"(model {state.get('model')!r}, format {state.get('format')!r})")
            values = {v.name: _CONVERT[v.type](state["values"][v.name]) for v in self._table}
            values["sea_fmu_version"] = self.version
            clock = state["clock"]
            t0, t_base, n = float(clock["t0"]), float(clock["t_base"]), int(clock["n"])
            h = None if clock["h"] is None else float(clock["h"])
            error, initialized, core = state["error"], bool(state["initialized"]), state["core"]
        except Exception as exc:
            self._log(f"fmi2SetFMUstate ignored: {type(exc).__name__}: {exc}")
            return
        self._v = values
        self._t0, self._t_base, self._n, self._h = t0, t_base, n, h
        self._error = error
        self._terminated = False
        if not initialized:
            self._core, self._built_params, self._initialized = None, None, False
            return
        try:
            params = {name: values[name] for name in self._params}
            if self._core is None or params != self._built_params:
                self._build()  # the state was saved with other parameters
                self._built_params = params
            self._set_core_state(core)
            self._initialized = True
        except Exception as exc:
            self._fail(f"fmi2SetFMUstate failed: {type(exc).__name__}: {exc}")

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        try:
            return json.dumps(state, sort_keys=True).encode("utf-8")
        except Exception as exc:
            return json.dumps({"invalid": f"cannot serialise: {exc!r}"}).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        try:
            blob = json.loads(bytes(state).decode("utf-8"))
            return blob if isinstance(blob, dict) else {"invalid": "not a JSON object"}
        except Exception as exc:
            return {"invalid": f"cannot deserialise: {exc!r}"}

    # ------------------------------------------------------------ subclass hooks
    def _build(self) -> None:
        """Validate the parameters and build ``self._core``; set the initial outputs."""
        raise NotImplementedError

    def _initial_step(self) -> float | None:
        """Fixed communication step size, or ``None`` if variable."""
        return None

    def _step(self, t: float, h: float) -> None:
        """Advance the core from ``t`` to ``t + h`` and write the outputs to ``self._v``.

        Raises a ``ValueError`` (:class:`sea_fmu.core.errors.ParameterError`) for a
        bad input, before anything changed, and :class:`NonFiniteError` (see
        :func:`check_finite`) for an output or state that is not finite, before
        writing any output.
        """
        raise NotImplementedError

    def _after_step(self) -> None:
        """Called after the clock advanced (for outputs that depend on time).

        May raise :class:`NonFiniteError` before writing a non-finite output.
        """

    def _inputs_changed(self) -> None:
        """Called after inputs were set (for direct-feedthrough outputs)."""

    def _core_state(self) -> Any:
        """JSON-serialisable complete state of the core object."""
        raise NotImplementedError

    def _set_core_state(self, state: Any) -> None:
        """Restore :meth:`_core_state` and write the outputs to ``self._v``."""
        raise NotImplementedError
