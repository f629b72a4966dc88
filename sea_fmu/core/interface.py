"""The FMUs and their FMI interface, declared once.

:data:`MODELS` lists every FMU sea-fmu builds, with its table of variables, its
description, default experiment, feedthrough and capabilities; nothing else
keeps a list of models. One table of variables per FMU. The pythonfmu slaves in
``fmu_src/`` register their variables from these tables, :func:`interface_markdown` renders the docs
from them, and the tests check the built ``modelDescription.xml`` against them.
This module is pure data: it imports neither pythonfmu nor fmpy.

Value references
----------------
A variable's value reference is its index in its table. The tables are
**append-only** once released: never reorder, rename or delete a row, and
never change a unit, causality or Integer code; add new variables at the end.
Users wire value references and names into their tools.

Conventions
-----------
* Names are snake_case ASCII; SI units; every description ends with the unit
  in brackets (``[N.m]``), dimensionless ones with ``[1]``.
* Integer codes are listed in the description (``0 fixed, 1 prescribed, ...``)
  and equal the core enums' values (:class:`~sea_fmu.core.plant.LoadMode`,
  :class:`~sea_fmu.core.controller.Mode`, :class:`~sea_fmu.core.synthesis.Structure`,
  :class:`~sea_fmu.core.impedance.CompensatorKind`).
* Parameters are ``fixed``: the core objects are built from them when the FMU
  leaves initialisation mode (so a changed ``rho`` or ``K_s`` gives a new
  design) and they cannot change afterwards.
* Default start values are the core defaults (paper Table 1 and the dataclass
  defaults in :mod:`sea_fmu.core.params`, :mod:`sea_fmu.core.controller`,
  :mod:`sea_fmu.core.plant`, :mod:`sea_fmu.core.human`), so there is one source of them.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, replace

from ._version import __version__
from .controller import ControllerConfig, Mode
from .discrete import METHOD_CODES
from .human import HumanArmModel
from .impedance import CompensatorKind
from .params import T_D_MAX, DesignWeights, MechanismParams, PIGains, SeaParams
from .plant import LoadMode, SeaPlantModel
from .sources import CHIRP_METHODS, SOURCE_KINDS
from .synthesis import PADE_ORDER_MAX, Structure

__all__ = ["Variable", "Model", "MODELS", "FMUS", "DEFAULT_BUILD", "NATIVE",
           "UNITS", "SEA_PLANT", "SEA_CONTROLLER", "HUMAN_ARM", "SEA_PLANT_BRIDGE",
           "BRIDGE_OWN", "SIGNAL_SOURCE", "METHOD_CODES", "variables", "variable", "units_used",
           "NativeC", "NATIVE_ONLY", "SEA_PLANT_ME_EXTRA", "native_models",
           "interface_markdown", "NATIVE_DELAY_LINE"]

CAUSALITIES = ("parameter", "input", "output", "local")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
TYPES = ("Real", "Integer", "Boolean", "String")


#: Units used by the FMUs and their SI base-unit exponents (FMI 2.0 ``BaseUnit``).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N2.m2": {"kg": 2, "m": 4, "s": -4},
    "rad/(N.m.s)": {"rad": 1, "kg": -1, "m": -2, "s": 1},
    "rad/(N.m.s2)": {"rad": 1, "kg": -1, "m": -2},
    "rad/s2": {"rad": 1, "s": -2},
}


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable.

    Parameters
    ----------
    name : str
        FMI name (snake_case ASCII).
    causality : str
        ``parameter``, ``input``, ``output`` or ``local``.
    variability : str
        ``constant``, ``fixed``, ``tunable``, ``discrete`` or ``continuous``.
    type : str
        ``Real``, ``Integer``, ``Boolean`` or ``String``.
    start : float, int, bool or str
        Start value (the default a user gets).
    unit : str or None
        Unit of a Real (a key of :data:`UNITS`); ``None`` for the other types.
    description : str
        Ends with ``[unit]`` (``[1]`` if dimensionless).
    derivative_of : str or None
        A model-exchange state derivative: the name of its state.
    indicator : bool
        A model-exchange event indicator (a state event where it changes sign).
    """

    name: str
    causality: str
    variability: str
    type: str
    start: float | int | bool | str | None
    unit: str | None
    description: str
    derivative_of: str | None = None
    indicator: bool = False

    @property
    def initial(self) -> str | None:
        """FMI ``initial``: ``exact`` for outputs and locals with a start value,
        ``calculated`` without one (model-exchange states, derivatives, indicators),
        else omitted."""
        if self.causality not in ("output", "local"):
            return None
        return "exact" if self.start is not None else "calculated"


