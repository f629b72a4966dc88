"""One builder for every native FMU: FMI 2.0 and 3.0, co-simulation and model exchange.

A native model is its C file(s) and its row in :mod:`sea_fmu.core.interface`: a
:class:`~sea_fmu.core.interface.Model` with its table of variables, dependencies and
capabilities and a :class:`~sea_fmu.core.interface.NativeC` naming its C sources, its
state struct and its interfaces (``cs``, ``me``). :func:`build_fmu` makes from it, for
one FMI version:

* ``model_config.h`` and ``model_variables.c`` (value reference = row of the table;
  ``FMU_COSIMULATION``, ``FMU_MODEL_EXCHANGE``, the numbers of states and indicators);
* the binary for this machine, compiled from the model's files, the version-neutral
  core (``sea_fmu/fmu/c/core``) and the FMI 2.0 or 3.0 adapter (``c/fmi2``,
  ``c/fmi3``) with the system C compiler (``cc -shared -fPIC -O2 -std=c99``, ``-lm``
  only), and ``binaries/win64`` (FMI 2.0) or ``binaries/x86_64-windows`` (FMI 3.0)
  where a MinGW-w64 cross compiler is found (:mod:`sea_fmu.fmu.crossbuild`);
* ``sources/``: every file compiled and included (only that version's FMI headers),
  ``buildDescription.xml`` and ``CMakeLists.txt`` (the recipe of ``docs/cmake``:
  ``cmake -S <fmu>/sources -B build``);
* ``modelDescription.xml``, by the one writer of its FMI version
  (:func:`fmi2_model_description`, :func:`fmi3_model_description`): the interfaces of
  the row, the variables, units, default experiment and a complete ``ModelStructure``
  (outputs, state derivatives and initial unknowns; ``dependencies`` from
  :attr:`Model.feedthrough <sea_fmu.core.interface.Model>`, empty where an output
  depends on no input at the same instant).

A content digest names the FMU (GUID / instantiation token) and a stamp of everything
that goes into the binary (sources, compiler identity and flags) lets an up-to-date
FMU be reused. :mod:`sea_fmu.fmu.native` (FMI 2.0 co-simulation, ``build_native_fmus``)
and :mod:`sea_fmu.fmu.native3` (FMI 3.0 co-simulation and the model-exchange plant) are
the entry points the CLI and the scenarios use; both call this module.

Settings (``sea-fmu build --native --set X=V``) change the default of a design parameter
of the SeaController (:data:`DESIGN_PARAMETERS`) in its model description and C table;
a host may still set any other value; :data:`BUILD_FIXED` is empty.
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
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET

import sea_fmu
from sea_fmu.core import interface
from sea_fmu.core.controller import STEP_RULE, ControllerConfig, SeaControllerModel
from sea_fmu.core.errors import ParameterError, SeaFmuError
from sea_fmu.core.params import DesignWeights, PIGains, SeaParams, check_typed
from sea_fmu.core.synthesis import Structure
from sea_fmu.core.waiting import run_process
from sea_fmu.fmu import crossbuild, docs
from sea_fmu.fmu.build import (
    BuildError,
    c_compiler,
    compiler_identity,
    default_cache_dir,
    read_stamp,
    write_atomic,
)

__all__ = ["NativeBuildError", "NativeSettingsError", "BUILD_FIXED", "DESIGN_PARAMETERS",
           "CFLAGS", "LIBS", "FMI_VERSIONS", "FMI3_PLATFORM", "build_fmu", "native_model",
           "resolve_settings", "c_source_root", "native_source_dir", "header_dir",
           "source_file", "c_include_flags", "platform_folder", "fmi3_platform_folder",
           "compile_command", "fmi2_model_description", "fmi3_model_description"]

#: SeaController parameters fixed at build time: none, the design is made in C when the
#: FMU leaves initialisation mode (kept for the callers that check it).
BUILD_FIXED: tuple[str, ...] = ()
#: SeaController parameters whose default ``settings`` may change at build time
#: (``sea-fmu build --native --set``): the ones the design depends on.
DESIGN_PARAMETERS = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "rho", "lam", "k", "Kp", "Ki", "Ts",
                     "T_f", "method", "compensator_cutoff_hz", "T_d", "pade_order")
#: The model the settings are the design of; its sample period ``Ts`` is the default step.
SETTINGS_MODEL = "SeaController"
#: Compiler flags (the compiler is ``$CC`` or ``cc``).
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-fvisibility=hidden")
LIBS = ("-lm",)
FMI_VERSIONS = ("2.0", "3.0")
#: FMI 3.0 platform tuple by FMI 2.0 platform folder.
FMI3_PLATFORM = {"linux64": "x86_64-linux", "darwin64": "x86_64-darwin",
                 "win64": "x86_64-windows", "linux32": "x86-linux", "win32": "x86-windows"}

#: The C tree by role (package data ``sea_fmu/fmu/c``): ``model/`` the equations and the
#: glue, ``core/`` the version-neutral core, ``fmi2/`` and ``fmi3/`` the adapters,
#: ``headers/fmi2`` and ``headers/fmi3`` the standards' headers. File names are unique
#: across it: an FMU's ``sources/`` is flat.
C_ROLES = ("model", "core", "fmi2", "fmi3", "headers/fmi2", "headers/fmi3")
#: C shared with the rest of sea-fmu that a model may name too (the HIL protocol and
#: SHA-256 of ``sea_fmu/hil/c``, used by the native SeaPlantBridge as they are, and the
#: core's ``sea_digits.h``).
C_SHARED = (Path(__file__).resolve().parent.parent / "hil" / "c",)
#: The core: compiled into every native FMU (``fmu_forwarders.h``: the FMI functions
#: that are the same call in both versions, expanded by each adapter; ``sea_digits.h``
#: of ``sea_fmu/hil/c``: the double formatter of every message, shared with the rig).
CORE_SOURCES = ("fmu_core.c", "fmu_cosim.c", "fmu_me.c")
CORE_FILES = (*CORE_SOURCES, "fmu_core.h", "fmu_forwarders.h", "sea_digits.h")
#: Per FMI version: the adapter, and the files shipped with it (adapter and headers).
ADAPTER = {"2.0": "fmi2Functions.c", "3.0": "fmi3Functions.c"}
FMI_FILES = {
    "2.0": ("fmi2Functions.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    "3.0": ("fmi3Functions.c", "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h",
            "LICENSE-fmi3-headers.txt"),
}
_STAMP_FORMAT = b"sea-fmu-native/3"
_INTERFACE_NAMES = {"cs": "co-simulation", "me": "model exchange"}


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
    defaults = _defaults()
    values = dict(defaults)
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
    if not problems and values != defaults:  # the defaults are designed by the tests
        problems += _design_problems(values)
    if problems:
        raise NativeSettingsError(problems)
    return values


def _defaults() -> dict[str, float | int]:
    """The interface defaults of :data:`DESIGN_PARAMETERS` (paper Table 1): their design is
    the native FMU's own, checked by ``tests/fmu/test_native.py``
    (``test_the_interface_defaults_design_without_a_problem``), not at every build."""
    table = _controller_table()
    return {name: table[name].start for name in DESIGN_PARAMETERS}


def _design_problems(values: Mapping[str, float | int]) -> list[str]:
    """The core's design of the defaults refused, as the native FMU's initialisation
    would refuse it (the synthesis, the Pade order's delay range, the sampled loop at
    ``Ts``: core.controller.SeaControllerModel, the rule the native synthesis shares),
    for both structures: the FMU's ``structure`` is chosen when it runs."""
    config = ControllerConfig.from_values(values)
    why: dict[str, list[str]] = {}
    for structure in Structure:
        try:
            SeaControllerModel(replace(config, structure=structure))
        except (ArithmeticError, ValueError) as exc:  # ParameterError, DesignError
            why.setdefault(str(exc), []).append("2-DOF" if structure is Structure.TWO_DOF
                                                else structure.name)
    return [f"{reason} (the {' and '.join(names)} design of these defaults)"
            for reason, names in why.items()]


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


