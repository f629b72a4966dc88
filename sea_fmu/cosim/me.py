"""A Model Exchange FMU stepped like a co-simulation instance, for the master.

The master (:mod:`sea_fmu.cosim.master`) drives co-simulation instances through
fmpy's ``FMU2Slave`` calls (``setupExperiment``, ``enterInitializationMode``,
``exitInitializationMode``, ``setReal``/``getReal``/..., ``terminate``,
``freeInstance``) and, in its step loop, through
:class:`sea_fmu.cosim.fmi.RawFunctions` (``status = f(component, ...)``).
:class:`MeSlave` offers exactly that for an FMI 2.0 or FMI 3.0 Model Exchange
FMU (the plant ``SeaPlantME`` of :mod:`sea_fmu.fmu.native3`): ``doStep(t, h)``
integrates the FMU's continuous states from ``t`` to ``t + h`` with the inputs
held (as a co-simulation FMU holds them), handling every state event (an event
indicator changes sign: cable slack, spring end stop) and time event (the
sensor samples) inside the step.

Solvers
-------
``cvode``
    SUNDIALS CVODE through :class:`fmpy.sundials.CVodeSolver`: BDF, dense
    Newton, relative tolerance ``rtol`` (default :data:`RTOL`), absolute
    tolerance ``rtol`` times the states' nominal values (1), at most
    :data:`MAX_STEPS` internal steps per call; state events located by CVODE's
    root finding. The solver is re-initialised at every communication point
    (the held inputs jump there) and after every event.
``rk4``
    Classical Runge-Kutta with ``substeps`` fixed substeps per communication
    step (default :data:`SUBSTEPS`), time events hit exactly (a substep ends at
    each), a state event handled at the end of the substep in which an indicator
    changed sign (no root location: an error of the order of one substep at a
    switching instant).
``euler``
    Forward Euler with ``substeps`` fixed substeps, events as for ``rk4``.

Every FMI status is checked; a refused call makes ``doStep`` return the status
(the raw function) or raise :class:`MeStepError` (``doStep``), with the FMU's
log messages routed by the callbacks the instance was made with.
"""

from __future__ import annotations

import contextlib
import ctypes
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sea_fmu.core.errors import SeaFmuError

__all__ = ["MeStepError", "MeSettings", "MeSlave", "SOLVERS", "RTOL", "RTOL_MIN", "SUBSTEPS",
           "MAX_SUBSTEPS", "MAX_STEPS", "is_model_exchange", "instantiate"]

#: The integration methods :class:`MeSlave` offers.
SOLVERS = ("cvode", "rk4", "euler")
#: Default relative tolerance of CVODE.
RTOL = 1e-10
#: Smallest relative tolerance: about 45 units in the last place of a double; a
#: tighter one cannot be met in double precision, and CVODE would only spend its
#: :data:`MAX_STEPS` internal steps per call failing to meet it. At the limit a
#: step costs 1.6 times the default's (measured on SeaPlantME, 1 ms steps of a
#: 2 Hz command with jumps: 3.4 ms against 2.1 ms per step, worst 17 ms both).
RTOL_MIN = 1e-14
#: Default fixed substeps per communication step (rk4, euler).
SUBSTEPS = 10
#: Most fixed substeps per communication step: a step then costs at most about 2 s
#: (measured: 0.22 ms per RK4 substep of SeaPlantME, 0.08 ms per Euler substep, on
#: a busy 2-core machine), well inside the 30 s a step may take; 10 000 substeps of a
#: 1 ms step are 0.1 us, a thousand times finer than the plant's own RK4 (0.1 ms).
MAX_SUBSTEPS = 10_000
#: Most CVODE internal steps per call (between two events or communication points).
MAX_STEPS = 20000
#: Most events handled in one communication step (a runaway event loop is an error).
MAX_EVENTS = 1000


class MeStepError(SeaFmuError, RuntimeError):
    """Integrating a Model Exchange FMU over a step failed (the FMU or the solver said so)."""


