"""Native FMUs: SeaPlant, SeaController and HumanArm as FMI 2.0 co-simulation C code.

The pythonfmu FMUs of :mod:`sea_fmu.fmu.build` run only inside a Python process that
has numpy and scipy. The FMUs built here are plain shared libraries compiled from
the C sources in ``sea_fmu/fmu/c/`` (``model/`` equations and glue, ``fmi2/``
plumbing, ``headers/fmi2``) with the system C compiler
(``cc -shared -fPIC -O2 -std=c99``, ``-lm`` only), so Simulink, Modelica tools,
real-time targets or a C program load them with no Python in the process. Each
archive carries ``sources/`` (any importer, or ``fmpy compile``, can rebuild it
for its platform), ``binaries/<platform>/<model>.so`` and, where a mingw-w64 cross
compiler is installed, ``binaries/win64/<model>.dll`` built from the same
``sources/`` (:mod:`sea_fmu.fmu.crossbuild`; the returned paths' ``notes`` say when
it is not).

Same interface
--------------
``modelDescription.xml`` and the C table of variables (``model_config.h``,
``model_variables.c``) are generated from :mod:`sea_fmu.core.interface`, so names,
value references, causality, variability, types, start values, units and
descriptions are those of the pythonfmu FMUs: every parameter can be set by the
host before initialisation, as in the pythonfmu FMUs.

What is computed when
---------------------
*When the SeaController leaves initialisation mode, in C* (``sea_synthesis.c``,
``poly.c``, ``sea_linalg.c``, C99 and libm only): the parameter checks, then the
design the Python core makes (:class:`sea_fmu.core.controller.SeaControllerModel`):
the H2 2-DOF synthesis (spectral factorisations in ``sigma = s^2``, the
Diophantine equation, C1, C2) or the PI design, for the plant with the Pade
approximant of its input delay ``T_d`` (order ``pade_order``; the approximant's phase
checked at the loop's bandwidth as the core does), the anti-windup observer form of
the torque loop, the compensator ``C_L`` of the chosen kind (the paper's ``G2`` or
the inverse one with its low-pass), the velocity filter ``s/(T_f s + 1)``, and
their discretisation by Tustin or ZOH (as :func:`scipy.signal.cont2discrete`; the
matrix exponential picks the Pade degree and scaling of :func:`scipy.linalg.expm`).
A design the core refuses (roots on the imaginary axis, ``a`` and ``b`` not
coprime, ``P(0) = 0``, an unstable loop, an anti-windup feedthrough >= 1) makes
``fmi2ExitInitializationMode`` return ``fmi2Error`` with the core's reason in the
log. ``fmi2Reset`` and new parameter values give a new design (retuning between
runs); a parameter the interface marked ``tunable`` would be picked up by the next
``doStep`` (the interface marks none: they are ``fixed``, as in the pythonfmu FMU).
Roots: eigenvalues of the balanced companion matrix by the Francis double-shift QR
iteration, polished by Newton steps (``poly.h`` states the accuracy). The design
agrees with the Python core's to about 1e-12 relative on Table 1
(``tests/test_native_synthesis.py``); one design takes tens of microseconds
(``benchmarks/bench_native_synthesis.py``).

*At build time, in Python*: only the start values. ``settings`` (``sea-fmu build
--native --set X=V``, names in :data:`DESIGN_PARAMETERS`) change the default of a
design parameter in the model description and the C table; a host may still set
any other value. :data:`BUILD_FIXED` is empty: no parameter is fixed at build time.

Differences from the pythonfmu FMUs
-----------------------------------
* Sensor noise: the C plant draws it from its own seeded generator
  (xoshiro256** with Box-Muller), not numpy's PCG64; same variance, different
  sequence. Trajectories are compared with the noise off.
* The plant delays the command by ``T_d`` exactly as the Python plant (the step split
  at the delayed switching instants); its delay line holds 1024 commands, so a step
  ``h`` with ``T_d / h > 1022`` is refused naming ``h`` (the Python plant's is unbounded).
* The plant integrates with the same RK4 substeps as the Python plant, through
  the same precomputed affine maps while the springs are linear; the two agree
  to about 1e-13 (summation order).
* Rejections follow FMI 2.0: a bad parameter or a design the core refuses, a
  non-finite input (named), a ``doStep`` at the wrong communication point or
  (controller) of a size that is not a whole number of samples ``Ts`` (both
  values named), a step that would make a state or output non-finite, a call
  not allowed in the current state of the FMI 2.0 state machine, a NULL
  argument, an unknown value reference, a fixed parameter set after
  initialisation, an FMU state that is not one of the instance's own live states
  or a serialised state that is not this binary's: each returns ``fmi2Error``
  with a logged reason, and the instance enters the error state (then
  ``fmi2Reset``, ``fmi2SetFMUstate`` of a state saved earlier, the getters and
  ``fmi2FreeInstance`` are allowed). (The pythonfmu FMUs return ``fmi2Discard``
  or ignore, a limitation of the pythonfmu wrapper.)
* An FMU state belongs to the instance that made it (``fmi2GetFMUstate`` or
  ``fmi2DeSerializeFMUstate``) until freed; another instance refuses it without
  reading it. To move a state between instances or processes, serialise it: the
  bytes carry magic, format, the GUID, the size and a checksum, and a restored
  state is validated (phase, clock, integer values, parameters against the
  substep limit; sizes and matrices are rebuilt from the parameters).
* Limits (see :mod:`sea_fmu.core.plant` and :mod:`sea_fmu.core.controller`, which
  the C code mirrors): the plant refuses a ``max_substep`` above the RK4 substep
  limit of its parameters, more than 100000 substeps per step and a step that
  would make a state or output non-finite; the controller refuses a sample whose
  command exceeds ``1e6 omega_max``. A refused step leaves the model as it was.

Multi-rate controller
---------------------
The native SeaController accepts a communication step ``h = m Ts`` for any whole
``m >= 1`` (``|h/Ts - m| <= 1e-9 m``, ``m <= 100000``), and ``h`` may change from
step to step (``canHandleVariableCommunicationStepSize="true"``): ``doStep(t, m Ts)``
runs the ``m`` samples at ``t + k Ts`` (``k = 0 .. m-1``) with the inputs held over
the step and publishes the last sample's outputs. Any other ``h`` is refused with
a message naming ``h`` and ``Ts``. The pythonfmu SeaController follows the same rule.

The default output folder is ``<cache root>/<version>/native`` beside the
pythonfmu FMUs' ``fmus`` folder (:func:`sea_fmu.fmu.build.default_cache_dir`), with a
subfolder ``custom-<hash>`` per set of non-default ``settings``. An FMU is rebuilt
only when the SHA-256 of everything that goes into it (static and generated
sources, compiler identity and flags) differs from its stamp file.
"""

