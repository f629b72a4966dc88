"""The sampled SEA controller: torque (2-DOF or PI) or impedance, with compensator.

Each sample, with the inputs read at the sample instant:

    tau_d = tau_ref                                          (mode 0, torque)
    tau_d = I_d (phi_L_ref - phi_L) - B_d omega_L_est        (mode 1, impedance)
    r     = tau_d - C_L phi_L     if the compensator is on, else tau_d
    omega_d = sat(C1 r - C2 tau_meas)                        (anti-windup: sea_fmu.core.discrete)

``omega_L_est`` is the filtered derivative ``s/(T_f s + 1)`` of the measured load
angle (the controller has no velocity input). The command is held over the next
sample (the FMU outputs it for ``[t, t + Ts)``).

Inputs out of range
-------------------
A linear controller passes an input spike into its state: one ``tau_meas`` of 1e100
would hold the command saturated for seconds, one of 1e308 would make it NaN for
ever. So a sample is refused (:class:`~sea_fmu.core.errors.ParameterError` naming the
largest input, the controller state left as it was) when the command it asks for
before saturation is not finite or exceeds :data:`COMMAND_LIMIT_RATIO` ``* omega_max``,
either at this sample or, through the new state, at the next sample with the inputs
held (which catches a block without direct feedthrough, e.g. ``C2`` with ZOH). Inputs
are finite numbers below ``COMMAND_LIMIT_RATIO`` times anything the paper's SEA
sees, so a sample that passes leaves a state the controller recovers from. While
``|tau_ref| + |phi_L_ref| + |tau_meas| + |phi_L_meas| <= 1e3`` the sample runs without
the snapshot (the fast path) and only this sample's command is checked.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any

import numpy as np

from .discrete import (
    METHOD_CODES,
    DiscreteBlock,
    DiscreteTorqueController,
    Method,
    check_sampled_loop,
)
from .errors import ParameterError
from .impedance import CompensatorKind, compensator
from .model import Rational
from .params import DesignWeights, PIGains, SeaParams, check_value
from .synthesis import PADE_ORDER, Structure, TorqueDesign, check_pade_order, design

#: Sample times a controller accepts [s], the one rule of ``Ts`` (a SeaController's
#: parameter, ``sea-fmu design`` and ``sea-fmu build --native --set Ts=...``): three
#: decades either side of the paper's 1 ms. Outside, discretising C1, C2 and the plant
#: is not meaningful in double precision (measured: at 1e-20 s the default 2-DOF loop
#: is reported unstable, at 1e50 s the discretisation overflows).
TS_RANGE = (1e-6, 1.0)


def check_sample_time(Ts: Any) -> float:
    """``Ts`` [s] checked: a finite number > 0 (:func:`~.params.check_value`), then within
    :data:`TS_RANGE`; the native controller's C applies the same checks with the same words.

    Examples
    --------
    >>> check_sample_time(1e-30)
    Traceback (most recent call last):
    ...
    sea_fmu.core.errors.ParameterError: Ts: must be >= 1e-06, got 1e-30
    """
    return check_value("Ts", check_value("Ts", Ts), minimum=TS_RANGE[0], strict=False,
                       maximum=TS_RANGE[1])


#: A sample whose command before saturation exceeds this multiple of ``omega_max`` is
#: refused: its inputs are far outside any range the design was made for (the paper's
#: 0.033 N.m reference step asks for about 66 rad/s, 1.3 omega_max).
COMMAND_LIMIT_RATIO = 1e6
#: Below this sum of the inputs' magnitudes a sample takes the fast path (no snapshot).
_FAST_INPUTS = 1e3
_INPUT_NAMES = ("tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas")


#: A communication step of the sampled controller is a whole number ``m`` of samples:
#: ``m = round(h / Ts)``, ``|h / Ts - m| <= SAMPLE_RTOL m``, ``1 <= m <= MAX_SAMPLES_PER_STEP``
#: (the native controller, ``fmi2_cs.c``, applies the same arithmetic in C).
SAMPLE_RTOL = 1e-9
#: Most samples one communication step may run (bounded work per step).
MAX_SAMPLES_PER_STEP = 100_000
#: The rule, as the FMUs' model descriptions state it.
STEP_RULE = ("Communication steps: any whole number m >= 1 of samples Ts (h/Ts an integer "
             f"within a relative {SAMPLE_RTOL:g}, m <= {MAX_SAMPLES_PER_STEP}); the inputs are "
             "held over the step and the outputs are those of its last sample; other steps "
             "are refused.")


def samples_per_step(h: float, Ts: float) -> tuple[int, str | None]:
    """How many samples ``Ts`` a communication step ``h`` holds (:data:`STEP_RULE`).

    Parameters
    ----------
    h : float
        Communication step size [s].
    Ts : float
        Sample time [s], > 0.

    Returns
    -------
    (int, str or None)
        ``(m, None)`` for a step of ``m`` samples, else ``(0, reason)``.
    """
    if not 0.0 < h < math.inf:
        return 0, f"communication step size must be finite and > 0, got {h!r} s"
    ratio = h / Ts
    m = round(ratio) if math.isfinite(ratio) else 0
    if m < 1 or not abs(ratio - m) <= SAMPLE_RTOL * m:
        return 0, (f"communication step size {h!r} s is not a whole number of samples "
                   f"Ts = {Ts!r} s (h/Ts = {ratio:.12g})")
    if m > MAX_SAMPLES_PER_STEP:
        return 0, (f"communication step size {h!r} s is {ratio:.6g} samples of Ts = {Ts!r} s, "
                   f"more than the {MAX_SAMPLES_PER_STEP} one step may run")
    return m, None


class Mode(IntEnum):
    """Controller mode (the SeaController FMU's ``mode`` code)."""

    TORQUE = 0
    IMPEDANCE = 1


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller is built from.

    Parameters
    ----------
    mode : Mode
        0 torque, 1 impedance.
    structure : Structure
        0 2-DOF, 1 PI.
    sea : SeaParams
        Plant parameters used for the design.
    weights : DesignWeights
        2-DOF weights rho, lam, k.
    gains : PIGains
        PI gains Kp, Ki.
    Ts : float
        Sample time [s].
    I_d : float
        Virtual stiffness [N.m/rad].
    B_d : float
        Virtual damping [N.m.s/rad].
    compensator : bool
        Subtract ``C_L phi_L`` from the torque reference (paper Fig. 6b).
    compensator_kind : CompensatorKind
        0: the paper's ``C_L = G2``; 1: the inverse compensator that renders
        ``I_d`` exactly below ``compensator_cutoff_hz`` (see :mod:`sea_fmu.core.impedance`).
    compensator_cutoff_hz : float
        Low-pass corner of the inverse compensator [Hz].
    method : Method
        Discretisation, Tustin or ZOH.
    T_f : float
        Time constant of the velocity estimate's filter [s].
    pade_order : int
        Order of the Pade approximant of the plant's input delay ``sea.T_d`` in the
        design (1 to :data:`~sea_fmu.core.synthesis.PADE_ORDER_MAX`; unused for
        ``T_d = 0``).
    """

    mode: Mode = Mode.TORQUE
    structure: Structure = Structure.TWO_DOF
    sea: SeaParams = field(default_factory=SeaParams)
    weights: DesignWeights = field(default_factory=DesignWeights)
    gains: PIGains = field(default_factory=PIGains)
    Ts: float = 1e-3
    I_d: float = 0.0484
    B_d: float = 0.0
    compensator: bool = True
    compensator_kind: CompensatorKind = CompensatorKind.PAPER
    compensator_cutoff_hz: float = 100.0
    method: Method = Method.TUSTIN
    T_f: float = 2e-3
    pade_order: int = PADE_ORDER

    def __post_init__(self):
        for name, enum in (("mode", Mode), ("structure", Structure),
                           ("compensator_kind", CompensatorKind)):
            value = getattr(self, name)
            try:
                object.__setattr__(self, name, enum(int(value)))
            except (TypeError, ValueError):
                codes = ", ".join(f"{m.value} {m.name.lower()}" for m in enum)
                raise ParameterError(name, f"must be one of {codes}; got {value!r}") from None
        object.__setattr__(self, "Ts", check_sample_time(self.Ts))
        object.__setattr__(self, "I_d", check_value("I_d", self.I_d, strict=False))
        object.__setattr__(self, "B_d", check_value("B_d", self.B_d, strict=False))
        object.__setattr__(self, "T_f", check_value("T_f", self.T_f))
        object.__setattr__(self, "pade_order", check_pade_order(self.pade_order))
        object.__setattr__(self, "compensator_cutoff_hz",
                           check_value("compensator_cutoff_hz", self.compensator_cutoff_hz))
        try:
            object.__setattr__(self, "method", Method(self.method))
        except ValueError:
            raise ParameterError("method",
                                 f"must be 'tustin' or 'zoh', got {self.method!r}") from None

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> ControllerConfig:
        """The configuration of a SeaController FMU from its parameter values.

        Parameters
        ----------
        values : mapping
            FMU parameter name -> value (``J_A`` ... ``omega_max``, ``rho``, ``lam``,
            ``k``, ``Kp``, ``Ki``, ``mode``, ``structure``, ``Ts``, ``I_d``, ``B_d``,
            ``compensator``, ``compensator_kind``, ``compensator_cutoff_hz``,
            ``method`` as its Integer code or name, ``T_f``, ``T_d``, ``pade_order``);
            missing names take the
            defaults, unknown ones are ignored.

        Raises
        ------
        ParameterError
            Naming the first invalid value.
        """
        v = dict(values)
        if "method" in v and not isinstance(v["method"], str):
            code = v["method"]
            if isinstance(code, bool) or code not in METHOD_CODES:
                codes = ", ".join(f"{k} {name}" for k, name in METHOD_CODES.items())
                raise ParameterError("method", f"must be one of {codes}; got {code!r}")
            v["method"] = METHOD_CODES[code]
        pick = lambda cls_, names: cls_(**{n: v[n] for n in names if n in v})  # noqa: E731
        names = [f.name for f in fields(cls) if f.name not in ("sea", "weights", "gains")]
        kwargs = {n: v[n] for n in names if n in v}
        if "compensator" in kwargs:
            kwargs["compensator"] = bool(kwargs["compensator"])
        return cls(sea=pick(SeaParams, [f.name for f in fields(SeaParams)]),
                   weights=pick(DesignWeights, ("rho", "lam", "k")),
                   gains=pick(PIGains, ("Kp", "Ki")), **kwargs)


class SeaControllerModel:
    """Runs the sampled controller of :class:`ControllerConfig`.

    The design (C1, C2, C_L) is synthesised here, from the configuration's own
    plant parameters and weights.

    Raises
    ------
    ParameterError, DesignError
        If the configuration is invalid or cannot be designed.
    """

    def __init__(self, config: ControllerConfig = ControllerConfig()):
        self.config = config
        self.design: TorqueDesign = design(config.structure, config.sea, config.weights,
                                           config.gains, config.pade_order)
        check_sampled_loop(self.design, config.Ts, config.method)
        self.torque = DiscreteTorqueController(self.design, config.Ts,
                                               config.sea.omega_max, config.method)
        C_L = compensator(self.design, config.compensator_kind, config.I_d,
                          config.compensator_cutoff_hz)
        self.compensator = DiscreteBlock(C_L, config.Ts, config.method)
        self.velocity = DiscreteBlock(Rational(np.array([1.0, 0.0]), np.array([config.T_f, 1.0])),
                                      config.Ts, config.method)
        self.omega_d = 0.0
        self.tau_d = 0.0
        #: Largest command magnitude before saturation a sample may ask for [rad/s].
        self.command_limit = COMMAND_LIMIT_RATIO * config.sea.omega_max

    def step(self, tau_ref: float, phi_L_ref: float, tau_meas: float, phi_L_meas: float) -> float:
        """One sample: read the inputs, return the saturated command ``omega_d`` [rad/s].

        Parameters
        ----------
        tau_ref : float
            Torque reference, torque mode [N.m].
        phi_L_ref : float
            Reference load angle, impedance mode [rad].
        tau_meas : float
            Measured spring torque [N.m].
        phi_L_meas : float
            Measured load angle [rad].

        Raises
        ------
        ParameterError
            If an input is not finite, or asks for a command beyond
            :attr:`command_limit` (names the input; see the module notes); the state is
            unchanged. Naming ``state`` if the controller's own state was out of range.
        """
        if not abs(tau_ref) + abs(phi_L_ref) + abs(tau_meas) + abs(phi_L_meas) <= _FAST_INPUTS:
            return self._guarded_step(tau_ref, phi_L_ref, tau_meas, phi_L_meas)
        u = self._sample(tau_ref, phi_L_ref, tau_meas, phi_L_meas)
        if not -self.command_limit <= u <= self.command_limit:
            raise ParameterError("state", f"the controller state asks for a command of {u:g} "
                                 f"rad/s, beyond {COMMAND_LIMIT_RATIO:g} x omega_max = "
                                 f"{self.command_limit:g} rad/s, with inputs of normal size: "
                                 "the state was out of range before this sample")
        return self.omega_d

    def _sample(self, tau_ref: float, phi_L_ref: float, tau_meas: float,
                phi_L_meas: float) -> float:
        """Run one sample; return the command before saturation [rad/s]."""
        cfg = self.config
        omega_L = self.velocity.step(phi_L_meas)
        if cfg.mode is Mode.IMPEDANCE:
            self.tau_d = cfg.I_d * (phi_L_ref - phi_L_meas) - cfg.B_d * omega_L
        else:
            self.tau_d = tau_ref
        comp = self.compensator.step(phi_L_meas)
        r = self.tau_d - comp if cfg.compensator else self.tau_d
        out = self.torque.step(r, tau_meas)
        self.omega_d = out.omega_d
        return out.unsaturated

    def _guarded_step(self, tau_ref: float, phi_L_ref: float, tau_meas: float,
                      phi_L_meas: float) -> float:
        """A sample with large or non-finite inputs: checked, refused with the state kept."""
        inputs = (tau_ref, phi_L_ref, tau_meas, phi_L_meas)
        for name, v in zip(_INPUT_NAMES, inputs, strict=True):
            if not math.isfinite(v):
                raise ParameterError(name, f"input must be finite, got {v!r}")
        before = self._snapshot()
        lim = self.command_limit
        with np.errstate(all="ignore"):
            u = self._sample(*inputs)
            where = "at this sample"
            if -lim <= u <= lim:
                after = self._snapshot()
                u = self._sample(*inputs)
                where = "at the next sample with the inputs held (through the controller state)"
                self._restore(after)
        if -lim <= u <= lim:
            return self.omega_d
        self._restore(before)
        name, value = max(zip(_INPUT_NAMES, inputs, strict=True), key=lambda nv: abs(nv[1]))
        raise ParameterError(name, f"input {value:g} asks for a command of {u:g} rad/s {where}, "
                             f"beyond {COMMAND_LIMIT_RATIO:g} x omega_max = {lim:g} rad/s; the "
                             "sample is refused and the controller state is unchanged")

    def _snapshot(self) -> tuple:
        return (self.torque.x, self.compensator.x, self.velocity.x, self.omega_d, self.tau_d)

    def _restore(self, snap: tuple) -> None:
        (self.torque.x, self.compensator.x, self.velocity.x, self.omega_d,
         self.tau_d) = snap

    def get_state(self) -> dict:
        """Complete internal state (a deep copy) for rollback."""
        return copy.deepcopy({"torque": self.torque.x, "compensator": self.compensator.x,
                              "velocity": self.velocity.x, "omega_d": self.omega_d,
                              "tau_d": self.tau_d})

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state from :meth:`get_state`.

        Raises
        ------
        ParameterError
            Naming ``state`` if it is malformed: a missing key, a block state of the
            wrong size, or a value that is not a finite number. The controller is left
            unchanged.
        """
        blocks = {"torque": self.torque, "compensator": self.compensator,
                  "velocity": self.velocity}
        try:
            xs = {}
            for key, block in blocks.items():
                x = np.array(state[key], dtype=float)
                if x.shape != block.x.shape:
                    raise ParameterError("state", f"{key} has shape {x.shape}, this controller's "
                                         f"has {block.x.shape}")
                xs[key] = x
            scalars = {key: float(state[key]) for key in ("omega_d", "tau_d")}
        except ParameterError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError("state", f"malformed controller state ({exc!r})") from None
        for key, value in (*xs.items(), *scalars.items()):
            if not np.all(np.isfinite(value)):
                raise ParameterError("state", f"{key} is not finite: {value!r}")
        for key, block in blocks.items():
            block.x = xs[key]
        self.omega_d, self.tau_d = scalars["omega_d"], scalars["tau_d"]