def _arg_default(func, name: str):
    return inspect.signature(func).parameters[name].default


def _real(name, causality, start, unit, text, variability=None) -> Variable:
    if variability is None:
        variability = "fixed" if causality == "parameter" else "continuous"
    return Variable(name, causality, variability, "Real", float(start), unit, f"{text} [{unit}]")


def _par(name, start, unit, text) -> Variable:
    return _real(name, "parameter", start, unit, text)


def _int_par(name, start, text) -> Variable:
    return Variable(name, "parameter", "fixed", "Integer", int(start), None, f"{text} [1]")


def _version() -> Variable:
    return Variable("sea_fmu_version", "local", "constant", "String", __version__, None,
                    "Version of sea_fmu this FMU was built from [1]")


_SEA = SeaParams()
_MECH = MechanismParams()


def _sea_parameters(what: str) -> list[Variable]:
    return [
        _par("J_A", _SEA.J_A, "kg.m2", f"Reflected inertia of motor and gear at the winch{what}"),
        _par("b_f", _SEA.b_f, "N.m.s/rad", f"Reflected viscous friction{what}"),
        _par("K_s", _SEA.K_s, "N.m/rad",
             f"Equivalent stiffness of the two springs at the winch{what}"),
        _par("K_pv", _SEA.K_pv, "N.m.s/rad",
             f"Proportional gain of the servo's PI velocity loop{what}"),
        _par("K_iv", _SEA.K_iv, "N.m/rad", f"Integral gain of the servo's PI velocity loop{what}"),
        _par("omega_max", _SEA.omega_max, "rad/s", "Saturation of the velocity command"),
    ]


#: SeaPlant: the physical actuator at the winch (sea_fmu.core.plant.SeaPlantModel).
SEA_PLANT: tuple[Variable, ...] = (
    _version(),
    *_sea_parameters(" (paper Table 1)"),
    _par("r_winch", _SEA.r_winch, "m", "Radius of the cable winch"),
    _int_par("load_mode", LoadMode.FIXED,
             "Load mode: 0 fixed handle (at phi_L0), 1 prescribed motion (input phi_L_in), "
             "2 free handle (driven by tau_h)"),
    _par("J_L", _MECH.J_L, "kg.m2", "Inertia of handle and slider at the winch (load_mode 2)"),
    _par("b_L", _MECH.b_L, "N.m.s/rad",
         "Viscous friction of the slider at the winch (load_mode 2)"),
    _par("spring_free_length", _MECH.spring_free_length, "m", "Free length of each spring"),
    _par("spring_max_length", _MECH.spring_max_length, "m", "Maximum length of each spring"),
    _par("spring_pretension", _MECH.spring_pretension, "m",
         "Pre-extension of each spring at the reference position"),
    _par("stop_stiffness_ratio", _MECH.stop_stiffness_ratio, "1",
         "Stiffness of the end stop at the spring's maximum length, per spring stiffness"),
    _par("encoder_resolution", _MECH.encoder_resolution, "m",
         "Resolution of the linear encoders (0 disables the sensor quantisation)"),
    _par("noise_variance", _arg_default(SeaPlantModel.__init__, "noise_variance"), "N2.m2",
         "Variance of the Gaussian noise added to tau_L_meas (0 disables it)"),
    _int_par("seed", _arg_default(SeaPlantModel.__init__, "seed"),
             "Seed of the sensor-noise generator (non-negative)"),
    _par("max_substep", _arg_default(SeaPlantModel.__init__, "max_substep"), "s",
         "Largest internal RK4 substep"),
    _par("phi_A0", 0.0, "rad", "Initial winch angle"),
    _par("phi_L0", 0.0, "rad", "Initial load angle (the clamped angle in load_mode 0)"),
    _real("omega_d", "input", 0.0, "rad/s", "Velocity command to the servo"),
    _real("phi_L_in", "input", 0.0, "rad", "Prescribed load (handle) angle, used in load_mode 1"),
    _real("tau_h", "input", 0.0, "N.m", "Human torque on the handle, used in load_mode 2"),
    _real("tau_L", "output", 0.0, "N.m", "Spring (interaction) torque, true value"),
    _real("tau_L_meas", "output", 0.0, "N.m",
          "Spring torque from the quantised encoders, plus sensor noise"),
    _real("phi_A", "output", 0.0, "rad", "Winch (actuator) angle"),
    _real("omega_A", "output", 0.0, "rad/s", "Winch (actuator) speed"),
    _real("phi_L", "output", 0.0, "rad", "Load (handle) angle at the winch"),
    _real("omega_L", "output", 0.0, "rad/s", "Load (handle) speed at the winch"),
    _real("omega_cmd", "output", 0.0, "rad/s", "Velocity command after the saturation"),
    Variable("slack", "local", "discrete", "Integer", 0, None,
             "Slack cable: 0 both taut, 1 or 2 the slack side [1]"),
    Variable("at_stop", "local", "discrete", "Integer", 0, None,
             "Spring end stop: 0 both inside their travel, 1 or 2 the side at its stop [1]"),
    _par("T_d", _SEA.T_d, "s", f"Pure input delay of the servo on omega_d, exact for the "
         f"piecewise-constant command (0 to {T_D_MAX:g}; omega_cmd is before the delay)"),
)

