"""FMI 3.0 co-simulation FMUs and the SeaPlant as Model Exchange (FMI 2.0 and 3.0).

Beside the FMI 2.0 co-simulation FMUs of :mod:`sea_fmu.fmu.native` (unchanged),
this module builds, from the same interface table
(:data:`sea_fmu.core.interface.MODELS`) and the same C model and glue files
(``sea_fmu/fmu/c``):

* **FMI 3.0 co-simulation** ``SeaPlant``, ``SeaController`` and ``HumanArm``
  (:func:`build_fmi3_fmus`): the glue's hooks of ``fmi2_cs.h`` wrapped by the
  FMI 3.0 plumbing of ``sea_fmu/fmu/c/fmi3`` (``fmi3_common.c``,
  ``fmi3_cs.c``) instead of ``fmi2_cs.c``. Same names and value references;
  ``Real`` becomes ``Float64``, ``Integer`` ``Int32``, ``Boolean`` ``Boolean``;
  ``variableNamingConvention="structured"``. The controller's sample period is
  ``fixedInternalStepSize`` (the default ``Ts``), not a periodic clock: a clock
  needs event mode or scheduled execution and changes what a host must call,
  while ``fixedInternalStepSize`` with ``doStep(t, m Ts)`` keeps the FMI 2.0
  semantics identical, so the two versions give the same trajectories bit for
  bit. No event mode, no early return (``mightReturnEarlyFromDoStep`` and
  ``canReturnEarlyAfterIntermediateUpdate`` false), no intermediate update.
* **SeaPlantME**, the plant as **Model Exchange**, FMI 2.0 and FMI 3.0
  (:func:`build_me_fmus`): SeaPlant's variables (same value references) and,
  appended, the sensor's sample period, the five continuous states
  ``x.phi_A, x.omega_A, x.z, x.phi_L, x.omega_L`` with their derivatives
  ``der(x.*)``, and the four event indicators ``spring1.extension``,
  ``spring1.over_travel``, ``spring2.extension``, ``spring2.over_travel``. The
  equations are in ``c/model/sea_plant_me.c``.

Output folders: ``<native cache>/fmi3`` and ``<native cache>/me`` (see
:func:`sea_fmu.fmu.native.native_cache_dir`), FMI 2.0 ME FMUs as
``SeaPlantME.fmu`` in ``me/fmi2``, FMI 3.0 in ``me/fmi3``. An FMU is rebuilt only
when the digest of its inputs changes.
"""

from __future__ import annotations

import hashlib
import shlex
import subprocess
import tempfile
import uuid
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

import sea_fmu
from sea_fmu.core import interface
from sea_fmu.core.controller import STEP_RULE
from sea_fmu.fmu import crossbuild, native
from sea_fmu.fmu.build import read_stamp, write_atomic
from sea_fmu.fmu.native import (
    NativeBuildError,
    compile_command,
    native_cache_dir,
    platform_folder,
    resolve_settings,
    source_file,
)

__all__ = ["FMI3_MODELS", "ME_MODEL", "ME_EXTRA", "FMI3_PLATFORM", "build_fmi3_fmus",
           "build_me_fmus", "me_variables", "fmi3_platform_folder"]

#: The co-simulation models built as FMI 3.0 (those of :data:`native.NATIVE_MODELS`).
FMI3_MODELS = tuple(native.NATIVE_MODELS)
#: modelIdentifier of the plant as Model Exchange.
ME_MODEL = "SeaPlantME"
#: FMI 3.0 platform tuple by FMI 2.0 platform folder.
FMI3_PLATFORM = {"linux64": "x86_64-linux", "darwin64": "x86_64-darwin",
                 "win64": "x86_64-windows", "linux32": "x86-linux", "win32": "x86-windows"}
#: Hand-written sources shipped in every FMI 3.0 FMU: the core, the FMI 3.0 adapter and
#: headers (no FMI 2.0 header).
FMI3_COMMON = (*native.CORE_FILES, "fmi3Functions.c", "fmi3Functions.h", "fmi3FunctionTypes.h",
               "fmi3PlatformTypes.h", "LICENSE-fmi3-headers.txt")