from __future__ import annotations

import hashlib
import math
import os
import shlex
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from xml.etree import ElementTree as ET

import sea_fmu
from sea_fmu.core import interface
from sea_fmu.core.controller import STEP_RULE, ControllerConfig
from sea_fmu.core.errors import ParameterError, SeaFmuError
from sea_fmu.core.params import DesignWeights, PIGains, SeaParams, check_typed
from sea_fmu.fmu import crossbuild
from sea_fmu.fmu.build import (
    BuildError,
    BuiltFmus,
    c_compiler,
    compiler_identity,
    default_cache_dir,
    read_stamp,
    write_atomic,
)

__all__ = ["NativeBuildError", "NativeSettingsError", "NATIVE_MODELS", "BUILD_FIXED",
           "DESIGN_PARAMETERS", "build_native_fmus", "native_fmu_path", "native_cache_dir",
           "resolve_settings", "native_source_dir", "header_dir", "source_file",
           "c_source_root", "c_include_flags", "platform_folder", "compile_command"]

#: Model name -> (model header, model struct, hand-written C sources), for the models of
#: :data:`sea_fmu.core.interface.NATIVE` (a test keeps the two the same).
NATIVE_MODELS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "SeaPlant": ("sea_plant_model.h", "SeaPlant", ("sea_plant_model.c", "sea_plant_fmu.c")),
    "SeaController": ("sea_controller_model.h", "SeaController",
                      ("sea_controller_model.c", "sea_controller_fmu.c", "sea_synthesis.c",
                       "poly.c", "sea_linalg.c")),
    "HumanArm": ("human_arm_model.h", "HumanArm", ("human_arm_model.c", "human_arm_fmu.c")),
}
#: The version-neutral core (``c/core``), compiled into every native FMU.
CORE_SOURCES = ("fmu_core.c", "fmu_cosim.c", "fmu_me.c")
CORE_FILES = (*CORE_SOURCES, "fmu_core.h")
#: The FMI 2.0 adapter and headers.
FMI2_FILES = ("fmi2Functions.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: Hand-written sources shipped in every FMI 2.0 FMU.
COMMON_SOURCES = (*CORE_FILES, *FMI2_FILES)
#: Hand-written headers a model needs besides its model header.
MODEL_HEADERS: dict[str, tuple[str, ...]] = {
    "SeaController": ("sea_synthesis.h", "poly.h", "sea_linalg.h"),
}
#: SeaController parameters fixed at build time: none, the design is made in C when the
#: FMU leaves initialisation mode (kept for the callers that check it).
BUILD_FIXED: tuple[str, ...] = ()
#: SeaController parameters whose default ``settings`` may change at build time
#: (``sea-fmu build --native --set``): the ones the design depends on.
DESIGN_PARAMETERS = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "rho", "lam", "k", "Kp", "Ki", "Ts",
                     "T_f", "method", "compensator_cutoff_hz", "T_d", "pade_order")