_CTRL = ControllerConfig()
_W = DesignWeights()
_PI = PIGains()
_METHOD_CODE = {v: k for k, v in METHOD_CODES.items()}[_CTRL.method.value]

#: SeaController: the sampled torque / impedance controller (sea_fmu.core.controller).
SEA_CONTROLLER: tuple[Variable, ...] = (
    _version(),
    _int_par("mode", _CTRL.mode, f"Controller mode: {Mode.TORQUE.value} torque (input tau_ref), "
             f"{Mode.IMPEDANCE.value} impedance (input phi_L_ref)"),
    _int_par("structure", _CTRL.structure,
             f"Torque controller: {Structure.TWO_DOF.value} 2-DOF H2 design, "
             f"{Structure.PI.value} PI (Kp + Ki/s)"),
    _par("rho", _W.rho, "1", "2-DOF weight of control effort against tracking error"),
    _par("lam", _W.lam, "1", "2-DOF weight of load disturbance against reference"),
    _par("k", _W.k, "1", "2-DOF weight of measurement noise against reference"),
    _par("Kp", _PI.Kp, "rad/(N.m.s)", "Proportional gain of the PI torque controller"),
    _par("Ki", _PI.Ki, "rad/(N.m.s2)", "Integral gain of the PI torque controller"),
    *_sea_parameters(" used for the design"),
    _par("Ts", _CTRL.Ts, "s", "Sample time; a communication step must be a whole number of "
         "samples (inputs held over the step)"),
    _par("I_d", _CTRL.I_d, "N.m/rad", "Virtual stiffness of the impedance mode"),
    _par("B_d", _CTRL.B_d, "N.m.s/rad", "Virtual damping of the impedance mode"),
    Variable("compensator", "parameter", "fixed", "Boolean", bool(_CTRL.compensator), None,
             "Subtract the load-motion compensator C_L phi_L_meas from the torque reference [1]"),
    _int_par("compensator_kind", _CTRL.compensator_kind,
             f"Compensator C_L: {CompensatorKind.PAPER.value} the paper's G2 (eq. 8), "
             f"{CompensatorKind.INVERSE.value} inverse compensator rendering I_d below "
             "compensator_cutoff_hz"),
    _par("compensator_cutoff_hz", _CTRL.compensator_cutoff_hz, "Hz",
         "Low-pass corner of the inverse compensator (compensator_kind 1)"),
    _int_par("method", _METHOD_CODE, "Discretisation: 0 Tustin, 1 zero-order hold"),
    _par("T_f", _CTRL.T_f, "s", "Time constant of the filtered derivative estimating omega_L"),
    _real("tau_ref", "input", 0.0, "N.m", "Torque reference (mode 0)"),
    _real("phi_L_ref", "input", 0.0, "rad", "Reference load angle (mode 1)"),
    _real("tau_meas", "input", 0.0, "N.m", "Measured spring torque"),
    _real("phi_L_meas", "input", 0.0, "rad", "Measured load angle"),
    _real("omega_d", "output", 0.0, "rad/s",
          "Saturated velocity command computed from the inputs at t, held over [t, t+Ts]",
          variability="discrete"),
    _real("tau_d", "output", 0.0, "N.m", "Desired torque (tau_ref, or the impedance law)",
          variability="discrete"),
    _par("T_d", _SEA.T_d, "s", f"Input delay of the plant used for the design (0 to "
         f"{T_D_MAX:g}; the synthesis uses its Pade approximant)"),
    _int_par("pade_order", _CTRL.pade_order,
             f"Order of the Pade approximant of the delay T_d in the design "
             f"(1 to {PADE_ORDER_MAX}; unused for T_d = 0)"),
)