@dataclass(frozen=True)
class MeSettings:
    """How :class:`MeSlave` integrates.

    Parameters
    ----------
    solver : str
        One of :data:`SOLVERS`.
    rtol : float
        CVODE's relative tolerance [1], in ``[RTOL_MIN, 1)``.
    substeps : int
        Fixed substeps per communication step for ``rk4`` and ``euler``, in
        ``1..MAX_SUBSTEPS``.

    Raises
    ------
    ValueError
        Naming the field (``solver: ...``, ``rtol: ...``, ``substeps: ...``); a
        boolean is not a number, a float ``substeps`` must be whole.
    """

    solver: str = "cvode"
    rtol: float = RTOL
    substeps: int = SUBSTEPS

    def __post_init__(self):
        if not isinstance(self.solver, str) or self.solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {', '.join(SOLVERS)}; got {self.solver!r}")
        rtol = self.rtol
        if isinstance(rtol, bool) or not isinstance(rtol, numbers.Real) \
                or not (0.0 < rtol < 1.0):
            raise ValueError(f"rtol: must be in (0, 1); got {rtol!r}")
        if rtol < RTOL_MIN:
            raise ValueError(f"rtol: must be in (0, 1) and at least RTOL_MIN = {RTOL_MIN:g} "
                             f"(a tighter tolerance cannot be met in double precision); "
                             f"got {rtol!r}")
        n = self.substeps
        whole = isinstance(n, numbers.Integral) or (isinstance(n, numbers.Real)
                                                     and float(n).is_integer())
        if isinstance(n, bool) or not whole or n < 1:
            raise ValueError(f"substeps: must be a whole number >= 1; got {n!r}")
        if n > MAX_SUBSTEPS:
            raise ValueError(f"substeps: must be a whole number >= 1 and at most MAX_SUBSTEPS "
                             f"= {MAX_SUBSTEPS} (the work of one communication step); "
                             f"got {n!r}")
        object.__setattr__(self, "rtol", float(rtol))
        object.__setattr__(self, "substeps", int(n))


def is_model_exchange(md) -> bool:
    """True if the fmpy model description ``md`` is Model Exchange only."""
    return md.modelExchange is not None and md.coSimulation is None


class _Held:
    """The 'input' fmpy's CVODE wrapper applies: nothing, the master holds the inputs."""

    def apply(self, *args, **kwargs):
        return None


_STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal")


@dataclass(frozen=True)
class _MeState:
    """An ME FMU's state and the adapter's clock and next time event."""

    fmu_state: Any
    t: float
    next_event: float | None


