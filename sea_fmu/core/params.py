"""Parameters of the cable-driven SEA, with the paper's Table 1 as defaults.

All values are SI and expressed as rotation about the cable winch (x = r * phi).
Every dataclass validates itself on construction and raises
:class:`~sea_fmu.core.errors.ParameterError` naming the offending field.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .errors import ParameterError, SeaFmuError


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


#: Largest input delay ``T_d`` a plant or a design accepts [s]. An SEA's servo and bus
#: latency is of the order of milliseconds; 50 ms is about the largest delay the
#: highest-order Pade approximant a design may use (order 4) represents within 1 deg
#: at the paper's 12.2 Hz bandwidth (``w T_d`` = 3.8 of at most 4.56; see
#: :data:`sea_fmu.core.synthesis.PADE_ORDER_MAX`); beyond it a value is more likely
#: milliseconds entered as seconds than a rig. It also bounds the plant's delay line:
#: at most ``T_D_MAX / h + 2`` pending commands for a communication step ``h``.
T_D_MAX = 0.05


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
    T_d : float
        Pure input delay of the actuator on the velocity command ``omega_d`` [s]
        (servo and communication latency; 0 in the paper's model), ``0 <= T_d <=``
        :data:`T_D_MAX`. The plant delays ``omega_d`` by exactly ``T_d``; a
        controller designed for these parameters uses a Pade approximation of it.
    """

    J_A: float = 6.90e-4
    b_f: float = 0.0059
    K_s: float = 2 * 0.0242
    K_pv: float = 0.0457
    K_iv: float = 1.3455
    omega_max: float = 50.0
    r_winch: float = 7.25e-3
    gear_ratio: float = 14.0
    T_d: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            strict = f.name not in ("b_f", "T_d")
            maximum = T_D_MAX if f.name == "T_d" else None
            object.__setattr__(self, f.name,
                               check_value(f.name, getattr(self, f.name),
                                           minimum=0.0, strict=strict, maximum=maximum))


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


# ---------------------------------------------------------------------------- parameter files
#: ``format`` and ``version`` of a parameter file (written by ``sea-fmu identify``).
PARAM_FILE_FORMAT = "sea-fmu-params"
PARAM_FILE_VERSION = 1
#: Names a parameter file may give: the plant parameters an identification estimates.
PARAM_FILE_NAMES = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "T_d")


class ParameterFileError(SeaFmuError, ValueError):
    """A parameter file cannot be read; the message names the file and the key.

    Attributes
    ----------
    path : str
        The file.
    key : str
        The offending key (``parameters.J_A``, ``format``, ...; empty for the file itself).
    """

    def __init__(self, path: Any, key: str, message: str):
        self.path = str(path)
        self.key = key
        super().__init__(f"{self.path}: {key}: {message}" if key else f"{self.path}: {message}")


def load_param_file(path: Any) -> dict[str, float]:
    """Read a parameter file: the plant parameters it gives, by name.

    The format (JSON, written by ``sea-fmu identify``)::

        {"format": "sea-fmu-params", "version": 1,
         "parameters": {"J_A": ..., "b_f": ..., "K_pv": ..., "K_iv": ..., "K_s": ...,
                        "T_d": ...},
         "intervals": {...}, "source": {...}}

    ``parameters`` holds some or all of :data:`PARAM_FILE_NAMES` (SI units: kg.m2,
    N.m.s/rad, N.m.s/rad, N.m/rad, N.m/rad, s); ``intervals`` and ``source`` are
    informative (confidence intervals, where the estimate came from) and are not read
    beyond being objects.

    A file describes a *plant*. Given to a plant (SeaPlant, ``sea-fmu rig``) it sets
    that plant's parameters; given to a controller (SeaController, ``sea-fmu design``,
    ``sea-fmu build --native``) it sets the plant the controller is *designed for*:
    the controller's design parameters have the same names, so the same values apply
    ("design for this plant").

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file.

    Returns
    -------
    dict of str to float
        ``name -> value`` for the names the file gives, each checked against the
        range of :class:`SeaParams`.

    Raises
    ------
    ParameterFileError
        If the file cannot be read or is not JSON, ``format`` or ``version`` is not
        this format's, ``parameters`` is missing or empty, a name is unknown or a
        value is not a finite number in its range (the file and the key are named).

    Examples
    --------
    >>> import json, tempfile, os
    >>> with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
    ...     json.dump({"format": "sea-fmu-params", "version": 1,
    ...                "parameters": {"J_A": 7e-4, "T_d": 0.0015}}, f)
    >>> load_param_file(f.name)
    {'J_A': 0.0007, 'T_d': 0.0015}
    >>> os.unlink(f.name)
    """
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterFileError(path, "", f"cannot be read ({exc})") from None
    try:
        blob = json.loads(text, parse_constant=_refuse_constant)
    except ValueError as exc:
        raise ParameterFileError(path, "", f"is not JSON ({exc})") from None
    if not isinstance(blob, dict):
        raise ParameterFileError(path, "", f"expected a JSON object, got {type(blob).__name__}")
    if blob.get("format") != PARAM_FILE_FORMAT:
        raise ParameterFileError(path, "format", f"expected {PARAM_FILE_FORMAT!r}, got "
                                 f"{blob.get('format')!r}: not a sea-fmu parameter file")
    version = blob.get("version")
    if isinstance(version, bool) or version != PARAM_FILE_VERSION:
        raise ParameterFileError(path, "version", f"expected {PARAM_FILE_VERSION}, got "
                                 f"{version!r}: written by another version of sea-fmu")
    unknown = sorted(set(blob) - {"format", "version", "parameters", "intervals", "source"})
    if unknown:
        raise ParameterFileError(path, unknown[0], "unknown key; known: format, version, "
                                 "parameters, intervals, source")
    for key in ("intervals", "source"):
        if key in blob and not isinstance(blob[key], dict):
            raise ParameterFileError(path, key, f"expected an object, got "
                                     f"{type(blob[key]).__name__}")
    params = blob.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ParameterFileError(path, "parameters", f"expected a non-empty object of "
                                 f"{', '.join(PARAM_FILE_NAMES)}, got {params!r}")
    out: dict[str, float] = {}
    for name, value in params.items():
        key = f"parameters.{name}"
        if name not in PARAM_FILE_NAMES:
            raise ParameterFileError(path, key, f"unknown parameter; known: "
                                     f"{', '.join(PARAM_FILE_NAMES)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterFileError(path, key, f"expected a number, got {value!r}")
        try:
            out[name] = getattr(SeaParams(**{name: value}), name)
        except ParameterError as exc:
            raise ParameterFileError(path, key, str(exc).partition(": ")[2]) from None
    return out


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")