_ARM = HumanArmModel()

#: HumanArm: the operator as an impedance around an intended motion (sea_fmu.core.human).
HUMAN_ARM: tuple[Variable, ...] = (
    _version(),
    _par("K_h", _ARM.K_h, "N.m/rad", "Arm stiffness at the winch"),
    _par("B_h", _ARM.B_h, "N.m.s/rad", "Arm damping at the winch"),
    _par("amplitude", _ARM.amplitude, "rad", "Amplitude of the intended sinusoidal motion"),
    _par("frequency", _ARM.frequency, "Hz", "Frequency of the intended motion (0: hold)"),
    _par("offset", _ARM.offset, "rad", "Offset of the intended motion"),
    _par("pulse_time", _ARM.pulse_time, "s", "Start of the torque pulse"),
    _par("pulse_amplitude", _ARM.pulse_amplitude, "N.m", "Torque of the pulse (0: no pulse)"),
    _par("pulse_duration", _ARM.pulse_duration, "s", "Duration of the pulse"),
    _real("phi_L", "input", 0.0, "rad", "Handle angle at the winch"),
    _real("omega_L", "input", 0.0, "rad/s", "Handle speed at the winch"),
    _real("tau_h", "output", 0.0, "N.m",
          "Torque of the arm on the handle at the current time and inputs"),
)

def variables(model: str) -> tuple[Variable, ...]:
    """The table of ``model`` (a name of :data:`MODELS`).

    Raises
    ------
    KeyError
        If the model is unknown.
    """
    try:
        return MODELS[model].table
    except KeyError:
        raise KeyError(f"unknown FMU {model!r}; known: {', '.join(MODELS)}") from None


def variable(model: str, name: str) -> tuple[int, Variable]:
    """``(value_reference, Variable)`` of ``name`` in ``model``'s table."""
    for vr, v in enumerate(variables(model)):
        if v.name == name:
            return vr, v
    raise KeyError(f"{model} has no variable {name!r}")


def units_used(model: str) -> list[str]:
    """Units of ``model``'s Real variables, in order of first use."""
    seen: list[str] = []
    for v in variables(model):
        if v.unit is not None and v.unit not in seen:
            seen.append(v.unit)
    return seen


def _fmt_start(v: Variable) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Real":
        return f"{v.start:.6g}"
    return str(v.start)


def interface_markdown(models: list[str] | None = None) -> str:
    """The interface tables as Markdown, one section per FMU.

    Parameters
    ----------
    models : list of str, optional
        FMUs to render (default: all three).

    Returns
    -------
    str
        Markdown with a table ``vr | name | causality | variability | type |
        start | unit | description`` per FMU.
    """
    out = ["Value references are the row numbers below; the tables are append-only.", ""]
    for model in models or list(MODELS):
        desc = MODELS[model].description
        out += [f"### {model}", "", desc + ".", "",
                "| vr | name | causality | variability | type | start | unit | description |",
                "|---:|---|---|---|---|---|---|---|"]
        for vr, v in enumerate(variables(model)):
            out.append(f"| {vr} | `{v.name}` | {v.causality} | {v.variability} | {v.type} | "
                       f"{_fmt_start(v)} | {v.unit or ''} | {v.description} |")
        out.append("")
    return "\n".join(out)