class MeSlave:
    """An FMI 2.0 or 3.0 Model Exchange FMU with the co-simulation calls of ``FMU2Slave``.

    Parameters
    ----------
    md : fmpy.model_description.ModelDescription
        The FMU's model description (Model Exchange).
    unzip_dir : str
        Its extracted folder.
    instance_name : str
        The instance name.
    settings : MeSettings, optional
        Solver and tolerances.

    Examples
    --------
    >>> slave = MeSlave(md, folder, "plant")                    # doctest: +SKIP
    >>> slave.instantiate(); slave.setupExperiment(startTime=0.0)  # doctest: +SKIP
    """

    def __init__(self, md, unzip_dir: str, instance_name: str,
                 settings: MeSettings | None = None):
        from fmpy.fmi2 import FMU2Model
        from fmpy.fmi3 import FMU3Model

        if md.modelExchange is None:
            raise MeStepError(f"{md.modelName} is not a Model Exchange FMU")
        self.md = md
        self.settings = settings or MeSettings()
        self.version = md.fmiVersion
        self.fmi3 = self.version.startswith("3")
        self.nx = md.numberOfContinuousStates
        self.nz = md.numberOfEventIndicators
        self.instance_name = instance_name
        ident = md.modelExchange.modelIdentifier
        if self.fmi3:
            self.fmu = FMU3Model(guid=md.instantiationToken, unzipDirectory=unzip_dir,
                                 modelIdentifier=ident, instanceName=instance_name)
        else:
            self.fmu = FMU2Model(guid=md.guid, unzipDirectory=unzip_dir,
                                 modelIdentifier=ident, instanceName=instance_name)
        self.t0 = 0.0
        self.t = 0.0
        self.stop_time: float | None = None
        self.next_event: float | None = None
        self._solver = None
        self._x = np.zeros(self.nx)
        self._dx = np.zeros(self.nx)
        self._z = np.zeros(self.nz)
        self._z_new = np.zeros(self.nz)
        self.events = 0          # events handled (state and time), for diagnostics
        self.state_events = 0

    # ------------------------------------------------------------------ life cycle
    def instantiate(self, callbacks=None, loggingOn: bool = False, logMessage=None) -> None:
        """Instantiate (FMI 2.0: ``callbacks``; FMI 3.0: ``logMessage``)."""
        if self.fmi3:
            self.fmu.instantiate(loggingOn=loggingOn, logMessage=logMessage)
        else:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=loggingOn)

    @property
    def component(self):
        """The FMU's instance pointer (``fmi2Component`` / ``fmi3Instance``)."""
        return self.fmu.component

    def setupExperiment(self, tolerance=None, startTime: float = 0.0, stopTime=None) -> None:
        """Start (and stop) time, as ``FMU2Slave.setupExperiment``."""
        self.t0 = self.t = float(startTime)
        self.stop_time = stopTime
        if not self.fmi3:
            self.fmu.setupExperiment(tolerance=tolerance, startTime=startTime,
                                     stopTime=stopTime)

    def enterInitializationMode(self) -> None:
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=self.t0, stopTime=self.stop_time)
        else:
            self.fmu.enterInitializationMode()

    def exitInitializationMode(self) -> None:
        """Leave initialisation, run the initial event iteration, enter continuous time."""
        self.fmu.exitInitializationMode()
        self._event_iteration()
        self.fmu.enterContinuousTimeMode()
        self._get_x()
        self._get_z(self._z)
        if self.settings.solver == "cvode":
            from fmpy.sundials import CVodeSolver

            self._solver = CVodeSolver(
                nx=self.nx, nz=self.nz, get_x=self.fmu.getContinuousStates,
                set_x=self.fmu.setContinuousStates,
                get_dx=(self.fmu.getContinuousStateDerivatives if self.fmi3
                        else self.fmu.getDerivatives),
                get_z=self.fmu.getEventIndicators,
                get_nominals=self.fmu.getNominalsOfContinuousStates, set_time=self.fmu.setTime,
                input=_Held(), startTime=self.t0, relativeTolerance=self.settings.rtol,
                maxNumSteps=MAX_STEPS)

    def terminate(self) -> None:
        self.fmu.terminate()

    def freeInstance(self) -> None:
        self._solver = None
        self.fmu.freeInstance()

    def freeLibrary(self) -> None:
        self.fmu.freeLibrary()

    # ------------------------------------------------------------------ values (FMI 2.0 names)
    def setReal(self, vr: Sequence[int], values: Sequence[float]) -> None:
        (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)(vr, values)

    def getReal(self, vr: Sequence[int]) -> list[float]:
        return (self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal)(vr)

    def setInteger(self, vr: Sequence[int], values: Sequence[int]) -> None:
        (self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger)(vr, values)

    def getInteger(self, vr: Sequence[int]) -> list[int]:
        return (self.fmu.getInt32 if self.fmi3 else self.fmu.getInteger)(vr)

    def setBoolean(self, vr: Sequence[int], values: Sequence[bool]) -> None:
        self.fmu.setBoolean(vr, values)

    def getBoolean(self, vr: Sequence[int]) -> list[bool]:
        return self.fmu.getBoolean(vr)

    def setString(self, vr: Sequence[int], values: Sequence[str]) -> None:
        self.fmu.setString(vr, values)

    # ------------------------------------------------------------------ events
    def _event_iteration(self) -> None:
        need = True
        while need:
            if self.fmi3:
                need, terminate, _, _, defined, when = self.fmu.updateDiscreteStates()
            else:
                need, terminate, _, _, defined, when = self.fmu.newDiscreteStates()
            if terminate:
                raise MeStepError(f"{self.instance_name}: the FMU asked to terminate at "
                                  f"t = {self.t:.9g} s")
        self.next_event = float(when) if defined else None

    def _handle_event(self, t: float) -> None:
        self.fmu.enterEventMode()
        self._event_iteration()
        self.fmu.enterContinuousTimeMode()
        self.events += 1
        self._get_x()
        self._get_z(self._z)
        if self._solver is not None:
            self._solver.reset(t)

    def _get_x(self) -> None:
        self.fmu.getContinuousStates(self._x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                     self.nx)

    def _set_x(self, x: np.ndarray) -> None:
        self.fmu.setContinuousStates(np.ascontiguousarray(x).ctypes.data_as(
            ctypes.POINTER(ctypes.c_double)), self.nx)

    def _get_dx(self) -> np.ndarray:
        ptr = self._dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        (self.fmu.getContinuousStateDerivatives if self.fmi3
         else self.fmu.getDerivatives)(ptr, self.nx)
        return self._dx.copy()

    def _get_z(self, out: np.ndarray) -> None:
        if self.nz:
            self.fmu.getEventIndicators(out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                        self.nz)

    # ------------------------------------------------------------------ stepping
    def _targets(self, t_end: float) -> float:
        """The next point to integrate to: the next time event if before t_end."""
        tol = 1e-12 * max(1.0, abs(t_end))
        if self.next_event is not None and self.next_event < t_end - tol:
            return self.next_event
        return t_end

    def _time_event_due(self, t: float) -> bool:
        tol = 1e-12 * max(1.0, abs(t))
        return self.next_event is not None and t >= self.next_event - tol

    def doStep(self, currentCommunicationPoint: float, communicationStepSize: float,
               noSetFMUStatePriorToCurrentPoint: bool = True) -> None:
        """Integrate from t to t + h with the inputs held; events inside handled.

        Raises
        ------
        MeStepError
            If the communication point is not the FMU's time, the solver fails, or
            the event loop runs away.
        Exception
            What fmpy raises when an FMI call returns an error.
        """
        t, h = float(currentCommunicationPoint), float(communicationStepSize)
        if not abs(t - self.t) <= 1e-9 * max(1.0, abs(t)) + 1e-6 * h:
            raise MeStepError(f"{self.instance_name}: doStep at t = {t:.12g} s, but the FMU "
                              f"is at t = {self.t:.12g} s")
        t_end = t + h
        self._step = h
        self.fmu.setTime(t)
        self._get_x()
        self._get_z(self._z)  # inputs were set: indicators at t with the new inputs
        if self._solver is not None:
            self._solver.reset(t)
        events = 0
        while True:
            target = self._targets(t_end)
            t_reached, state_event = self._advance(t, target)
            t = t_reached
            self.fmu.setTime(t)
            if state_event:
                self.state_events += 1
            if state_event or self._time_event_due(t):
                self._handle_event(t)
                events += 1
                if events > MAX_EVENTS:
                    raise MeStepError(f"{self.instance_name}: more than {MAX_EVENTS} events "
                                      f"in the step from {currentCommunicationPoint:.9g} s "
                                      f"(chattering?)")
            if t >= t_end - 1e-12 * max(1.0, abs(t_end)):
                break
        # the clock as t0 + n h at the end of the step, so the next call matches exactly
        self.t = t_end

    def _advance(self, t: float, target: float) -> tuple[float, bool]:
        """Integrate from t towards target; (time reached, a state event happened)."""
        if self._solver is not None:
            try:
                state_event, _, t_reached = self._solver.step(t, target)
            except RuntimeError as exc:
                raise MeStepError(f"{self.instance_name}: CVODE failed between "
                                  f"t = {t:.9g} s and {target:.9g} s: {exc}") from None
            if not state_event:
                t_reached = target
            return t_reached, bool(state_event)
        return self._fixed(t, target)

    def _fixed(self, t: float, target: float) -> tuple[float, bool]:
        """RK4 or Euler substeps from t to target (the substep length from the
        communication step); stops after the substep in which an indicator changed sign."""
        dt_max = self._h_sub
        n = max(1, int(np.ceil((target - t) / dt_max - 1e-9)))
        dt = (target - t) / n
        rk4 = self.settings.solver == "rk4"
        for k in range(n):
            tk = t + k * dt
            x0 = self._x.copy()
            if rk4:
                k1 = self._rhs(tk, x0)
                k2 = self._rhs(tk + dt / 2, x0 + dt / 2 * k1)
                k3 = self._rhs(tk + dt / 2, x0 + dt / 2 * k2)
                k4 = self._rhs(tk + dt, x0 + dt * k3)
                x1 = x0 + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            else:
                x1 = x0 + dt * self._rhs(tk, x0)
            t1 = t + (k + 1) * dt if k < n - 1 else target
            self.fmu.setTime(t1)
            self._set_x(x1)
            self._x[:] = x1
            self._get_z(self._z_new)
            if np.any(np.signbit(self._z_new) != np.signbit(self._z)):
                self._z[:] = self._z_new
                return t1, True
            self._z[:] = self._z_new
        return target, False

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        self.fmu.setTime(t)
        self._set_x(x)
        return self._get_dx()

    @property
    def _h_sub(self) -> float:
        """Longest fixed substep: the current communication step / substeps."""
        return self._step / self.settings.substeps

    _step = 1e-3

    # ------------------------------------------------------------------ FMU state
    def getFMUState(self) -> _MeState:
        """The FMU's state with the adapter's clock and next time event."""
        get = self.fmu.getFMUState if self.fmi3 else self.fmu.getFMUstate
        return _MeState(get(), self.t, self.next_event)

    def setFMUState(self, state: _MeState) -> None:
        """Restore a state of :meth:`getFMUState` or :meth:`deserializeFMUState`."""
        (self.fmu.setFMUState if self.fmi3 else self.fmu.setFMUstate)(state.fmu_state)
        self.t, self.next_event = state.t, state.next_event
        self._get_x()
        self._get_z(self._z)
        if self._solver is not None:
            self._solver.reset(self.t)

    def freeFMUState(self, state: _MeState) -> None:
        (self.fmu.freeFMUState if self.fmi3 else self.fmu.freeFMUstate)(state.fmu_state)

    def serializeFMUState(self, state: _MeState) -> bytes:
        """The FMU's serialised state after 16 bytes: the clock and the next time event
        (NaN if none), little-endian doubles."""
        ser = self.fmu.serializeFMUState if self.fmi3 else self.fmu.serializeFMUstate
        head = np.array([state.t, np.nan if state.next_event is None else state.next_event],
                        dtype="<f8").tobytes()
        return head + bytes(ser(state.fmu_state))

    def deserializeFMUState(self, data: bytes) -> _MeState:
        """A state from :meth:`serializeFMUState` bytes (the FMU checks its part)."""
        if len(data) < 16:
            raise MeStepError(f"{self.instance_name}: {len(data)} bytes are not a serialised "
                              "state (shorter than its 16-byte header)")
        t, nxt = np.frombuffer(data[:16], dtype="<f8")
        deser = self.fmu.deserializeFMUState if self.fmi3 else self.fmu.deSerializeFMUstate
        return _MeState(deser(bytes(data[16:])), float(t),
                        None if np.isnan(nxt) else float(nxt))

    # ------------------------------------------------------------------ raw functions
    def raw_functions(self) -> Any:
        """:class:`sea_fmu.cosim.fmi.RawFunctions` for the master's step loop.

        The getters and setters are the FMU's own ctypes functions (FMI 2.0) or thin
        wrappers adding ``nValues`` (FMI 3.0); ``do_step`` integrates (:meth:`doStep`)
        and returns an FMI status instead of raising.
        """
        from sea_fmu.cosim.fmi import RawFunctions

        f = self.fmu._functions if hasattr(self.fmu, "_functions") else {}
        if self.fmi3:
            get_f = self.fmu.fmi3GetFloat64
            set_f = self.fmu.fmi3SetFloat64
            get_i = self.fmu.fmi3GetInt32
            get_b3 = self.fmu.fmi3GetBoolean

            def set_real(c, vr, n, buf):
                return set_f(c, vr, n, buf, n)

            def get_real(c, vr, n, buf):
                return get_f(c, vr, n, buf, n)

            def get_int(c, vr, n, buf):
                return get_i(c, vr, n, buf, n)

            def get_bool(c, vr, n, buf):
                tmp = (ctypes.c_bool * max(1, n))()
                s = get_b3(c, vr, n, tmp, n)
                for i in range(n):
                    buf[i] = 1 if tmp[i] else 0
                return s
        else:
            set_real, get_real = f["fmi2SetReal"], f["fmi2GetReal"]
            get_int, get_bool = f["fmi2GetInteger"], f["fmi2GetBoolean"]
        return RawFunctions(self.fmu.component, set_real, get_real, get_int, get_bool,
                            self._raw_do_step)

    def _raw_do_step(self, component, t: float, h: float, flag) -> int:
        try:
            self.doStep(t, h)
        except MeStepError as exc:
            self._log_error(str(exc))
            return 3
        except Exception as exc:  # fmpy's FMICallException: the FMU logged why
            return int(getattr(exc, "status", 3) or 3)
        return 0

    #: Called with (instance name, message) when doStep fails in the raw loop.
    error_sink: Callable[[str, str], None] | None = None

    def _log_error(self, message: str) -> None:
        if self.error_sink is not None:
            self.error_sink(self.instance_name, message)