#: Compiler flags (the compiler is ``$CC`` or ``cc``).
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-fvisibility=hidden")
LIBS = ("-lm",)

_STAMP_FORMAT = b"sea-fmu-native/2"


class NativeBuildError(BuildError):
    """A native FMU cannot be built (no C compiler, compilation failed, bad name)."""


class NativeSettingsError(SeaFmuError, ValueError):
    """Build-time settings are invalid; ``problems`` lists every one.

    Attributes
    ----------
    problems : list of str
        One ``name: message`` per problem.
    """

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("invalid native build settings:\n  " + "\n  ".join(self.problems))


# ---------------------------------------------------------------------------- settings
def _controller_table() -> dict[str, interface.Variable]:
    return {v.name: v for v in interface.variables("SeaController")}


def resolve_settings(settings: Mapping[str, object] | None = None) -> dict[str, float | int]:
    """The default design parameters: the interface defaults updated with ``settings``.

    Parameters
    ----------
    settings : mapping, optional
        ``name -> value`` for names in :data:`DESIGN_PARAMETERS`; values may be numbers or
        strings (as from ``--set X=V``); ``method`` also takes ``"tustin"``/``"zoh"``.

    Returns
    -------
    dict
        Every name of :data:`DESIGN_PARAMETERS` with its value (``method`` as its integer
        code).

    Raises
    ------
    NativeSettingsError
        Listing every unknown name, malformed value and invalid parameter.
    """
    table = _controller_table()
    values: dict[str, float | int] = {name: table[name].start for name in DESIGN_PARAMETERS}
    problems: list[str] = []
    codes = {name: code for code, name in interface.METHOD_CODES.items()}
    for name, raw in (settings or {}).items():
        if name not in DESIGN_PARAMETERS:
            problems.append(f"{name}: not a design parameter of the native SeaController; "
                            f"those are {', '.join(DESIGN_PARAMETERS)}")
            continue
        if name == "method" and isinstance(raw, str) and raw.strip().lower() in codes:
            values[name] = codes[raw.strip().lower()]
            continue
        try:  # the one check of a value against its FMI type (core.params)
            values[name] = check_typed(name, raw, table[name].type, text=True)
        except ParameterError as exc:
            problems.append(str(exc))
    if not problems:
        problems += _config_problems(values)
    if problems:
        raise NativeSettingsError(problems)
    return values


def _config_problems(values: Mapping[str, float | int]) -> list[str]:
    """Every invalid default value (each part validated on its own)."""
    problems = []
    parts = (
        (SeaParams, {n: values[n] for n in ("J_A", "b_f", "K_s", "K_pv", "K_iv", "T_d")}),
        (DesignWeights, {n: values[n] for n in ("rho", "lam", "k")}),
        (PIGains, {n: values[n] for n in ("Kp", "Ki")}),
    )
    for cls, kwargs in parts:
        for name, value in kwargs.items():
            try:
                cls(**{name: value})
            except ValueError as exc:
                problems.append(str(exc))
    if int(values["method"]) not in interface.METHOD_CODES:
        codes = ", ".join(f"{k} {v}" for k, v in interface.METHOD_CODES.items())
        problems.append(f"method: must be one of {codes}; got {values['method']!r}")
    for name in ("Ts", "T_f", "compensator_cutoff_hz", "pade_order"):
        try:
            ControllerConfig(**{name: values[name]})
        except ValueError as exc:
            problems.append(str(exc))
    return problems