def interface_document() -> str:
    """The whole of ``docs/fmu_interface.md`` (``python -m sea_fmu.core.interface`` prints it)."""
    return ("# FMU interface\n\nGenerated from `sea_fmu/core/interface.py` by "
            "`python -m sea_fmu.core.interface > docs/fmu_interface.md`; do not edit by hand.\n\n"
            + interface_markdown())


# ------------------------------------------------------------- SeaPlantBridge (HIL)
# The bridge has *exactly* SeaPlant's rows first, in the same order (so every value
# reference, name, unit, causality, variability and type of SeaPlant is the same in
# the bridge: swapping the two FMUs in a scenario is one path), then its own
# parameters and diagnostics appended. SeaPlant's parameters are kept so a scenario
# that sets them still loads; the bridge does not use them, the rig's own values apply.

_IGNORED = " (ignored by the bridge: the rig's own value applies)"


def _mark_ignored(v: Variable) -> Variable:
    if v.causality != "parameter":
        return v
    text, _, unit = v.description.rpartition(" [")
    return replace(v, description=f"{text}{_IGNORED} [{unit}")


#: The bridge's own variables, appended after SeaPlant's rows.
BRIDGE_OWN: tuple[Variable, ...] = (
    Variable("host", "parameter", "fixed", "String", "127.0.0.1", None,
             "Address of the rig (IPv4 address or host name) [1]"),
    Variable("port", "parameter", "fixed", "Integer", 50007, None,
             "UDP port of the rig, 1..65535 [1]"),
    Variable("timeout", "parameter", "fixed", "Real", 0.1, "s",
             "Time to wait for the reply of one step [s]"),
    Variable("max_missed", "parameter", "fixed", "Integer", 3, None,
             "Steps in a row without a reply that stop the run (omega_d = 0 sent, "
             "doStep fails); fewer are tolerated and hold the last outputs [1]"),
    Variable("replies_missed", "local", "discrete", "Integer", 0, None,
             "Steps whose reply did not come within the timeout [1]"),
    Variable("replies_late", "local", "discrete", "Integer", 0, None,
             "Replies that came after their step timed out (discarded) [1]"),
    Variable("rig_status", "local", "discrete", "Integer", 0, None,
             "Status word of the last reply: 0 ok, bit 0 stopped, bit 1 replay, "
             "bit 2 time gap, bit 3 bad input, bit 4 not stepped [1]"),
    Variable("key_file", "parameter", "fixed", "String", "", None,
             "Pre-shared key file of the rig (the same file as sea-fmu rig --key-file; "
             "absolute path, or relative to the host's working directory): every datagram "
             "is authenticated with HMAC-SHA256; empty: no key, loopback rigs only [1]"),
    Variable("replies_rejected", "local", "discrete", "Integer", 0, None,
             "Datagrams received that were not a reply of this session (malformed, wrong "
             "or missing authentication tag, other session id or sequence) and were "
             "dropped [1]"),
    # link statistics: locals, so the bridge keeps exactly SeaPlant's outputs
    Variable("link_requests", "local", "discrete", "Integer", 0, None,
             "Step requests sent to the rig [1]"),
    Variable("replies_lost", "local", "discrete", "Integer", 0, None,
             "Steps whose reply never came (missed and not arrived late) [1]"),
    Variable("replies_duplicate", "local", "discrete", "Integer", 0, None,
             "Replies received again for a step already answered (discarded) [1]"),
    Variable("rtt_last", "local", "discrete", "Real", 0.0, "s",
             "Round-trip time of the last step: request sent to reply accepted, wall "
             "clock; 0 if its reply was missed [s]"),
)

#: SeaPlantBridge: SeaPlant's table (parameters marked unused) + BRIDGE_OWN.
SEA_PLANT_BRIDGE: tuple[Variable, ...] = (*(_mark_ignored(v) for v in SEA_PLANT), *BRIDGE_OWN)

# ------------------------------------------------------------- SignalSource (SSP export)
_SAME = "same unit as the input it drives"


def _src(name, start, unit, text) -> Variable:
    return Variable(name, "parameter", "fixed", "Real", float(start), unit,
                    f"{text} [{unit or _SAME}]")