_FMI3_COMPILED = (*native.CORE_SOURCES, "fmi3Functions.c")
#: Sample period of the ME plant's sensor by default [s]: the scenarios' step.
SENSOR_PERIOD = 1e-3
_STAMP = b"sea-fmu-native3/1"
#: Units the ME rows add to :data:`interface.UNITS`.
_EXTRA_UNITS = {"rad/s2": {"rad": 1, "s": -2}}


@dataclass(frozen=True)
class _Row:
    """A variable of the ME plant that SeaPlant's table does not have."""

    name: str
    causality: str
    variability: str
    start: float | None
    unit: str
    description: str
    derivative_of: str | None = None

    @property
    def type(self) -> str:
        return "Real"

    @property
    def initial(self) -> str | None:
        if self.causality == "parameter":
            return None
        return "calculated"


_STATES = (("phi_A", "rad", "rad/s", "winch angle"),
           ("omega_A", "rad/s", "rad/s2", "winch speed"),
           ("z", "rad", "rad/s", "servo PI integrator (integral of omega_cmd - omega_A)"),
           ("phi_L", "rad", "rad/s", "handle angle (load_mode 2; held in the other modes)"),
           ("omega_L", "rad/s", "rad/s2", "handle speed (load_mode 2; 0 in the other modes)"))

#: Rows appended to SeaPlant's table in the ME plant (value references follow SeaPlant's).
ME_EXTRA: tuple[_Row, ...] = (
    _Row("sensor_period", "parameter", "fixed", SENSOR_PERIOD, "s",
         "Sample period of the torque sensor tau_L_meas (and of omega_L in load_mode 1): "
         "time events at t0 + k sensor_period [s]"),
    *(_Row(f"x.{n}", "local", "continuous", None, u, f"Continuous state: {d} [{u}]")
      for n, u, _, d in _STATES),
    *(_Row(f"der(x.{n})", "local", "continuous", None, du,
           f"Derivative of the continuous state x.{n} [{du}]", derivative_of=f"x.{n}")
      for n, _, du, _ in _STATES),
    _Row("spring1.extension", "local", "continuous", None, "m",
         "Event indicator: extension of spring 1, spring_pretension + r (phi_A - phi_L); "
         "its cable is slack below 0 [m]"),
    _Row("spring1.over_travel", "local", "continuous", None, "m",
         "Event indicator: extension of spring 1 minus its travel; at its end stop above "
         "0 [m]"),
    _Row("spring2.extension", "local", "continuous", None, "m",
         "Event indicator: extension of spring 2, spring_pretension - r (phi_A - phi_L); "
         "its cable is slack below 0 [m]"),
    _Row("spring2.over_travel", "local", "continuous", None, "m",
         "Event indicator: extension of spring 2 minus its travel; at its end stop above "
         "0 [m]"),
)
_INDICATORS = ("spring1.extension", "spring1.over_travel", "spring2.extension",
               "spring2.over_travel")


def me_variables() -> list:
    """The ME plant's variables: SeaPlant's table, then :data:`ME_EXTRA` (value ref = row)."""
    return [*interface.variables("SeaPlant"), *ME_EXTRA]


def fmi3_platform_folder() -> tuple[str, str]:
    """FMI 3.0 ``binaries/`` folder (platform tuple) and library suffix of this machine."""
    folder, suffix = platform_folder()
    if folder not in FMI3_PLATFORM:
        raise NativeBuildError(f"no FMI 3.0 platform tuple for {folder!r}")
    return FMI3_PLATFORM[folder], suffix


# ---------------------------------------------------------------------------- XML helpers
def _fmt(v, start) -> str:
    if v.type == "Boolean":
        return "true" if start else "false"
    if v.type == "Integer":
        return str(int(start))
    if v.type == "Real":
        return f"{float(start):.16g}"
    return str(start)


def _units(element: ET.Element, names: Iterable[str]) -> None:
    table = {**interface.UNITS, **_EXTRA_UNITS}
    units = ET.SubElement(element, "UnitDefinitions")
    for unit in sorted(set(names)):
        node = ET.SubElement(units, "Unit", {"name": unit})
        if table[unit]:
            ET.SubElement(node, "BaseUnit", {k: str(e) for k, e in table[unit].items()})


