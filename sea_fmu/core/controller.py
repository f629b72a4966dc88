"""The sampled SEA controller: torque (2-DOF or PI) or impedance, with compensator.

Each sample, with the inputs read at the sample instant:

    tau_d = tau_ref                                          (mode 0, torque)
    tau_d = I_d (phi_L_ref - phi_L) - B_d omega_L_est        (mode 1, impedance)
    r     = tau_d - C_L phi_L     if the compensator is on, else tau_d
    omega_d = sat(C1 r - C2 tau_meas)                        (anti-windup: sea_fmu.core.discrete)

``omega_L_est`` is the filtered derivative ``s/(T_f s + 1)`` of the measured load
angle (the controller has no velocity input). The command is held over the next
sample (the FMU outputs it for ``[t, t + Ts)``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any

import numpy as np

from .discrete import METHOD_CODES, DiscreteBlock, DiscreteTorqueController, Method
from .errors import ParameterError
from .impedance import CompensatorKind, compensator
from .model import Rational
from .params import DesignWeights, PIGains, SeaParams, check_value
from .synthesis import Structure, TorqueDesign, design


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

    def __post_init__(self):
        for name, enum in (("mode", Mode), ("structure", Structure),
                           ("compensator_kind", CompensatorKind)):
            value = getattr(self, name)
            try:
                object.__setattr__(self, name, enum(int(value)))
            except (TypeError, ValueError):
                codes = ", ".join(f"{m.value} {m.name.lower()}" for m in enum)
                raise ParameterError(name, f"must be one of {codes}; got {value!r}") from None
        object.__setattr__(self, "Ts", check_value("Ts", self.Ts))
        object.__setattr__(self, "I_d", check_value("I_d", self.I_d, strict=False))
        object.__setattr__(self, "B_d", check_value("B_d", self.B_d, strict=False))
        object.__setattr__(self, "T_f", check_value("T_f", self.T_f))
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
            ``method`` as its Integer code or name, ``T_f``); missing names take the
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
                                           config.gains)
        self.torque = DiscreteTorqueController(self.design, config.Ts, config.sea.omega_max,
                                               config.method)
        C_L = compensator(self.design, config.compensator_kind, config.I_d,
                          config.compensator_cutoff_hz)
        self.compensator = DiscreteBlock(C_L, config.Ts, config.method)
        self.velocity = DiscreteBlock(Rational(np.array([1.0, 0.0]), np.array([config.T_f, 1.0])),
                                      config.Ts, config.method)
        self.omega_d = 0.0
        self.tau_d = 0.0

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
            If an input is not finite (names the input).
        """
        if not math.isfinite(tau_ref + phi_L_ref + tau_meas + phi_L_meas):
            for name, v in (("tau_ref", tau_ref), ("phi_L_ref", phi_L_ref),
                            ("tau_meas", tau_meas), ("phi_L_meas", phi_L_meas)):
                if not math.isfinite(v):
                    raise ParameterError(name, f"input must be finite, got {v!r}")
        cfg = self.config
        omega_L = self.velocity.step(phi_L_meas)
        if cfg.mode is Mode.IMPEDANCE:
            self.tau_d = cfg.I_d * (phi_L_ref - phi_L_meas) - cfg.B_d * omega_L
        else:
            self.tau_d = tau_ref
        comp = self.compensator.step(phi_L_meas)
        r = self.tau_d - comp if cfg.compensator else self.tau_d
        self.omega_d = self.torque.step(r, tau_meas).omega_d
        return self.omega_d

    def get_state(self) -> dict:
        """Complete internal state (a deep copy) for rollback."""
        return copy.deepcopy({"torque": self.torque.x, "compensator": self.compensator.x,
                              "velocity": self.velocity.x, "omega_d": self.omega_d,
                              "tau_d": self.tau_d})

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state`."""
        state = copy.deepcopy(state)
        self.torque.x = state["torque"]
        self.compensator.x = state["compensator"]
        self.velocity.x = state["velocity"]
        self.omega_d = state["omega_d"]
        self.tau_d = state["tau_d"]