#: SignalSource: one signal of :mod:`sea_fmu.core.sources` (``kind`` picks the class,
#: the others are its arguments; those a kind does not use are ignored).
SIGNAL_SOURCE: tuple[Variable, ...] = (
    Variable("y", "output", "continuous", "Real", 0.0, None,
             f"The source's value at the communication point [{_SAME}]"),
    Variable("kind", "parameter", "fixed", "Integer", 0, None,
             "Source kind: " + ", ".join(f"{i} {k}" for i, k in enumerate(SOURCE_KINDS))
             + " (table and sum: the signal compiled into a native copy) [1]"),
    _src("value", 0.0, None, "Value of a constant"),
    _src("height", 0.0, None, "Height of a step or ramp"),
    _src("amplitude", 0.0, None, "Amplitude of a sine or chirp"),
    _src("frequency", 0.0, "Hz", "Frequency of a sine, >= 0"),
    _src("f0", 0.0, "Hz", "Start frequency of a chirp, >= 0 (> 0 logarithmic)"),
    _src("f1", 0.0, "Hz", "End frequency of a chirp, >= 0 (> 0 logarithmic)"),
    _src("duration", 1.0, "s", "Duration of a ramp or chirp, > 0"),
    Variable("method", "parameter", "fixed", "Integer", 0, None,
             "Chirp law: " + ", ".join(f"{i} {m}" for i, m in enumerate(CHIRP_METHODS))
             + " [1]"),
    _src("phase", 0.0, "rad", "Phase of a sine or chirp"),
    _src("offset", 0.0, None, "Offset (mean of noise) of every kind but constant"),
    _src("start", 0.0, "s", "Start time of a step, ramp, sine or chirp"),
    _src("std", 0.0, None, "Standard deviation of each noise sample, >= 0"),
    Variable("seed", "parameter", "fixed", "Integer", 0, None,
             "Seed of the noise generator PCG64(seed), >= 0 [1]"),
)


# ------------------------------------------------------------- the models
@dataclass(frozen=True)
class NativeC:
    """How the native C build of a model is made (:mod:`sea_fmu.fmu.builder`).

    A model is its C file(s) and this row: the builder generates the table of variables
    (``model_variables.c``) and the configuration (``model_config.h``) from
    :attr:`Model.table`, adds the version-neutral core and the FMI 2.0 or 3.0 adapter of
    ``sea_fmu/fmu/c``, and writes the model description.

    Attributes
    ----------
    sources : tuple of str
        The model's C files to compile (equations and the hooks of ``fmu_core.h``).
    headers : tuple of str
        Headers the sources need; the first declares :attr:`struct`.
    struct : str or None
        The model's own state (``ModelData``); None: the model keeps its state in
        its variables.
    interfaces : tuple of str
        ``"cs"`` (co-simulation) and/or ``"me"`` (model exchange; needs states).
    source_dir : str or None
        Folder of the files; None: ``sea_fmu/fmu/c/model``.
    """

    sources: tuple[str, ...]
    headers: tuple[str, ...] = ()
    struct: str | None = None
    interfaces: tuple[str, ...] = ("cs",)
    source_dir: str | None = None


@dataclass(frozen=True)
class Model:
    """One FMU: its variables, what it is, and what it can do.

    Attributes
    ----------
    table : tuple of Variable
        Its variables (value reference = row; append-only).
    description : str
        The modelDescription's ``description``.
    experiment : (float, float)
        Default experiment: stop time [s], step size [s].
    feedthrough : dict
        ModelStructure ``dependencies``: output (or, for model exchange, state
        derivative) -> the inputs (and continuous states) it depends on at the same
        instant; an unlisted output depends on none (``dependencies=""``): it changes
        only in ``doStep`` (co-simulation) or at events (model exchange).
    variable_step : bool
        ``canHandleVariableCommunicationStepSize``.
    state : bool
        ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` (a rig cannot be rolled back).
    native : bool
        Has a native C build (``sea-fmu build --native``).
    default_build : bool
        Built by a plain ``sea-fmu build``.
    c : NativeC or None
        The native C build (None: no native build).
    """

    table: tuple[Variable, ...]
    description: str
    experiment: tuple[float, float]
    feedthrough: dict[str, tuple[str, ...]]
    variable_step: bool = True
    state: bool = True
    native: bool = False
    default_build: bool = False
    c: NativeC | None = None

    def capabilities(self) -> dict[str, bool]:
        """The capability flags of the ``CoSimulation`` element."""
        return {"canHandleVariableCommunicationStepSize": self.variable_step,
                "canGetAndSetFMUstate": self.state, "canSerializeFMUstate": self.state,
                "canBeInstantiatedOnlyOncePerProcess": False}