def _log_categories(element: ET.Element, version: str) -> None:
    cats = ET.SubElement(element, "LogCategories")
    for cat, text in (("logStatusWarning", "Warning"), ("logStatusDiscard", "Discard"),
                      ("logStatusError", "Error"), ("logStatusFatal", "Fatal")):
        ET.SubElement(cats, "Category", {"name": cat,
                                         "description": f"Log messages with {version}{text} "
                                                        "status."})
    ET.SubElement(cats, "Category", {"name": "logAll", "description": "Log all messages."})


def _start_of(v, fixed: Mapping[str, float | int]):
    return fixed.get(v.name, v.start)


_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def _fmi3_variables(root: ET.Element, rows, fixed) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: vr for vr, v in enumerate(rows)}
    for vr, v in enumerate(rows):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        start = _start_of(v, fixed)
        if v.type == "Real" and v.unit:
            attrs["unit"] = v.unit
        if getattr(v, "derivative_of", None):
            attrs["derivative"] = str(index[v.derivative_of])
        if v.type == "String":
            node = ET.SubElement(mv, "String", attrs)
            ET.SubElement(node, "Start", {"value": str(start)})
        else:
            if start is not None:
                attrs["start"] = _fmt(v, start)
            ET.SubElement(mv, _FMI3_TYPE[v.type], attrs)
    # FMI 3.0 requires the independent variable; its value reference follows the rows
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(rows)),
                                  "description": "Simulation time [s]",
                                  "causality": "independent", "variability": "continuous",
                                  "unit": "s"})


def _header(version: str, name: str, token: str, description: str, naming=True) -> ET.Element:
    attrs = {"fmiVersion": version, "modelName": name,
             ("guid" if version == "2.0" else "instantiationToken"): token,
             "description": description, "author": "sea-fmu developers", "license": "MIT",
             "version": sea_fmu.__version__,
             "generationTool": f"sea-fmu {sea_fmu.__version__} (sea_fmu.fmu.native3)"}
    if naming:
        attrs["variableNamingConvention"] = "structured"
    return ET.Element("fmiModelDescription", attrs)


def _done(root: ET.Element) -> bytes:
    ET.indent(root, space="\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _build_description(identifier: str, compiled: list[str]) -> bytes:
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    conf = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": identifier})
    files = ET.SubElement(conf, "SourceFileSet", {"language": "C99"})
    for src in compiled:
        ET.SubElement(files, "SourceFile", {"name": src})
    return _done(root)


def _cs3_description(name: str, token: str, fixed: Mapping[str, float | int]) -> bytes:
    model = interface.MODELS[name]
    stop, step = model.experiment
    caps = model.capabilities()
    extra = ""
    if name == "SeaController":
        step = float(fixed["Ts"])
        extra = f". {STEP_RULE}"
    root = _header("3.0", name, token, f"{model.description}. Native C implementation, FMI "
                   f"3.0 co-simulation, no Python needed{extra}")
    cs = {"modelIdentifier": name, "needsExecutionTool": "false",
          "canBeInstantiatedOnlyOncePerProcess":
              str(caps["canBeInstantiatedOnlyOncePerProcess"]).lower(),
          "canGetAndSetFMUState": str(caps["canGetAndSetFMUstate"]).lower(),
          "canSerializeFMUState": str(caps["canSerializeFMUstate"]).lower(),
          "providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false",
          "providesPerElementDependencies": "false",
          "canHandleVariableCommunicationStepSize":
              str(caps["canHandleVariableCommunicationStepSize"]).lower(),
          "maxOutputDerivativeOrder": "0", "providesIntermediateUpdate": "false",
          "mightReturnEarlyFromDoStep": "false",
          "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
          "providesEvaluateDiscreteStates": "false"}
    if name == "SeaController":
        cs["fixedInternalStepSize"] = repr(float(fixed["Ts"]))
    ET.SubElement(root, "CoSimulation", cs)
    _units(root, interface.units_used(name))
    _log_categories(root, "fmi3")
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(float(stop)),
                                              "stepSize": repr(float(step))})
    rows = interface.variables(name)
    _fmi3_variables(root, rows, fixed)
    ms = ET.SubElement(root, "ModelStructure")
    for vr, v in enumerate(rows):
        if v.causality == "output":
            ET.SubElement(ms, "Output", {"valueReference": str(vr)})
    return _done(root)