# ---------------------------------------------------------------------------- generated C
def _c_double(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise NativeBuildError(f"non-finite value {x!r} in generated C")
    text = repr(x)
    return text if any(c in text for c in ".e") else text + ".0"


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_ident(name: str) -> str:
    return name.replace("der(", "der_").replace(")", "").replace(".", "_")


_C_TYPE = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Boolean": "TYPE_BOOLEAN",
           "String": "TYPE_STRING"}


def _model_config_h(name: str, guid: str, *, header: str | None = None,
                    struct: str | None = None, table=None, cosimulation: bool = True,
                    model_exchange: bool = False, n_states: int = 0,
                    n_indicators: int = 0) -> str:
    if header is None:
        header, struct, _ = NATIVE_MODELS[name]
    table = interface.variables(name) if table is None else table
    lines = [
        "/*",
        f" * model_config.h - GENERATED by sea_fmu.fmu.native from sea_fmu/core/interface.py "
        f"(sea_fmu {sea_fmu.__version__}): do not edit.",
        f" * {name}: value references are the rows of its table of variables.",
        " */",
        "#ifndef MODEL_CONFIG_H",
        "#define MODEL_CONFIG_H",
        "",
        f'#define MODEL_IDENTIFIER_STRING "{name}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define N_VARIABLES {len(table)}",
        f"#define FMU_COSIMULATION {int(cosimulation)}",
        f"#define FMU_MODEL_EXCHANGE {int(model_exchange)}",
        f"#define MODEL_N_STATES {n_states}",
        f"#define MODEL_N_INDICATORS {n_indicators}",
        "",
    ]
    lines += [f"#define VR_{_c_ident(v.name)} {vr}" for vr, v in enumerate(table)]
    lines += ["", f'#include "{header}"', f"typedef {struct} ModelData;", "",
              "#endif /* MODEL_CONFIG_H */", ""]
    return "\n".join(lines)


def _variables_c(name: str, fixed: Mapping[str, float | int]) -> str:
    table = interface.variables(name)
    lines = [
        "/*",
        f" * model_variables.c - GENERATED by sea_fmu.fmu.native from sea_fmu/core/interface.py "
        f"(sea_fmu {sea_fmu.__version__}): do not edit.",
        f" * The table of variables of {name}: value reference = row.",
        " * {name, type, causality, variability, start, string start}",
        " */",
        '#include "fmu_core.h"',
        "",
        "const VariableInfo MODEL_VARIABLES[N_VARIABLES] = {",
    ]
    for vr, v in enumerate(table):
        start = _start(v, fixed)
        if v.type == "String":
            number, text = "0.0", _c_string(str(start))
        else:
            number, text = _c_double(float(start)), "NULL"
        lines.append(f"    /* {vr:2d} */ {{{_c_string(v.name)}, {_C_TYPE[v.type]}, "
                     f"CAUSALITY_{v.causality.upper()}, VARIABILITY_{v.variability.upper()}, "
                     f"{number}, {text}}},")
    lines += ["};", ""]
    return "\n".join(lines)


def _start(v: interface.Variable, fixed: Mapping[str, float | int]):
    if v.name in fixed:
        return fixed[v.name]
    return v.start


# ---------------------------------------------------------------------------- XML
def _fmt_start(v: interface.Variable, start) -> str:
    if v.type == "Boolean":
        return "true" if start else "false"
    if v.type == "Integer":
        return str(int(start))
    if v.type == "Real":
        return f"{float(start):.16g}"  # as pythonfmu writes it, so the XML is the same
    return str(start)


