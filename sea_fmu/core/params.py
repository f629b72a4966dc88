"""Parameters of the cable-driven SEA, with the paper's Table 1 as defaults.

All values are SI and expressed as rotation about the cable winch (x = r * phi).
Every dataclass validates itself on construction and raises
:class:`~sea_fmu.core.errors.ParameterError` naming the offending field.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .errors import ParameterError
from .inputfile import MAX_PARAM_FILE_BYTES, InputFileError, read_json

#: Range of an FMI Integer parameter (``fmi2Integer`` is a C ``int``; FMI 3.0 ``Int32``).
INT32_MIN, INT32_MAX = -(2 ** 31), 2 ** 31 - 1
#: FMI types :func:`check_typed` knows (an Enumeration is set as an Integer).
VALUE_TYPES = ("Real", "Integer", "Enumeration", "Boolean", "String")


def shown(value: Any) -> str:
    """A short ``repr`` of ``value`` for a message (huge integers and long texts are cut).

    Examples
    --------
    >>> shown(10 ** 5000)
    'an integer of 5001 digits'
    >>> shown("x" * 100)
    "'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx...xxxxxxxx' (100 characters)"
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        # len(str(value)) itself fails beyond sys.get_int_max_str_digits(): count by logs
        digits = int(value.bit_length() * 0.30102999566398120) + 1
        if abs(value) < 10 ** (digits - 1):
            digits -= 1
        return f"an integer of {digits} digits"
    if isinstance(value, str) and len(value) > 80:
        return f"{repr(value[:60])[:-1]}...{repr(value[-8:])[1:]} ({len(value)} characters)"
    text = repr(value)
    return text if len(text) <= 80 else f"{text[:60]}...{text[-8:]} (a {type(value).__name__})"


def _is_bool(value: Any) -> bool:
    """A Python or numpy boolean (``numpy.bool_`` is no ``bool`` nor a ``numbers.Number``)."""
    return isinstance(value, bool) or type(value).__name__ in ("bool_", "bool")