# ---------------------------------------------------------------------------- the row
def native_model(name: str) -> interface.Model:
    """The :class:`~sea_fmu.core.interface.Model` of the native model ``name``.

    Raises
    ------
    NativeBuildError
        If ``name`` has no native build.
    """
    models = interface.native_models()
    if name not in models:
        raise NativeBuildError(f"unknown FMU {name!r}; the native ones are "
                               f"{', '.join(models)}")
    return models[name]


def _states(model: interface.Model) -> list[str]:
    return [v.derivative_of for v in model.table if v.derivative_of]


def _indicators(model: interface.Model) -> list[str]:
    return [v.name for v in model.table if v.indicator]


# ---------------------------------------------------------------------------- paths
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


def source_file(name: str, folder: str | Path | None = None) -> Path:
    """The C file ``name``: in ``folder`` if given, else wherever it is in the C tree."""
    if folder is not None:
        path = Path(folder) / name
        if not path.is_file():
            raise NativeBuildError(f"C source {name!r}: no file {path}")
        return path
    root = c_source_root()
    found = [root / role / name for role in C_ROLES if (root / role / name).is_file()]
    found += [d / name for d in C_SHARED if (d / name).is_file()]
    if len(found) != 1:
        raise NativeBuildError(f"C source {name!r}: {len(found)} files of that name in "
                               f"{root} (expected 1)")
    return found[0]