#: Every FMU sea-fmu builds; the name is the FMU's modelIdentifier and file stem.
MODELS: dict[str, Model] = {
    "SeaPlant": Model(
        SEA_PLANT, "Cable-driven series elastic actuator: velocity servo, motor, two "
        "pretensioned cable springs, handle and torque sensor (Zou et al.)", (1.0, 1e-3), {},
        native=True, default_build=True,
        c=NativeC(("sea_plant_model.c", "sea_plant_fmu.c"),
                  ("sea_plant_model.h", "sea_plant_glue.h"), "SeaPlant")),
    # variable_step: any whole number of samples Ts per step, which may change between steps
    "SeaController": Model(
        SEA_CONTROLLER, "Sampled 2-DOF H2 / PI torque and impedance controller of the SEA, "
        "synthesised at initialisation (Zou et al.)", (1.0, _CTRL.Ts), {},
        native=True, default_build=True,
        c=NativeC(("sea_controller_model.c", "sea_controller_fmu.c", "sea_synthesis.c", "poly.c",
                   "sea_linalg.c"),
                  ("sea_controller_model.h", "sea_synthesis.h", "poly.h", "sea_linalg.h"),
                  "SeaController")),
    "HumanArm": Model(
        HUMAN_ARM, "Human arm at the SEA handle: impedance around an intended motion plus "
        "a torque pulse", (1.0, 1e-3), {"tau_h": ("phi_L", "omega_L")},
        native=True, default_build=True,
        c=NativeC(("human_arm_model.c", "human_arm_fmu.c"), ("human_arm_model.h",), "HumanArm")),
    "SeaPlantBridge": Model(
        SEA_PLANT_BRIDGE, "Hardware-in-the-loop bridge with SeaPlant's inputs and outputs: one "
        "UDP datagram exchange per step with a rig (sea_fmu.hil protocol)", (1.0, 1e-3), {},
        state=False, native=True,
        c=NativeC(("sea_bridge_fmu.c", "sea_bridge_link.c", "hil_protocol.c", "sha256.c"),
                  ("sea_bridge_model.h", "sea_bridge_link.h", "hil_protocol.h", "sha256.h"),
                  "SeaBridge")),
    "SignalSource": Model(
        SIGNAL_SOURCE, "Signal source of sea-fmu (sea_fmu.core.sources) as an FMU, for SSP "
        "export", (10.0, 1e-3), {}, native=True,
        c=NativeC(("signal_source_fmu.c",), ("signal_source_model.h", "sea_noise.h",
                                             "signal_source_program.h"),
                  "SignalSource")),
}

# Dependencies, by the FMI definition (2.0 sections 2.2.8 and 3.3.3, 3.0 section 2.4.8):
# ``dependencies`` of an output lists the knowns (inputs; in model exchange also the
# continuous states) it depends on *at the same instant*: those whose change changes it
# without a doStep or an integration step. Co-simulation: SeaPlant's outputs are its
# states and sensor samples after doStep, and SeaController's omega_d and tau_d are its
# last sample's, computed in doStep from the inputs held over the step: setting an input
# changes neither before the next doStep, so they declare none (``dependencies=""``, and a
# host sees no algebraic loop in plant <-> controller). HumanArm's tau_h is computed at
# the current time from phi_L and omega_L whenever they are set: direct feedthrough.
# Model exchange (SeaPlantME): what sea_plant_me.c computes from the states and inputs at
# the current instant; tau_L_meas (a sensor sample), slack and at_stop (spring modes)
# change only at events.
_ME_STATES = (("phi_A", "rad", "rad/s", "winch angle"),
              ("omega_A", "rad/s", "rad/s2", "winch speed"),
              ("z", "rad", "rad/s", "servo PI integrator (integral of omega_cmd - omega_A)"),
              ("phi_L", "rad", "rad/s", "handle angle (load_mode 2; held in the other modes)"),
              ("omega_L", "rad/s", "rad/s2", "handle speed (load_mode 2; 0 in the other modes)"))