def instantiate(info, name: str, settings: MeSettings | None = None) -> MeSlave:
    """A :class:`MeSlave` of ``info``'s Model Exchange FMU, instantiated with logging on
    and the process-wide callbacks of :func:`sea_fmu.cosim.fmi.callbacks` (as
    :func:`sea_fmu.cosim.fmi.instantiate` makes a co-simulation instance).

    Parameters
    ----------
    info : sea_fmu.cosim.fmi.ModelInfo
        The FMU (its model description must declare ModelExchange).
    name : str
        The instance name.
    settings : MeSettings, optional
        Solver and tolerances (default CVODE, rtol :data:`RTOL`).

    Raises
    ------
    MeStepError
        If the FMU is not Model Exchange.
    Exception
        What fmpy raises when the library cannot be loaded or instantiation fails.
    """
    from sea_fmu.cosim import fmi

    slave = MeSlave(info.description, fmi.extract(info.path), name, settings)
    try:
        if slave.fmi3:  # its messages routed by instance name, as FMI 2.0 ones are
            slave.instantiate(loggingOn=True, logMessage=fmi.fmi3_logger(name))
        else:
            slave.instantiate(callbacks=fmi.callbacks(), loggingOn=True)
    except Exception:
        with contextlib.suppress(Exception):
            slave.freeLibrary()
        raise
    return slave