def c_include_flags() -> list[str]:
    """``-I`` flags for compiling from the C tree itself (the FMUs' ``sources/`` is flat)."""
    root = c_source_root()
    folders = [root / role for role in C_ROLES] + list(C_SHARED)
    return [flag for folder in folders for flag in ("-I", str(folder))]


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


def fmi3_platform_folder() -> tuple[str, str]:
    """FMI 3.0 ``binaries/`` folder (platform tuple) and library suffix of this machine."""
    folder, suffix = platform_folder()
    if folder not in FMI3_PLATFORM:
        raise NativeBuildError(f"no FMI 3.0 platform tuple for {folder!r}")
    return FMI3_PLATFORM[folder], suffix


def _binaries_folder(version: str) -> tuple[str, str]:
    return fmi3_platform_folder() if version == "3.0" else platform_folder()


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


def compiler_id() -> str:
    """The identity of the C compiler (part of every stamp)."""
    cc = _compiler()
    return compiler_identity(cc) or " ".join(cc)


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


def _generated(what: str, name: str) -> list[str]:
    return ["/*", f" * {what} - GENERATED by sea_fmu.fmu.builder from sea_fmu/core/interface.py "
            f"(sea_fmu {sea_fmu.__version__}): do not edit.", f" * {name}: value references "
            "are the rows of its table of variables.", " */"]


def model_config_h(name: str, model: interface.Model, guid: str) -> str:
    """``model_config.h`` of ``name``: identifier, GUID, value references, interfaces."""
    c = model.c
    lines = [*_generated("model_config.h", name), "#ifndef MODEL_CONFIG_H",
             "#define MODEL_CONFIG_H", "", f'#define MODEL_IDENTIFIER_STRING "{name}"',
             f'#define MODEL_GUID "{guid}"', f"#define N_VARIABLES {len(model.table)}",
             f"#define FMU_COSIMULATION {int('cs' in c.interfaces)}",
             f"#define FMU_MODEL_EXCHANGE {int('me' in c.interfaces)}",
             f"#define MODEL_N_STATES {len(_states(model))}",
             f"#define MODEL_N_INDICATORS {len(_indicators(model))}",
             f"#define N_INPUTS {len(_inputs(model))}", ""]
    lines += [f"#define VR_{_c_ident(v.name)} {vr}" for vr, v in enumerate(model.table)]
    lines.append("")
    if c.struct is not None:
        lines += [f'#include "{c.headers[0]}"', f"typedef {c.struct} ModelData;"]
    else:
        lines += ["typedef struct { char unused; } ModelData;  /* the state is in value[] */"]
    lines += ["", "#endif /* MODEL_CONFIG_H */", ""]
    return "\n".join(lines)


def _inputs(model: interface.Model) -> list[int]:
    return [vr for vr, v in enumerate(model.table) if v.causality == "input"]


def _start(v: interface.Variable, fixed: Mapping[str, float | int]):
    return fixed.get(v.name, v.start)