def _me_description(version: str, token: str) -> bytes:
    model = interface.MODELS["SeaPlant"]
    stop, step = model.experiment
    rows = me_variables()
    index = {v.name: vr for vr, v in enumerate(rows)}
    desc = (f"{model.description}. Native C implementation as FMI {version} model exchange: "
            "the host integrates the continuous states; cable slack and end stops are state "
            "events, the sensor samples are time events")
    root = _header(version, ME_MODEL, token, desc)
    if version == "2.0":
        root.set("numberOfEventIndicators", str(len(_INDICATORS)))
        me = ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": ME_MODEL, "needsExecutionTool": "false",
            "completedIntegratorStepNotNeeded": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
        files = ET.SubElement(me, "SourceFiles")
        for src in _me_compiled("2.0"):
            ET.SubElement(files, "File", {"name": src})
    else:
        ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": ME_MODEL, "needsExecutionTool": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
            "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
            "needsCompletedIntegratorStep": "false",
            "providesEvaluateDiscreteStates": "false"})
    _units(root, [v.unit for v in rows if v.type == "Real" and v.unit])
    _log_categories(root, "fmi2" if version == "2.0" else "fmi3")
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(float(stop)),
                                              "stepSize": repr(float(step))})
    states = [index[f"x.{n}"] for n, *_ in _STATES]
    derivs = [index[f"der(x.{n})"] for n, *_ in _STATES]
    outputs = [vr for vr, v in enumerate(rows) if v.causality == "output"]
    if version == "2.0":
        _fmi2_variables(root, rows)
        ms = ET.SubElement(root, "ModelStructure")
        outs = ET.SubElement(ms, "Outputs")
        for vr in outputs:
            ET.SubElement(outs, "Unknown", {"index": str(vr + 1)})
        ders = ET.SubElement(ms, "Derivatives")
        for vr in derivs:
            ET.SubElement(ders, "Unknown", {"index": str(vr + 1)})
        init = ET.SubElement(ms, "InitialUnknowns")
        for vr in sorted(states + derivs):
            ET.SubElement(init, "Unknown", {"index": str(vr + 1)})
    else:
        _fmi3_variables(root, rows, {})
        ms = ET.SubElement(root, "ModelStructure")
        for vr in outputs:
            ET.SubElement(ms, "Output", {"valueReference": str(vr)})
        for vr in derivs:
            ET.SubElement(ms, "ContinuousStateDerivative", {"valueReference": str(vr)})
        for vr in sorted(states + derivs):
            ET.SubElement(ms, "InitialUnknown", {"valueReference": str(vr)})
        for name in _INDICATORS:
            ET.SubElement(ms, "EventIndicator", {"valueReference": str(index[name])})
    return _done(root)


def _fmi2_variables(root: ET.Element, rows) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: vr for vr, v in enumerate(rows)}
    for vr, v in enumerate(rows):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        type_attrs = {}
        if v.start is not None:
            type_attrs["start"] = _fmt(v, v.start)
        if v.type == "Real" and v.unit:
            type_attrs["unit"] = v.unit
        if getattr(v, "derivative_of", None):
            type_attrs["derivative"] = str(index[v.derivative_of] + 1)
        ET.SubElement(sv, v.type, type_attrs)


# ---------------------------------------------------------------------------- generated C
_C_TYPE = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Boolean": "TYPE_BOOLEAN",
           "String": "TYPE_STRING"}


def _me_config_h(token: str) -> str:
    header = [v for v in ME_EXTRA if v.derivative_of]
    return native._model_config_h(ME_MODEL, token, header="sea_plant_me.h", struct="SeaPlantME",
                                  table=me_variables(), cosimulation=False,
                                  model_exchange=True, n_states=len(header),
                                  n_indicators=len(_INDICATORS))