def _model_description(name: str, guid: str, fixed: Mapping[str, float | int],
                       sources: list[str]) -> bytes:
    model = interface.MODELS[name]
    desc, (stop, step) = model.description, model.experiment
    if name == "SeaController":
        step = float(fixed["Ts"])
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": name, "guid": guid,
        "description": f"{desc}. Native C implementation, no Python needed"
                       + (f". {STEP_RULE}" if name == "SeaController" else ""),
        "author": "sea-fmu developers", "license": "MIT", "version": sea_fmu.__version__,
        "generationTool": f"sea-fmu {sea_fmu.__version__} (sea_fmu.fmu.native)",
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    caps = model.capabilities()
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": name, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize":
            str(caps["canHandleVariableCommunicationStepSize"]).lower(),
        "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess":
            str(caps["canBeInstantiatedOnlyOncePerProcess"]).lower(),
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": str(caps["canGetAndSetFMUstate"]).lower(),
        "canSerializeFMUstate": str(caps["canSerializeFMUstate"]).lower(),
        "providesDirectionalDerivative": "false"})
    files = ET.SubElement(cs, "SourceFiles")
    for src in sources:
        ET.SubElement(files, "File", {"name": src})
    units = ET.SubElement(root, "UnitDefinitions")
    for unit in interface.units_used(name):
        node = ET.SubElement(units, "Unit", {"name": unit})
        exponents = interface.UNITS[unit]
        if exponents:
            ET.SubElement(node, "BaseUnit", {k: str(e) for k, e in exponents.items()})
    cats = ET.SubElement(root, "LogCategories")
    for cat, text in (("logStatusWarning", "fmi2Warning"), ("logStatusDiscard", "fmi2Discard"),
                      ("logStatusError", "fmi2Error"), ("logStatusFatal", "fmi2Fatal")):
        ET.SubElement(cats, "Category", {"name": cat,
                                         "description": f"Log messages with {text} status."})
    ET.SubElement(cats, "Category", {"name": "logAll", "description": "Log all messages."})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(float(stop)),
                                              "stepSize": repr(float(step))})
    mv = ET.SubElement(root, "ModelVariables")
    outputs = []
    for vr, v in enumerate(interface.variables(name)):
        attrs = {"name": v.name, "valueReference": str(vr),
                 "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        type_attrs = {"start": _fmt_start(v, _start(v, fixed))}
        if v.type == "Real" and v.unit:
            type_attrs["unit"] = v.unit
        ET.SubElement(sv, v.type, type_attrs)
        if v.causality == "output":
            outputs.append(vr + 1)
    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for index in outputs:
        ET.SubElement(outs, "Unknown", {"index": str(index)})
    ET.indent(root, space="\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


# ---------------------------------------------------------------------------- build
#: The C tree by role (package data ``sea_fmu/fmu/c``): ``model/`` the equations and the
#: glue, ``fmi2/`` and ``fmi3/`` the FMI plumbing, ``headers/fmi2`` and ``headers/fmi3``
#: the standards' headers. File names are unique across it: an FMU's ``sources/`` is flat.
C_ROLES = ("model", "core", "fmi2", "fmi3", "headers/fmi2", "headers/fmi3")


def c_source_root() -> Path:
    """Root of the C tree (package data ``sea_fmu/fmu/c``)."""
    root = Path(__file__).resolve().parent / "c"
    if not (root / "core" / "fmu_core.c").is_file():
        raise NativeBuildError(f"the native C sources are missing from {root}; "
                               "reinstall sea-fmu")
    return root


def native_source_dir() -> Path:
    """Folder of the models' C sources (``sea_fmu/fmu/c/model``: equations and glue)."""
    return c_source_root() / "model"


def header_dir(fmi_version: str = "2.0") -> Path:
    """Folder of the FMI headers of ``fmi_version`` (``"2.0"`` or ``"3.0"``)."""
    major = {"2.0": "fmi2", "3.0": "fmi3"}.get(str(fmi_version))
    if major is None:
        raise NativeBuildError(f"unknown FMI version {fmi_version!r}; known: '2.0', '3.0'")
    return c_source_root() / "headers" / major


def source_file(name: str) -> Path:
    """The C file ``name`` wherever it lives in the C tree (names are unique)."""
    root = c_source_root()
    found = [root / role / name for role in C_ROLES if (root / role / name).is_file()]
    if len(found) != 1:
        raise NativeBuildError(f"C source {name!r}: {len(found)} files of that name in "
                               f"{root} (expected 1)")
    return found[0]


def c_include_flags() -> list[str]:
    """``-I`` flags for compiling from the C tree itself (the FMUs' ``sources/`` is flat)."""
    root = c_source_root()
    return [flag for role in C_ROLES for flag in ("-I", str(root / role))]


def platform_folder() -> tuple[str, str]:
    """FMI 2.0 ``binaries/`` folder and shared-library suffix of this machine."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    if sys.platform == "win32":
        return f"win{bits}", ".dll"
    raise NativeBuildError(f"unsupported platform {sys.platform!r} for native FMUs")


def _compiler() -> list[str]:
    cc = c_compiler()
    if cc is None:
        name = os.environ.get("CC", "cc")
        raise NativeBuildError(f"no C compiler: {name!r} is not on the PATH "
                               "(set CC or install cc)")
    return cc


def compile_command(source_dir: Path, sources: Iterable[str], output: Path,
                    extra_cflags: Sequence[str] = ()) -> list[str]:
    """The compiler call that builds ``output`` from ``sources`` in ``source_dir``.

    ``extra_cflags`` come after :data:`CFLAGS` (e.g. ``-fsanitize=address,undefined``).
    """
    return [*_compiler(), *CFLAGS, *extra_cflags, "-I", str(source_dir),
            *(str(source_dir / s) for s in sources), "-o", str(output), *LIBS]


def _compiler_identity() -> str:
    cc = _compiler()
    return compiler_identity(cc) or " ".join(cc)


def _files(name: str, fixed: Mapping[str, float | int]) -> dict:
    """``sources/`` content and the C files to compile (GUID placeholder not yet set)."""
    header, _, model_sources = NATIVE_MODELS[name]
    files: dict[str, str | bytes] = {}
    for rel in (*COMMON_SOURCES, header, *MODEL_HEADERS.get(name, ()), *model_sources):
        files[rel] = source_file(rel).read_bytes()
    files["model_variables.c"] = _variables_c(name, fixed)
    compiled = [*CORE_SOURCES, "fmi2Functions.c", "model_variables.c", *model_sources]
    return {"files": files, "compiled": compiled}


def _digest(parts: Iterable[bytes]) -> str:
    h = hashlib.sha256(_STAMP_FORMAT)
    for part in parts:
        h.update(hashlib.sha256(part).digest())
    return h.hexdigest()


def _build_one(name: str, out: Path, fixed: Mapping[str, float | int],
               compiler_id: str, force: bool, extra_cflags: Sequence[str] = ()) -> Path:
    fixed = fixed if name == "SeaController" else {}
    spec = _files(name, fixed)
    files, compiled = spec["files"], spec["compiled"]
    as_bytes = {k: v.encode() if isinstance(v, str) else v for k, v in files.items()}
    # the GUID is a digest of the content, so identical builds get identical GUIDs
    content = _digest([name.encode(), sea_fmu.__version__.encode(),
                       *(k.encode() + b"\0" + v for k, v in sorted(as_bytes.items()))])
    guid = "{" + str(uuid.UUID(content[:32])) + "}"
    stamp = _digest([content.encode(), compiler_id.encode(), crossbuild.identity().encode(),
                     " ".join((*CFLAGS, *extra_cflags, *LIBS)).encode()])
    target, stamp_file = out / f"{name}.fmu", out / f"{name}.stamp"
    try:
        if (not force and target.is_file()
                and read_stamp(stamp_file) == stamp):
            return target
    except OSError:
        pass
    as_bytes["model_config.h"] = _model_config_h(name, guid).encode()
    folder, suffix = platform_folder()
    with tempfile.TemporaryDirectory(prefix="sea-fmu-native-") as tmp:
        src_dir = Path(tmp) / "sources"
        src_dir.mkdir()
        for rel, data in as_bytes.items():
            (src_dir / rel).write_bytes(data)
        lib = Path(tmp) / f"{name}{suffix}"
        cmd = compile_command(src_dir, compiled, lib, extra_cflags)
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.SubprocessError) as exc:
            raise NativeBuildError(f"cannot run the C compiler for {name}: {exc}") from None
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling {name} failed ({shlex.join(cmd)}):\n"
                                   f"{proc.stderr.strip()}")
        members = {f"sources/{rel}": data for rel, data in as_bytes.items()}
        members["modelDescription.xml"] = _model_description(name, guid, fixed, compiled)
        members[f"binaries/{folder}/{name}{suffix}"] = lib.read_bytes()
        members.update(crossbuild.cross_binaries(name, src_dir, compiled))
        write_atomic(target, members=members)
    write_atomic(stamp_file, stamp.encode())
    return target


def native_cache_dir(settings: Mapping[str, object] | None = None) -> Path:
    """Default folder of the native FMUs built with ``settings``.

    ``<cache root>/<version>/native`` for the default settings, else its
    subfolder ``custom-<12 hex digits of the settings' hash>``.
    """
    base = default_cache_dir().parent / "native"
    values = resolve_settings(settings)
    defaults = resolve_settings(None)
    if values == defaults:
        return base
    key = repr(sorted((k, float(v)) for k, v in values.items())).encode()
    return base / f"custom-{hashlib.sha256(key).hexdigest()[:12]}"


def build_native_fmus(out_dir: Path | str | None = None,
                      names: Iterable[str] | None = ("SeaPlant", "SeaController", "HumanArm"),
                      force: bool = False,
                      settings: Mapping[str, object] | None = None,
                      extra_cflags: Sequence[str] = ()) -> dict[str, Path]:
    """Build the native FMUs, reusing those that are up to date.

    Parameters
    ----------
    out_dir : path, optional
        Folder for the FMUs; default :func:`native_cache_dir` of ``settings``.
    names : iterable of str, optional
        FMUs to build (default, or None: all of :data:`NATIVE_MODELS`).
    force : bool
        Rebuild even if the stamp says the FMU is up to date.
    settings : mapping, optional
        Default values of SeaController design parameters, ``name -> value`` for names
        in :data:`DESIGN_PARAMETERS` (default: the interface defaults, paper Table 1);
        a host can still set any value.
    extra_cflags : sequence of str
        Compiler flags added after :data:`CFLAGS`, for instance
        ``("-fsanitize=address,undefined", "-fno-omit-frame-pointer")`` (part of the
        stamp; the default folder gets a ``cflags-<hash>`` subfolder).

    Returns
    -------
    dict of str to pathlib.Path
        FMU name -> path of the ``.fmu`` file.

    Raises
    ------
    NativeSettingsError
        If ``settings`` are invalid (every problem listed).
    NativeBuildError
        If a name is unknown, there is no C compiler, compilation fails or the
        output folder cannot be written.

    Examples
    --------
    >>> paths = build_native_fmus(settings={"Ts": 5e-4})   # doctest: +SKIP
    >>> paths["SeaController"].name                         # doctest: +SKIP
    'SeaController.fmu'
    """
    wanted = list(NATIVE_MODELS) if names is None else list(dict.fromkeys(names))
    unknown = [n for n in wanted if n not in NATIVE_MODELS]
    if unknown:
        raise NativeBuildError(f"unknown FMU {', '.join(map(repr, unknown))}; "
                               f"known: {', '.join(NATIVE_MODELS)}")
    fixed = resolve_settings(settings)
    extra_cflags = tuple(str(f) for f in extra_cflags)
    if out_dir is not None:
        out = Path(out_dir).expanduser()
    else:
        out = native_cache_dir(settings)
        if extra_cflags:
            key = hashlib.sha256("\0".join(extra_cflags).encode()).hexdigest()[:12]
            out = out / f"cflags-{key}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NativeBuildError(f"cannot create the FMU folder {out}: "
                               f"{exc.strerror or exc}") from None
    compiler_id = _compiler_identity()
    # one compiler process per FMU, run side by side
    with ThreadPoolExecutor(max_workers=len(wanted) or 1) as pool:
        jobs = {name: pool.submit(_build_one, name, out, fixed, compiler_id, force,
                                  extra_cflags)
                for name in wanted}
    paths = BuiltFmus()
    for name, job in jobs.items():
        try:
            paths[name] = job.result()
        except OSError as exc:
            raise NativeBuildError(f"cannot write {out / (name + '.fmu')}: "
                                   f"{exc.strerror or exc}") from None
    paths.notes = crossbuild.notes()  # e.g. no win64 binaries: no cross compiler here
    return paths


def native_fmu_path(name: str, out_dir: Path | str | None = None,
                    settings: Mapping[str, object] | None = None) -> Path:
    """Path of the native FMU ``name``, building it first if needed.

    Parameters
    ----------
    name : str
        ``SeaPlant``, ``SeaController`` or ``HumanArm``.
    out_dir : path, optional
        Folder of the FMUs; default :func:`native_cache_dir` of ``settings``.
    settings : mapping, optional
        Default SeaController design parameters (see :func:`build_native_fmus`).

    Raises
    ------
    NativeBuildError, NativeSettingsError
        As :func:`build_native_fmus`.
    """
    return build_native_fmus(out_dir, names=[name], settings=settings)[name]