def variables_c(name: str, model: interface.Model, fixed: Mapping[str, float | int]) -> str:
    """``model_variables.c``: the table of variables as C data."""
    lines = [*_generated("model_variables.c", name),
             " /* {name, type, causality, variability, start, string start} */",
             '#include "fmu_core.h"', "", "const VariableInfo MODEL_VARIABLES[N_VARIABLES] = {"]
    for vr, v in enumerate(model.table):
        start = _start(v, fixed)
        if v.type == "String":
            number, text = "0.0", _c_string(str(start))
        else:
            number, text = _c_double(0.0 if start is None else float(start)), "NULL"
        lines.append(f"    /* {vr:2d} */ {{{_c_string(v.name)}, {_C_TYPE[v.type]}, "
                     f"CAUSALITY_{v.causality.upper()}, VARIABILITY_{v.variability.upper()}, "
                     f"{number}, {text}}},")
    lines += ["};", "", "/* the inputs' value references (doStep checks only these), then "
              "N_VARIABLES */", "const unsigned int MODEL_INPUTS[N_INPUTS + 1] = {"
              + "".join(f"{vr}, " for vr in _inputs(model)) + "N_VARIABLES};", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- XML: shared
def _fmt_start(v: interface.Variable, start) -> str:
    if v.type == "Boolean":
        return "true" if start else "false"
    if v.type == "Integer":
        return str(int(start))
    if v.type == "Real":
        return f"{float(start):.16g}"  # as pythonfmu writes it, so the XML is the same
    return str(start)


def _description(name: str, model: interface.Model, version: str) -> str:
    kinds = " and ".join(_INTERFACE_NAMES[k] for k in model.c.interfaces)
    rule = f". {STEP_RULE}" if name == SETTINGS_MODEL else ""
    return f"{model.description}. Native C implementation, FMI {version} {kinds}, " \
           f"no Python needed{rule}"


def _header(version: str, name: str, model: interface.Model, token: str) -> ET.Element:
    return ET.Element("fmiModelDescription", {
        "fmiVersion": version, "modelName": name,
        ("guid" if version == "2.0" else "instantiationToken"): token,
        "description": _description(name, model, version), "author": "sea-fmu developers",
        "license": "MIT", "version": sea_fmu.__version__,
        "generationTool": f"sea-fmu {sea_fmu.__version__} (sea_fmu.fmu.builder)",
        "variableNamingConvention": "structured"})


def _units(root: ET.Element, model: interface.Model) -> None:
    used = list(dict.fromkeys(v.unit for v in model.table if v.type == "Real" and v.unit))
    units = ET.SubElement(root, "UnitDefinitions")
    for unit in used:
        node = ET.SubElement(units, "Unit", {"name": unit})
        exponents = interface.UNITS[unit]
        if exponents:
            ET.SubElement(node, "BaseUnit", {k: str(e) for k, e in exponents.items()})


def _log_categories(root: ET.Element, prefix: str) -> None:
    cats = ET.SubElement(root, "LogCategories")
    for cat, text in (("logStatusWarning", "Warning"), ("logStatusDiscard", "Discard"),
                      ("logStatusError", "Error"), ("logStatusFatal", "Fatal")):
        ET.SubElement(cats, "Category", {"name": cat,
                                         "description": f"Log messages with {prefix}{text} "
                                                        "status."})
    ET.SubElement(cats, "Category", {"name": "logAll", "description": "Log all messages."})


def _experiment(root: ET.Element, name: str, model: interface.Model, fixed) -> None:
    stop, step = model.experiment
    if name == SETTINGS_MODEL:
        step = float(fixed["Ts"])
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(float(stop)),
                                              "stepSize": repr(float(step))})


def _flag(value: bool) -> str:
    return "true" if value else "false"


def _structure(model: interface.Model) -> dict[str, list]:
    """Value references of the outputs, derivatives, initial unknowns and indicators, and
    each unknown's dependencies (value references of the knowns it depends on)."""
    table = model.table
    index = _checked_index(model)
    deps = {index[k]: sorted(index[d] for d in ds) for k, ds in model.feedthrough.items()}
    initial = [vr for vr, v in enumerate(table) if v.initial == "calculated" and not v.indicator]
    return {"outputs": [vr for vr, v in enumerate(table) if v.causality == "output"],
            "derivatives": [vr for vr, v in enumerate(table) if v.derivative_of],
            "initial": initial, "indicators": [index[n] for n in _indicators(model)],
            "deps": deps}


