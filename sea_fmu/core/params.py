"""Parameters of the cable-driven SEA, with the paper's Table 1 as defaults.

All values are SI and expressed as rotation about the cable winch (x = r * phi).
Every dataclass validates itself on construction and raises
:class:`~sea_fmu.core.errors.ParameterError` naming the offending field.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .errors import ParameterError


def check_value(name: str, value: Any, *, minimum: float | None = 0.0,
                strict: bool = True, maximum: float | None = None) -> float:
    """Return ``value`` as a float if it is finite and within bounds.

    Parameters
    ----------
    name : str
        Field name used in the error message.
    value : float
        Value to check.
    minimum : float or None
        Lower bound (``None`` for none).
    strict : bool
        If true the lower bound is exclusive.
    maximum : float or None
        Inclusive upper bound (``None`` for none).

    Raises
    ------
    ParameterError
        If the value is not a finite real number or lies out of bounds.
    """
    if isinstance(value, bool):
        raise ParameterError(name, f"expected a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(name, f"must be finite, got {v!r}")
    if minimum is not None:
        if strict and not v > minimum:
            raise ParameterError(name, f"must be > {minimum:g}, got {v:g}")
        if not strict and not v >= minimum:
            raise ParameterError(name, f"must be >= {minimum:g}, got {v:g}")
    if maximum is not None and v > maximum:
        raise ParameterError(name, f"must be <= {maximum:g}, got {v:g}")
    return v


class _Validated:
    """Mixin: ``replace`` with validation and a plain-dict view."""

    def with_(self, **changes: Any):
        """Return a copy with ``changes`` applied (validated)."""
        known = {f.name for f in fields(self)}  # type: ignore[arg-type]
        for name in changes:
            if name not in known:
                raise ParameterError(name, f"unknown parameter of {type(self).__name__}; "
                                     f"known: {', '.join(sorted(known))}")
        return replace(self, **changes)  # type: ignore[type-var]

    def as_dict(self) -> dict[str, float]:
        return asdict(self)  # type: ignore[call-overload]


@dataclass(frozen=True)
class SeaParams(_Validated):
    """Drive, servo and spring parameters (paper Table 1 and Section II).

    Parameters
    ----------
    J_A : float
        Reflected total inertia of motor and gear at the winch [kg.m2].
    b_f : float
        Reflected viscous friction [N.m.s/rad].
    K_s : float
        Equivalent stiffness of the two springs at the winch [N.m/rad].
    K_pv : float
        Proportional gain of the servo's PI velocity loop [N.m.s/rad].
    K_iv : float
        Integral gain of the servo's PI velocity loop [N.m/rad].
    omega_max : float
        Saturation of the velocity command [rad/s].
    r_winch : float
        Radius of the cable winch [m].
    gear_ratio : float
        Gear head ratio [1] (informative; the model is at the winch).
    """

    J_A: float = 6.90e-4
    b_f: float = 0.0059
    K_s: float = 2 * 0.0242
    K_pv: float = 0.0457
    K_iv: float = 1.3455
    omega_max: float = 50.0
    r_winch: float = 7.25e-3
    gear_ratio: float = 14.0

    def __post_init__(self):
        for f in fields(self):
            minimum, strict = (0.0, False) if f.name == "b_f" else (0.0, True)
            object.__setattr__(self, f.name,
                               check_value(f.name, getattr(self, f.name),
                                           minimum=minimum, strict=strict))


@dataclass(frozen=True)
class MechanismParams(_Validated):
    """Cable, spring, handle and sensor details used only by the physical plant.

    Parameters
    ----------
    spring_free_length : float
        Free length of each spring [m] (paper: 87.7 mm).
    spring_max_length : float
        Maximum length of each spring [m] (paper: 224.7 mm).
    spring_pretension : float
        Pre-extension of each spring at the reference position [m]
        (paper: half the travel, 68.5 mm).
    stop_stiffness_ratio : float
        Stiffness of the end stop reached at the spring's maximum length, as a
        multiple of the spring's own stiffness [1].
    J_L : float
        Inertia of handle and slider at the winch [kg.m2] (free-handle mode).
    b_L : float
        Viscous friction of the slider at the winch [N.m.s/rad].
    encoder_resolution : float
        Resolution of the linear encoders [m] (paper: 5 um); 0 disables quantisation.
    """

    spring_free_length: float = 87.7e-3
    spring_max_length: float = 224.7e-3
    spring_pretension: float = 68.5e-3
    stop_stiffness_ratio: float = 100.0
    J_L: float = 2.6e-5
    b_L: float = 2.0e-4
    encoder_resolution: float = 5e-6

    def __post_init__(self):
        for f in fields(self):
            nonneg = f.name in ("b_L", "encoder_resolution", "spring_pretension")
            object.__setattr__(self, f.name,
                               check_value(f.name, getattr(self, f.name),
                                           strict=not nonneg))
        travel = self.spring_max_length - self.spring_free_length
        if travel <= 0:
            raise ParameterError("spring_max_length",
                                 f"must exceed spring_free_length ({self.spring_free_length:g} m)")
        if self.spring_pretension > travel:
            raise ParameterError("spring_pretension",
                                 f"must not exceed the spring travel {travel:g} m")

    @property
    def spring_travel(self) -> float:
        """Extension range of one spring [m]."""
        return self.spring_max_length - self.spring_free_length


@dataclass(frozen=True)
class DesignWeights(_Validated):
    """Weights of the H2 2-DOF design (paper Section III-A, steps 2-3).

    Parameters
    ----------
    rho : float
        Weight of control effort against tracking error [1] (paper: 0.0005).
    lam : float
        Weight of load disturbance against reference [1] (paper: 1).
    k : float
        Weight of measurement noise against reference [1] (paper: 1).
    """

    rho: float = 0.0005
    lam: float = 1.0
    k: float = 1.0

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, check_value(f.name, getattr(self, f.name)))


@dataclass(frozen=True)
class PIGains(_Validated):
    """PI torque controller ``C_tau = Kp + Ki/s`` (paper: 204 + 111/s).

    Parameters
    ----------
    Kp : float
        Proportional gain [rad/s per N.m].
    Ki : float
        Integral gain [rad/s per N.m.s].
    """

    Kp: float = 204.0
    Ki: float = 111.0

    def __post_init__(self):
        object.__setattr__(self, "Kp", check_value("Kp", self.Kp))
        object.__setattr__(self, "Ki", check_value("Ki", self.Ki, strict=False))