def _me_variables_c() -> str:
    lines = ["/* model_variables.c - GENERATED by sea_fmu.fmu.native3 (SeaPlantME): do not "
             "edit. {name, type, causality, variability, start, string start} */",
             '#include "fmu_core.h"', "", "const VariableInfo MODEL_VARIABLES[N_VARIABLES] = {"]
    for vr, v in enumerate(me_variables()):
        start = 0.0 if v.start is None else v.start
        if v.type == "String":
            number, text = "0.0", native._c_string(str(start))
        else:
            number, text = native._c_double(float(start)), "NULL"
        lines.append(f"    /* {vr:2d} */ {{{native._c_string(v.name)}, {_C_TYPE[v.type]}, "
                     f"CAUSALITY_{v.causality.upper()}, VARIABILITY_{v.variability.upper()}, "
                     f"{number}, {text}}},")
    lines += ["};", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- build
def _me_compiled(version: str) -> list[str]:
    adapter = "fmi2Functions.c" if version == "2.0" else "fmi3Functions.c"
    return [*native.CORE_SOURCES, adapter, "model_variables.c", "sea_plant_me.c",
            "sea_plant_me_fmu.c", "sea_plant_model.c"]


def _digest(parts: Iterable[bytes]) -> str:
    h = hashlib.sha256(_STAMP)
    for part in parts:
        h.update(hashlib.sha256(part).digest())
    return h.hexdigest()


def _compile_and_pack(identifier: str, target: Path, stamp: str, files: dict[str, bytes],
                      compiled: list[str], description, binaries: str, suffix: str,
                      fmi3: bool) -> Path:
    stamp_file = target.with_suffix(".stamp")
    try:
        if target.is_file() and read_stamp(stamp_file) == stamp:
            return target
    except OSError:
        pass
    with tempfile.TemporaryDirectory(prefix="sea-fmu-native3-") as tmp:
        src_dir = Path(tmp) / "sources"
        src_dir.mkdir()
        for rel, data in files.items():
            (src_dir / rel).write_bytes(data)
        lib = Path(tmp) / f"{identifier}{suffix}"
        cmd = compile_command(src_dir, compiled, lib)
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.SubprocessError) as exc:
            raise NativeBuildError(f"cannot run the C compiler for {identifier}: {exc}") from None
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling {identifier} failed ({shlex.join(cmd)}):\n"
                                   f"{proc.stderr.strip()}")
        members = {f"sources/{rel}": data for rel, data in files.items()}
        # other platforms' binaries from the same sources (sea_fmu.fmu.crossbuild: win64
        # when a MinGW-w64 compiler is found); FMI 3.0 names the folder by platform tuple
        for name, data in crossbuild.cross_binaries(identifier, src_dir, compiled).items():
            if fmi3:
                folder = name.split("/")[1]
                name = name.replace(f"binaries/{folder}/",
                                    f"binaries/{FMI3_PLATFORM.get(folder, folder)}/")
            members[name] = data
        members["modelDescription.xml"] = description
        members[f"binaries/{binaries}/{identifier}{suffix}"] = lib.read_bytes()
        write_atomic(target, members=members)
    write_atomic(stamp_file, stamp.encode())
    return target


def _token(name: str, version: str, files: Mapping[str, bytes]) -> str:
    content = _digest([name.encode(), version.encode(), sea_fmu.__version__.encode(),
                       *(k.encode() + b"\0" + v for k, v in sorted(files.items()))])
    return "{" + str(uuid.UUID(content[:32])) + "}", content


def _read(names: Iterable[str]) -> dict[str, bytes]:
    return {rel: source_file(rel).read_bytes() for rel in names}


def _build_cs3(name: str, out: Path, fixed: Mapping[str, float | int]) -> Path:
    fixed = fixed if name == "SeaController" else {}
    header, _, model_sources = native.NATIVE_MODELS[name]
    files = _read((header, *native.MODEL_HEADERS.get(name, ()), *model_sources))
    files.update(_read(FMI3_COMMON))
    files["model_variables.c"] = native._variables_c(name, fixed).encode()
    compiled = [*_FMI3_COMPILED, "model_variables.c", *model_sources]
    token, content = _token(name, "3.0", files)
    files["model_config.h"] = native._model_config_h(name, token).encode()
    files["buildDescription.xml"] = _build_description(name, compiled)
    stamp = _digest([content.encode(), native._compiler_identity().encode(),
                     crossbuild.identity().encode(),
                     " ".join((*native.CFLAGS, *native.LIBS)).encode()])
    binaries, suffix = fmi3_platform_folder()
    return _compile_and_pack(name, out / f"{name}.fmu", stamp, files, compiled,
                             _cs3_description(name, token, fixed), binaries, suffix, True)