def _checked_index(model: interface.Model) -> dict[str, int]:
    """Name -> value reference, after checking that the dependencies name variables."""
    index = {v.name: vr for vr, v in enumerate(model.table)}
    bad = [f"{k} -> {d}" for k, deps in model.feedthrough.items() for d in (k, *deps)
           if d not in index]
    if bad:
        raise NativeBuildError(f"the dependencies of the interface name unknown variables: "
                               f"{', '.join(bad)}")
    return index


# ---------------------------------------------------------------------------- FMI 2.0
def _fmi2_interfaces(root: ET.Element, name: str, model: interface.Model,
                     compiled: Sequence[str]) -> None:
    caps = model.capabilities()
    common = {"modelIdentifier": name, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess":
                  _flag(caps["canBeInstantiatedOnlyOncePerProcess"]),
              "canNotUseMemoryManagementFunctions": "true",
              "canGetAndSetFMUstate": _flag(caps["canGetAndSetFMUstate"]),
              "canSerializeFMUstate": _flag(caps["canSerializeFMUstate"]),
              "providesDirectionalDerivative": "false"}
    elements = []
    if "me" in model.c.interfaces:
        elements.append(ET.SubElement(root, "ModelExchange", {
            **common, "completedIntegratorStepNotNeeded": "true"}))
    if "cs" in model.c.interfaces:
        elements.append(ET.SubElement(root, "CoSimulation", {
            **common, "canHandleVariableCommunicationStepSize":
                _flag(caps["canHandleVariableCommunicationStepSize"]),
            "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
            "canRunAsynchronuously": "false"}))
    for element in elements:
        files = ET.SubElement(element, "SourceFiles")
        for src in compiled:
            ET.SubElement(files, "File", {"name": src})


def _variable_attrs(vr: int, v) -> dict[str, str]:
    """The attributes a variable has in both FMI versions' modelDescription."""
    attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
             "causality": v.causality, "variability": v.variability}
    if v.initial is not None:
        attrs["initial"] = v.initial
    return attrs


def _fmi2_variables(root: ET.Element, model: interface.Model, fixed) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: vr for vr, v in enumerate(model.table)}
    for vr, v in enumerate(model.table):
        attrs = _variable_attrs(vr, v)
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        type_attrs = {}
        start = _start(v, fixed)
        if start is not None:
            type_attrs["start"] = _fmt_start(v, start)
        if v.type == "Real" and v.unit:
            type_attrs["unit"] = v.unit
        if v.derivative_of:
            type_attrs["derivative"] = str(index[v.derivative_of] + 1)
        ET.SubElement(sv, v.type, type_attrs)


def _fmi2_unknowns(parent: ET.Element, tag: str, vrs: Sequence[int], deps) -> None:
    if not vrs:
        return
    node = ET.SubElement(parent, tag)
    for vr in vrs:
        attrs = {"index": str(vr + 1)}
        if deps is not None:
            attrs["dependencies"] = " ".join(str(d + 1) for d in deps.get(vr, ()))
        ET.SubElement(node, "Unknown", attrs)


def fmi2_model_description(name: str, model: interface.Model, guid: str,
                           fixed: Mapping[str, float | int], compiled: Sequence[str]) -> bytes:
    """The FMI 2.0 ``modelDescription.xml`` of ``name``.

    ``ModelStructure``: every output and state derivative with its ``dependencies``
    (indices of the inputs and states it depends on at the same instant, none for the
    others); the initial unknowns (calculated states and derivatives) without the
    attribute, which means they depend on every known (they are computed from the
    parameters and start values at initialisation).
    """
    root = _header("2.0", name, model, guid)
    root.set("numberOfEventIndicators", str(len(_indicators(model))))
    _fmi2_interfaces(root, name, model, compiled)
    return _after_interfaces(root, "2.0", name, model, fixed)