def check_value(name: str, value: Any, *, minimum: float | None = 0.0,
                strict: bool = True, maximum: float | None = None,
                text: bool = True) -> float:
    """Return ``value`` as a float if it is a finite real number within bounds.

    The one check of a Real setting, whatever its source (a parameter file, a
    scenario, ``--set NAME=VALUE``, an option, an FMU parameter): a boolean is
    not a number (``true`` is refused, not read as 1.0), nor is a list or
    ``None``; an integer too large for a float, ``nan`` and ``inf`` are refused
    as not finite. Messages have one shape, ``name: what is wrong, got value``.

    Parameters
    ----------
    name : str
        Field name used in the error message.
    value : float, int or str
        Value to check; a string (command-line text) is parsed as a float when
        ``text`` is true.
    minimum : float or None
        Lower bound (``None`` for none).
    strict : bool
        If true the lower bound is exclusive.
    maximum : float or None
        Inclusive upper bound (``None`` for none).
    text : bool
        Whether a string is parsed (command-line values) or refused (a value of
        a typed file or an FMU, where ``"1.5"`` is a string, not a number).

    Raises
    ------
    ParameterError
        If the value is not a finite real number or lies out of bounds.

    Examples
    --------
    >>> check_value("K_s", "0.05")
    0.05
    >>> check_value("K_s", True)
    Traceback (most recent call last):
    ...
    sea_fmu.core.errors.ParameterError: K_s: expected a number, got True
    """
    if _is_bool(value) or (isinstance(value, str) and not text):
        raise ParameterError(name, f"expected a number, got {shown(value)}")
    if isinstance(value, str):
        try:
            v = float(value.strip())
        except ValueError:
            raise ParameterError(name, f"expected a number, got {shown(value)}") from None
        if not math.isfinite(v):
            named = value.strip().lower().lstrip("+-") in ("inf", "infinity", "nan")
            raise ParameterError(name, f"must be finite, got {shown(value)}"
                                 + ("" if named else " (too large for a float)"))
    else:
        if not isinstance(value, numbers.Real):
            raise ParameterError(name, f"expected a number, got {shown(value)}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParameterError(name, f"expected a number, got {shown(value)}") from None
        except OverflowError:
            raise ParameterError(name, f"must be finite, got {shown(value)} (too large "
                                 f"for a float)") from None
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


def check_integer(name: str, value: Any, *, minimum: int | None = INT32_MIN,
                  maximum: int | None = INT32_MAX, text: bool = True) -> int:
    """Return ``value`` as an int if it is a whole number within bounds.

    The one check of an Integer setting (the rules of :func:`check_value`, and
    the value must be integral: ``2.0`` is 2; ``2.5``, ``true`` and ``"two"`` are refused).
    The default bounds are those of an FMI Integer (:data:`INT32_MIN`,
    :data:`INT32_MAX`).

    Raises
    ------
    ParameterError
        If the value is not a whole number or lies out of bounds.

    Examples
    --------
    >>> check_integer("load_mode", "2")
    2
    >>> check_integer("seed", 2.5)
    Traceback (most recent call last):
    ...
    sea_fmu.core.errors.ParameterError: seed: expected an integer, got 2.5
    """
    wrong = ParameterError(name, f"expected an integer, got {shown(value)}")
    if _is_bool(value) or (isinstance(value, str) and not text):
        raise wrong
    if isinstance(value, numbers.Integral):
        v = int(value)
    else:
        try:
            v = int(value.strip()) if isinstance(value, str) else None
        except ValueError:
            v = None
            digits = value.strip()
            if digits.lstrip("+-").isdigit():  # beyond Python's int-string limit
                low = digits.startswith("-")
                bound = minimum if low else maximum
                raise ParameterError(name, (f"must be {'>=' if low else '<='} {bound}"
                                            if bound is not None else "is too large")
                                     + f", got {shown(value)}") from None
        if v is None:
            try:
                x = check_value(name, value, minimum=None, text=text)
            except ParameterError as exc:
                raise (wrong if "expected a number" in str(exc) else exc) from None
            if x != int(x):
                raise wrong
            v = int(x)
    got = shown(value if isinstance(value, str) else v)
    if minimum is not None and v < minimum:
        raise ParameterError(name, f"must be >= {minimum}, got {got}")
    if maximum is not None and v > maximum:
        raise ParameterError(name, f"must be <= {maximum}, got {got}")
    return v


def _bound(raw: Any) -> float | None:
    """A declared ``min``/``max`` (an FMU's attribute is text) as a float, or ``None``."""
    if raw is None or _is_bool(raw):
        return None
    try:
        v = float(raw)
    except (TypeError, ValueError, OverflowError):
        return None
    return v if math.isfinite(v) else None


def check_typed(name: str, value: Any, type_: str, *, minimum: Any = None,
                maximum: Any = None, text: bool = False) -> float | int | bool | str:
    """Check ``value`` against an FMI type and its declared range; return it in that type.

    The one rule for a value set on an FMU variable, from any source (a
    scenario's ``parameters`` and ``variants``, a sweep's values, the command
    line): Real by :func:`check_value`, Integer and Enumeration by
    :func:`check_integer` (within the FMI Integer range), Boolean only ``True``
    or ``False`` (not 0 or 1), String only a string. ``minimum``/``maximum`` are
    the variable's declared ``min``/``max`` (inclusive; text or numbers, ``None``
    for none).

    Parameters
    ----------
    name : str
        What the value is (``instance.variable``), named in the message.
    value : Any
        The value.
    type_ : str
        One of :data:`VALUE_TYPES`.
    minimum, maximum : float, str or None
        Declared bounds (inclusive).
    text : bool
        Whether ``value`` may be command-line text (``"1.5"``, ``"true"``), which is
        then parsed; else a string is only a String's value.

    Raises
    ------
    ParameterError
        ``name: expected ..., got ...`` or ``name: must be >= ..., got ...``.

    Examples
    --------
    >>> check_typed("plant.K_s", 0.05, "Real", minimum="0")
    0.05
    >>> check_typed("plant.K_s", True, "Real")
    Traceback (most recent call last):
    ...
    sea_fmu.core.errors.ParameterError: plant.K_s: expected a number, got True
    """
    lo, hi = _bound(minimum), _bound(maximum)
    if type_ == "Real":
        return check_value(name, value, minimum=lo, strict=False, maximum=hi, text=text)
    if type_ in ("Integer", "Enumeration"):
        ilo = INT32_MIN if lo is None else max(INT32_MIN, math.ceil(lo))
        ihi = INT32_MAX if hi is None else min(INT32_MAX, math.floor(hi))
        return check_integer(name, value, minimum=ilo, maximum=ihi, text=text)
    if type_ == "Boolean":
        if _is_bool(value):
            return bool(value)
        if text and isinstance(value, str) and value.strip().lower() in ("true", "false"):
            return value.strip().lower() == "true"
        raise ParameterError(name, f"expected true or false, got {shown(value)}")
    if type_ == "String":
        if isinstance(value, str):
            return value
        raise ParameterError(name, f"expected a string, got {shown(value)}")
    raise ParameterError(name, f"cannot be set: its type {type_!r} is none of "
                         f"{', '.join(VALUE_TYPES)}")


def check_variable_value(variable: Any, value: Any, name: str | None = None, *,
                         text: bool = False) -> float | int | bool | str:
    """:func:`check_typed` against an FMU variable's declared type, ``min`` and ``max``.

    Parameters
    ----------
    variable : object
        An FMU variable as fmpy reads it (``name``, ``type``, and ``min``/``max``
        on it or on its ``declaredType``), or a
        :class:`sea_fmu.core.interface.Variable`.
    value : Any
        The value to set.
    name : str, optional
        How the message names it (default: the variable's name), e.g.
        ``"plant.K_s"``.
    text : bool
        See :func:`check_typed`.

    Returns
    -------
    float, int, bool or str
        The value as the variable's type.

    Raises
    ------
    ParameterError
        If the value does not fit the type or the declared range.
    """
    declared = getattr(variable, "declaredType", None)

    def attr(key):
        own = getattr(variable, key, None)
        return own if own is not None else getattr(declared, key, None)

    return check_typed(name or getattr(variable, "name", "value"), value,
                       str(getattr(variable, "type", "")), minimum=attr("min"),
                       maximum=attr("max"), text=text)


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


class ParameterFileError(InputFileError):
    """A parameter file cannot be read; the message names the file and the key.

    Attributes
    ----------
    path : str
        The file.
    key : str
        The offending key (``parameters.J_A``, ``format``, ...; empty for the file itself).
    line : int or None
        The line of the file, where the reader knows it.
    """

    def __init__(self, path: Any, key: str, message: str, line: int | None = None):
        self.key = key
        super().__init__(path, f"{key}: {message}" if key else message, line)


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
        blob = read_json(path, MAX_PARAM_FILE_BYTES, "MAX_PARAM_FILE_BYTES")
    except InputFileError as exc:
        raise ParameterFileError(path, "", exc.reason, exc.line) from None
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
        try:
            check_value(name, value, minimum=None, text=False)  # a number, not "0.1"
            out[name] = getattr(SeaParams(**{name: value}), name)
        except ParameterError as exc:
            raise ParameterFileError(path, key, str(exc).partition(": ")[2]) from None
    return out