_X = tuple(f"x.{n}" for n, *_ in _ME_STATES)
_ME_INPUTS = ("omega_d", "phi_L_in", "tau_h")


def _me_real(name, unit, text, **kw) -> Variable:
    return Variable(name, "local", "continuous", "Real", None, unit, f"{text} [{unit}]", **kw)


#: Rows the model-exchange plant appends to SeaPlant's table (value references follow).
SEA_PLANT_ME_EXTRA: tuple[Variable, ...] = (
    _real("sensor_period", "parameter", 1e-3, "s",
          "Sample period of the torque sensor tau_L_meas (and of omega_L in load_mode 1): "
          "time events at t0 + k sensor_period"),
    *(_me_real(f"x.{n}", u, f"Continuous state: {d}") for n, u, _, d in _ME_STATES),
    *(_me_real(f"der(x.{n})", du, f"Derivative of the continuous state x.{n}",
               derivative_of=f"x.{n}") for n, _, du, _ in _ME_STATES),
    _me_real("spring1.extension", "m", "Event indicator: extension of spring 1, "
             "spring_pretension + r (phi_A - phi_L); its cable is slack below 0",
             indicator=True),
    _me_real("spring1.over_travel", "m", "Event indicator: extension of spring 1 minus its "
             "travel; at its end stop above 0", indicator=True),
    _me_real("spring2.extension", "m", "Event indicator: extension of spring 2, "
             "spring_pretension - r (phi_A - phi_L); its cable is slack below 0",
             indicator=True),
    _me_real("spring2.over_travel", "m", "Event indicator: extension of spring 2 minus its "
             "travel; at its end stop above 0", indicator=True),
)

#: Models with a native build only (no pythonfmu recipe): model name -> Model.
NATIVE_ONLY: dict[str, Model] = {
    "SeaPlantME": Model(
        SEA_PLANT + SEA_PLANT_ME_EXTRA, MODELS["SeaPlant"].description, (1.0, 1e-3),
        {"tau_L": ("phi_L_in", "x.phi_A", "x.phi_L"), "phi_A": ("x.phi_A",),
         "omega_A": ("x.omega_A",), "phi_L": ("phi_L_in", "x.phi_L"),
         "omega_L": ("x.omega_L",), "omega_cmd": ("omega_d",),
         **{f"der({x})": (*_ME_INPUTS, *_X) for x in _X}},
        c=NativeC(("sea_plant_me.c", "sea_plant_me_fmu.c", "sea_plant_model.c"),
                  ("sea_plant_me.h", "sea_plant_model.h", "sea_plant_glue.h", "sea_noise.h"),
                  "SeaPlantME",
                  ("me",))),
}


def native_models() -> dict[str, Model]:
    """Every model with a native build: those of :data:`MODELS`, then :data:`NATIVE_ONLY`."""
    return {**{n: m for n, m in MODELS.items() if m.c is not None}, **NATIVE_ONLY}


#: Model name -> table.
FMUS: dict[str, tuple[Variable, ...]] = {name: m.table for name, m in MODELS.items()}
#: The models a plain ``sea-fmu build`` builds, and those with a native C build.
DEFAULT_BUILD = tuple(name for name, m in MODELS.items() if m.default_build)
NATIVE = tuple(name for name, m in MODELS.items() if m.native)
#: Commands the native SeaPlant's delay line holds (``SEA_PLANT_MAX_PENDING`` in
#: ``sea_fmu/fmu/c/model/sea_plant_model.h``; tests/cosim/test_adversarial_validate.py keeps the
#: two equal). A communication step ``h`` needs ``T_d / h <= NATIVE_DELAY_LINE - 2``
#: (the native plant refuses the first delayed step otherwise, and ``validate`` checks the
#: same rule: :func:`sea_fmu.cosim.scenario.checks.delay_line_problem`).
NATIVE_DELAY_LINE = 1024


if __name__ == "__main__":
    print(interface_document(), end="")