# ---------------------------------------------------------------------------- FMI 3.0
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def _fmi3_interfaces(root: ET.Element, name: str, model: interface.Model, fixed) -> None:
    caps = model.capabilities()
    common = {"modelIdentifier": name, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess":
                  _flag(caps["canBeInstantiatedOnlyOncePerProcess"]),
              "canGetAndSetFMUState": _flag(caps["canGetAndSetFMUstate"]),
              "canSerializeFMUState": _flag(caps["canSerializeFMUstate"]),
              "providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false",
              "providesPerElementDependencies": "false"}
    if "me" in model.c.interfaces:
        ET.SubElement(root, "ModelExchange", {**common, "needsCompletedIntegratorStep": "false",
                                              "providesEvaluateDiscreteStates": "false"})
    if "cs" in model.c.interfaces:
        cs = {**common, "canHandleVariableCommunicationStepSize":
                  _flag(caps["canHandleVariableCommunicationStepSize"]),
              "maxOutputDerivativeOrder": "0", "providesIntermediateUpdate": "false",
              "mightReturnEarlyFromDoStep": "false",
              "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
              "providesEvaluateDiscreteStates": "false"}
        if name == SETTINGS_MODEL:
            cs["fixedInternalStepSize"] = repr(float(fixed["Ts"]))
        ET.SubElement(root, "CoSimulation", cs)


def _fmi3_variables(root: ET.Element, model: interface.Model, fixed) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: vr for vr, v in enumerate(model.table)}
    for vr, v in enumerate(model.table):
        attrs = _variable_attrs(vr, v)
        start = _start(v, fixed)
        if v.type == "Real" and v.unit:
            attrs["unit"] = v.unit
        if v.derivative_of:
            attrs["derivative"] = str(index[v.derivative_of])
        if v.type == "String":
            node = ET.SubElement(mv, "String", attrs)
            ET.SubElement(node, "Start", {"value": str(start)})
            continue
        if start is not None:
            attrs["start"] = _fmt_start(v, start)
        ET.SubElement(mv, _FMI3_TYPE[v.type], attrs)
    # FMI 3.0 requires the independent variable; its value reference follows the rows
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(model.table)),
                                  "description": "Simulation time [s]",
                                  "causality": "independent", "variability": "continuous",
                                  "unit": "s"})


def _fmi3_unknowns(parent: ET.Element, tag: str, vrs: Sequence[int], deps) -> None:
    for vr in vrs:
        attrs = {"valueReference": str(vr)}
        if deps is not None:
            attrs["dependencies"] = " ".join(str(d) for d in deps.get(vr, ()))
        ET.SubElement(parent, tag, attrs)


def fmi3_model_description(name: str, model: interface.Model, token: str,
                           fixed: Mapping[str, float | int]) -> bytes:
    """The FMI 3.0 ``modelDescription.xml`` of ``name`` (``ModelStructure`` as for
    :func:`fmi2_model_description`, by value reference; the event indicators listed)."""
    root = _header("3.0", name, model, token)
    _fmi3_interfaces(root, name, model, fixed)
    return _after_interfaces(root, "3.0", name, model, fixed)


# ---------------------------------------------------------------------------- XML: both
#: Per FMI version: its variables' writer, its unknowns' writer and the elements of its
#: ``ModelStructure`` in order (tag, which unknowns, whether with their dependencies).
_FMI_XML = {
    "2.0": (_fmi2_variables, _fmi2_unknowns,
            (("Outputs", "outputs", True), ("Derivatives", "derivatives", True),
             ("InitialUnknowns", "initial", False))),
    "3.0": (_fmi3_variables, _fmi3_unknowns,
            (("Output", "outputs", True), ("ContinuousStateDerivative", "derivatives", True),
             ("InitialUnknown", "initial", False), ("EventIndicator", "indicators", False))),
}


def _after_interfaces(root: ET.Element, version: str, name: str, model: interface.Model,
                      fixed: Mapping[str, float | int]) -> bytes:
    """What follows the interface elements in both versions, in the order of their
    schemas: units, log categories, default experiment, variables, ``ModelStructure``."""
    variables, unknowns, elements = _FMI_XML[version]
    _units(root, model)
    _log_categories(root, "fmi2" if version == "2.0" else "fmi3")
    _experiment(root, name, model, fixed)
    variables(root, model, fixed)
    structure = _structure(model)
    ms = ET.SubElement(root, "ModelStructure")
    for tag, key, with_dependencies in elements:
        unknowns(ms, tag, structure[key], structure["deps"] if with_dependencies else None)
    return _done(root)