def _build_me(version: str, out: Path) -> Path:
    model = ["sea_plant_model.h", "sea_plant_model.c", "sea_plant_me.h", "sea_plant_me.c",
             "sea_plant_me_fmu.c"]
    plumbing = FMI3_COMMON if version == "3.0" else native.COMMON_SOURCES
    files = _read((*model, *plumbing))
    files["model_variables.c"] = _me_variables_c().encode()
    compiled = _me_compiled(version)
    token, content = _token(ME_MODEL, version, files)
    files["model_config.h"] = _me_config_h(token).encode()
    if version == "3.0":
        files["buildDescription.xml"] = _build_description(ME_MODEL, compiled)
        binaries, suffix = fmi3_platform_folder()
    else:
        binaries, suffix = platform_folder()
    stamp = _digest([content.encode(), native._compiler_identity().encode(),
                     crossbuild.identity().encode(),
                     " ".join((*native.CFLAGS, *native.LIBS)).encode()])
    folder = out / ("fmi2" if version == "2.0" else "fmi3")
    folder.mkdir(parents=True, exist_ok=True)
    return _compile_and_pack(ME_MODEL, folder / f"{ME_MODEL}.fmu", stamp, files, compiled,
                             _me_description(version, token), binaries, suffix,
                             version == "3.0")


def _folder(out_dir, default: Path) -> Path:
    out = Path(out_dir).expanduser() if out_dir is not None else default
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NativeBuildError(f"cannot create the FMU folder {out}: "
                               f"{exc.strerror or exc}") from None
    return out


def build_fmi3_fmus(out_dir: Path | str | None = None,
                    names: Iterable[str] | None = FMI3_MODELS,
                    settings: Mapping[str, object] | None = None) -> dict[str, Path]:
    """Build the FMI 3.0 co-simulation FMUs, reusing those that are up to date.

    Parameters
    ----------
    out_dir : path, optional
        Folder of the FMUs; default ``native_cache_dir(settings) / "fmi3"``.
    names : iterable of str, optional
        Models to build (default, or None: all of :data:`FMI3_MODELS`).
    settings : mapping, optional
        Default SeaController design parameters, as for
        :func:`sea_fmu.fmu.native.build_native_fmus`.

    Returns
    -------
    dict of str to pathlib.Path
        Model name -> ``.fmu`` path.

    Raises
    ------
    NativeSettingsError
        If ``settings`` are invalid.
    NativeBuildError
        If a name is unknown, there is no C compiler or compilation fails.
    """
    wanted = list(FMI3_MODELS) if names is None else list(dict.fromkeys(names))
    unknown = [n for n in wanted if n not in FMI3_MODELS]
    if unknown:
        raise NativeBuildError(f"unknown FMU {', '.join(map(repr, unknown))}; "
                               f"known: {', '.join(FMI3_MODELS)}")
    fixed = resolve_settings(settings)
    out = _folder(out_dir, native_cache_dir(settings) / "fmi3")
    with ThreadPoolExecutor(max_workers=len(wanted) or 1) as pool:
        jobs = {name: pool.submit(_build_cs3, name, out, fixed) for name in wanted}
    return {name: job.result() for name, job in jobs.items()}


def build_me_fmus(out_dir: Path | str | None = None,
                  versions: Iterable[str] = ("2.0", "3.0")) -> dict[str, Path]:
    """Build the plant as Model Exchange (``SeaPlantME``) for the FMI ``versions``.

    Parameters
    ----------
    out_dir : path, optional
        Folder; the FMUs go to ``<out_dir>/fmi2/SeaPlantME.fmu`` and
        ``<out_dir>/fmi3/SeaPlantME.fmu``; default ``native_cache_dir() / "me"``.
    versions : iterable of str
        ``"2.0"`` and/or ``"3.0"``.

    Returns
    -------
    dict of str to pathlib.Path
        FMI version -> ``.fmu`` path.

    Raises
    ------
    NativeBuildError
        If a version is unknown, there is no C compiler or compilation fails.
    """
    wanted = list(dict.fromkeys(versions))
    bad = [v for v in wanted if v not in ("2.0", "3.0")]
    if bad:
        raise NativeBuildError(f"unknown FMI version {', '.join(map(repr, bad))}; "
                               "known: '2.0', '3.0'")
    out = _folder(out_dir, native_cache_dir(None) / "me")
    with ThreadPoolExecutor(max_workers=len(wanted) or 1) as pool:
        jobs = {v: pool.submit(_build_me, v, out) for v in wanted}
    return {v: job.result() for v, job in jobs.items()}