def _done(root: ET.Element) -> bytes:
    ET.indent(root, space="\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def build_description(name: str, compiled: Sequence[str]) -> bytes:
    """``sources/buildDescription.xml`` (FMI 3.0 section 2.5; shipped in FMI 2.0 FMUs too,
    where the CMake recipe reads it)."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    conf = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": name})
    files = ET.SubElement(conf, "SourceFileSet", {"language": "C99"})
    for src in compiled:
        ET.SubElement(files, "SourceFile", {"name": src})
    return _done(root)


# ---------------------------------------------------------------------------- build
def _digest(parts: Iterable[bytes]) -> str:
    h = hashlib.sha256(_STAMP_FORMAT)
    for part in parts:
        h.update(hashlib.sha256(part).digest())
    return h.hexdigest()


def _cmake_recipe() -> bytes:
    path = Path(__file__).resolve().parent / "c" / "CMakeLists.txt"
    if not path.is_file():
        raise NativeBuildError(f"the CMake recipe {path} is missing; reinstall sea-fmu")
    return path.read_bytes()


def _sources(name: str, model: interface.Model, version: str,
             fixed: Mapping[str, float | int]) -> tuple[dict[str, bytes], list[str]]:
    """``sources/`` (without model_config.h) and the C files to compile."""
    c = model.c
    files = {rel: source_file(rel).read_bytes() for rel in (*CORE_FILES, *FMI_FILES[version])}
    for rel in (*c.headers, *c.sources):
        files[rel] = source_file(rel, c.source_dir).read_bytes()
    files["model_variables.c"] = variables_c(name, model, fixed).encode()
    compiled = [*CORE_SOURCES, ADAPTER[version], "model_variables.c", *c.sources]
    files["buildDescription.xml"] = build_description(name, compiled)
    files["CMakeLists.txt"] = _cmake_recipe()
    return files, compiled


def _compile(name: str, src_dir: Path, compiled: Sequence[str], lib: Path,
             extra_cflags: Sequence[str]) -> None:
    cmd = compile_command(src_dir, compiled, lib, extra_cflags)
    try:
        proc = run_process(cmd, timeout=300)
    except (OSError, subprocess.SubprocessError) as exc:
        raise NativeBuildError(f"cannot run the C compiler for {name}: {exc}") from None
    if proc.returncode != 0:
        raise NativeBuildError(f"compiling {name} failed ({shlex.join(cmd)}):\n"
                               f"{proc.stderr.strip()}")


def _cross(name: str, src_dir: Path, compiled: Sequence[str], version: str) -> dict:
    """Other platforms' binaries from the same sources (win64 with a MinGW-w64 compiler);
    FMI 3.0 names the folder by platform tuple."""
    members = {}
    for member, data in crossbuild.cross_binaries(name, src_dir, compiled).items():
        if version == "3.0":
            folder = member.split("/")[1]
            member = member.replace(f"binaries/{folder}/",
                                    f"binaries/{FMI3_PLATFORM.get(folder, folder)}/")
        members[member] = data
    return members


def build_fmu(name: str, version: str, target: Path, settings: Mapping[str, float | int],
              *, force: bool = False, extra_cflags: Sequence[str] = (),
              starts: Mapping[str, float | int | bool] | None = None,
              replace: Mapping[str, bytes] | None = None) -> Path:
    """Build the native FMU ``name`` for FMI ``version`` as ``target``, unless up to date.

    Parameters
    ----------
    name : str
        A native model (:func:`sea_fmu.core.interface.native_models`).
    version : str
        ``"2.0"`` or ``"3.0"``.
    target : pathlib.Path
        The ``.fmu`` file; the stamp is written beside it (``.stamp``).
    settings : mapping
        Resolved design defaults (:func:`resolve_settings`), used by the SeaController.
    force : bool
        Rebuild even if the stamp says the FMU is up to date.
    extra_cflags : sequence of str
        Compiler flags after :data:`CFLAGS` (part of the stamp).
    starts : mapping, optional
        Start values compiled in instead of the table's (``name -> value``; the model
        description declares the same): a copy of the model that starts from a
        scenario's values whoever hosts it (:mod:`sea_fmu.cosim.ssp`). Names must be
        rows of the table; values are checked by the model when it initialises.
    replace : mapping, optional
        Files of the model (``name -> bytes``; its headers and C files only) shipped and
        compiled instead of its own: the signal a SignalSource copy carries
        (:mod:`sea_fmu.fmu.signal_program`).

    Raises
    ------
    NativeBuildError
        Unknown model or version, no C compiler, compilation failed.
    """
    if version not in FMI_VERSIONS:
        raise NativeBuildError(f"unknown FMI version {version!r}; known: '2.0', '3.0'")
    model = native_model(name)
    fixed = dict(settings) if name == SETTINGS_MODEL else {}
    unknown = sorted(set(starts or {}) - {v.name for v in model.table})
    if unknown:
        raise NativeBuildError(f"{name} has no variable {', '.join(unknown)}")
    fixed.update(starts or {})
    files, compiled = _sources(name, model, version, fixed)
    alien = sorted(set(replace or {}) - {*model.c.headers, *model.c.sources})
    if alien:
        raise NativeBuildError(f"{name} has no C file {', '.join(alien)} to replace")
    files.update(replace or {})
    documentation = docs.documentation(name, version, model.c.interfaces, "native",
                                       model=model, starts=fixed)
    # the GUID is a digest of the content, so identical builds get identical GUIDs
    content = _digest([name.encode(), version.encode(), sea_fmu.__version__.encode(),
                       *(k.encode() + b"\0" + v for k, v in sorted(files.items())),
                       *(k.encode() + b"\0" + v for k, v in sorted(documentation.items()))])
    guid = "{" + str(uuid.UUID(content[:32])) + "}"
    stamp = _digest([content.encode(), compiler_id().encode(), crossbuild.identity().encode(),
                     " ".join((*CFLAGS, *extra_cflags, *LIBS)).encode()])
    target = Path(target)
    stamp_file = target.with_suffix(".stamp")
    if not force and target.is_file() and read_stamp(stamp_file) == stamp:
        return target
    files["model_config.h"] = model_config_h(name, model, guid).encode()
    if version == "2.0":
        description = fmi2_model_description(name, model, guid, fixed, compiled)
    else:
        description = fmi3_model_description(name, model, guid, fixed)
    folder, suffix = _binaries_folder(version)
    with tempfile.TemporaryDirectory(prefix="sea-fmu-native-") as tmp:
        src_dir = Path(tmp) / "sources"
        src_dir.mkdir()
        for rel, data in files.items():
            (src_dir / rel).write_bytes(data)
        lib = Path(tmp) / f"{name}{suffix}"
        _compile(name, src_dir, compiled, lib, extra_cflags)
        members = {f"sources/{rel}": data for rel, data in files.items()}
        members["modelDescription.xml"] = description
        members.update(documentation)
        members[f"binaries/{folder}/{name}{suffix}"] = lib.read_bytes()
        members.update(_cross(name, src_dir, compiled, version))
        write_atomic(target, members=members)
    write_atomic(stamp_file, stamp.encode())
    return target


def chosen_models(names: Iterable[str] | None, known: Sequence[str]) -> list[str]:
    """``names`` in their order without repeats (None: every one of ``known``).

    Raises
    ------
    NativeBuildError
        Naming every name that is not in ``known``, and the known ones.
    """
    wanted = list(known) if names is None else list(dict.fromkeys(names))
    unknown = [n for n in wanted if n not in known]
    if unknown:
        raise NativeBuildError(f"unknown FMU {', '.join(map(repr, unknown))}; "
                               f"known: {', '.join(known)}")
    return wanted


def make_folder(out: Path) -> Path:
    """Create ``out`` (and its parents), or raise :class:`NativeBuildError`."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NativeBuildError(f"cannot create the FMU folder {out}: "
                               f"{exc.strerror or exc}") from None
    return out


def native_cache_dir(settings: Mapping[str, object] | None = None) -> Path:
    """Default folder of the native FMUs built with ``settings``.

    ``<cache root>/<version>/native`` for the default settings, else its
    subfolder ``custom-<12 hex digits of the settings' hash>``.
    """
    base = default_cache_dir().parent / "native"
    values = resolve_settings(settings)
    if values == _defaults():
        return base
    key = repr(sorted((k, float(v)) for k, v in values.items())).encode()
    return base / f"custom-{hashlib.sha256(key).hexdigest()[:12]}"
