"""Export a scenario as an SSP 1.0 archive (System Structure and Parameterization).

:func:`export_ssp` writes ``system.ssp``, a zip holding

* ``SystemStructure.ssd``: one ``Component`` per instance, its connectors with
  their types and units, and the scenario's parameter values of the chosen
  variant as an inline ``ParameterBinding``; one ``Connection`` per scenario
  connection with its ``ssc:LinearTransformation`` (``factor``, ``offset``)
  when that is not the identity; the ``DefaultExperiment`` (start and stop
  time). The step size and the scenario's coupling are written as an
  annotation (``org.sea-fmu.experiment``): SSP 1.0 has no place for them.
* ``resources/<component>.fmu``: one FMU per component that carries the component's
  parameter values itself, so an importer that ignores parameter bindings (fmpy.ssp)
  still runs the scenario's values:

  - a pythonfmu instance: a copy whose ``modelDescription.xml`` declares them as start
    values (:func:`with_start_values`; the pythonfmu FMUs start from their own
    modelDescription's start values);
  - a native instance (``native: true``, SeaPlantME; every built-in instance with
    ``native=True`` or ``fmi="3"``): a **native copy built with them** (:func:`native_copy`,
    ``builder.build_fmu(starts=...)``): the values are the C table's start values *and*
    the model description's. A native FMU starts from its compiled-in table
    (``fmu_core.c`` copies ``MODEL_VARIABLES[].start`` at instantiation and never reads
    its modelDescription), so rewriting only the XML would be honoured by hosts that set
    every start value they read (OMSimulator) and silently not by those that do not
    (fmpy.ssp, fmusim); a build with those defaults is right in every host. Copies are
    cached by content (``<native cache>/ssp``).

  Sources, which SSP lacks, become instances of ``SignalSource``, named
  ``src_<instance>_<input>``: the pythonfmu one (``fmu_src/seafmu_source.py``), or the
  native one (``sea_fmu/fmu/c/model/signal_source_fmu.c``) when the export is native
  (``native``, ``fmi="3"``, or every instance native), so that archive has no Python in it.
  A ``table`` or ``sum`` source is always a native copy with the signal compiled in
  (:mod:`sea_fmu.fmu.signal_program`: the table's points, the sum's terms, each with its
  own seed): the pythonfmu SignalSource has only the scalar kinds.
* OMSimulator's vendor annotation (``org.openmodelica``, :data:`OMS_ANNOTATION`) on the
  system: its CLI reads the system type and master (``oms-ma`` at the scenario's step)
  only from there. Each component says ``implementation="CoSimulation"`` or
  ``"ModelExchange"``; an ME component sits in a subsystem of its own with OMSimulator's
  solver annotation (CVODE at the instance's ``rtol``), the only way OMSimulator runs it.

What the importers do with it is :data:`IMPORTERS` (measured with fmpy 0.3.32,
libcosimpy 0.0.6 and fmu-manipulation-toolbox 2.0, see ``tests/cosim/test_ssp.py``):
all three step every component from ``t`` with the inputs exchanged after the
previous step, i.e. **Jacobi** coupling, so a scenario with ``coupling:
jacobi`` gives the master's result.

With ``fmi="3"`` (``sea-fmu export-ssp --fmi 3``) the native instances are their FMI
3.0 builds (:mod:`sea_fmu.fmu.native3`); an SSP 1.0 archive may mix FMI versions, and
its connector types stay SSP's (``Real``, ``Integer``, ``Boolean``). Which importer
runs FMI 3.0 components is the importer's matter: fmpy 0.3's ``simulate_ssp`` makes an
``FMU2Slave`` of every component that is not FMI 1.0, so it cannot run them.

Not exportable (:class:`SspExportError`): a source on an input that also has a
connection (the master adds the two; an SSP connection cannot). Not carried
over: ``record``, ``metrics``, ``grid`` beyond the chosen variant, ``output_interval`` and the
step size (only in the annotation; give it to the importer).
"""

from __future__ import annotations

import functools
import hashlib
import io
import math
import os
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from sea_fmu.core import interface
from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.sources import CHIRP_METHODS, SOURCE_KINDS, Source, SourceError
from sea_fmu.core.waiting import call_in_threads
from sea_fmu.cosim.fmi import declared_unit
from sea_fmu.cosim.scenario.checks import validate_against_fmus
from sea_fmu.cosim.scenario.fmus import model_info, resolve_fmu, set_values
from sea_fmu.cosim.scenario.load import load_scenario
from sea_fmu.cosim.scenario.schema import (
    ME_FMUS,
    ChirpSpec,
    ConstantSpec,
    NoiseSpec,
    RampSpec,
    Scenario,
    SineSpec,
    StepSpec,
    SumSpec,
    TableSpec,
    split_ref,
)
from sea_fmu.fmu import build, signal_program

__all__ = ["SspExportError", "SOURCE_NAME", "IMPORTERS", "export_ssp", "build_source_fmu",
           "source_parameters", "with_start_values", "importer_notes", "choose_variant",
           "FMI_VERSIONS", "fmi2_components", "python_components", "native_components",
           "native_sources", "native_copy", "OMS_ANNOTATION"]

SOURCE_NAME = "SignalSource"
#: The SignalSource FMU's codes (sea_fmu.core.sources).
_KIND_CODE = {name: code for code, name in enumerate(SOURCE_KINDS)}
_METHOD_CODE = {name: code for code, name in enumerate(CHIRP_METHODS)}

_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
#: The vendor annotation OMSimulator's CLI reads the system type and its master from
#: (SSP 1.0 section 5.5: ``ssc:Annotation`` of any ``type``, content any XML; the
#: namespace and elements are those OMSimulator's own exports write).
OMS_ANNOTATION = "org.openmodelica"
_FMU_TYPE = "application/x-fmu-sharedlibrary"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

#: What each importer run in the tests does with an archive, and how to call it.
IMPORTERS: dict[str, str] = {
    "fmpy.ssp": "simulate_ssp(path, stop_time=T, step_size=h): runs it with the values "
                "carried by the FMU copies (it ignores ParameterBindings and "
                "LinearTransformation) and starts every connection at 0.0, so its first "
                "step sees 0 on the inputs",
    "libcosim": "CosimExecution.from_ssp_file(folder, step_size=h_ns) on the extracted "
                "archive: applies bindings and LinearTransformation; integer-ns time",
    "fmucontainer": "fmucontainer -container system.ssp:h (fmu-manipulation-toolbox) makes one "
                    "container FMU with the values of the FMU copies; it shows the connected "
                    "signals as locals, and the recorded ones as outputs only in an archive "
                    "exported with --system-outputs (which libcosim cannot load); "
                    "LinearTransformation ignored",
}
_ANNOTATION = "org.sea-fmu.experiment"


class SspExportError(SeaFmuError, ValueError):
    """A scenario (or a part of it) cannot be expressed in SSP 1.0."""


# ----------------------------------------------------------------------------- SignalSource


def build_source_fmu(out_dir: Path | str | None = None, force: bool = False) -> Path:
    """``SignalSource.fmu`` (built by :func:`sea_fmu.fmu.build.build_fmus` unless up to date).

    One FMU serves every source: its parameters (``kind``, ``amplitude``, ...;
    see :func:`source_parameters`) describe the signal.
    """
    return build.build_fmus(out_dir, names=[SOURCE_NAME], force=force)[SOURCE_NAME]


def source_parameters(spec: Any, where: str = "source") -> dict[str, int | float]:
    """The SignalSource parameters reproducing a scenario source spec.

    Parameters
    ----------
    spec : ConstantSpec, StepSpec, RampSpec, SineSpec, ChirpSpec, NoiseSpec, TableSpec or SumSpec
        A validated entry of a scenario's ``sources``.
    where : str
        Named in the error message.

    Returns
    -------
    dict
        Parameter name -> value (``kind`` and the arguments of that kind); for a
        ``table`` or ``sum`` only ``kind``: the signal is compiled into the native
        SignalSource (:func:`source_program`).

    Raises
    ------
    SspExportError
        For a spec that is no source kind.
    """
    kind = getattr(spec, "kind", None)
    out: dict[str, int | float] = {"kind": _KIND_CODE.get(kind, -1)}
    if isinstance(spec, ConstantSpec):
        out["value"] = float(spec.value)
    elif isinstance(spec, StepSpec):
        out.update(height=spec.height, offset=spec.offset, start=spec.start)
    elif isinstance(spec, RampSpec):
        out.update(height=spec.height, duration=spec.duration, offset=spec.offset,
                   start=spec.start)
    elif isinstance(spec, SineSpec):
        out.update(amplitude=spec.amplitude, frequency=spec.frequency, phase=spec.phase,
                   offset=spec.offset, start=spec.start)
    elif isinstance(spec, ChirpSpec):
        out.update(amplitude=spec.amplitude, f0=spec.f0, f1=spec.f1, duration=spec.duration,
                   method=_METHOD_CODE[spec.method], phase=spec.phase, offset=spec.offset,
                   start=spec.start)
    elif isinstance(spec, NoiseSpec):
        # Noise(variance=v) keeps std = sqrt(v): the same double as given here.
        std = math.sqrt(spec.variance) if spec.variance is not None else spec.std
        out.update(std=float(std), seed=int(spec.seed), offset=spec.offset)
    elif not isinstance(spec, TableSpec | SumSpec):
        raise SspExportError(f"{where}: a source of kind {kind!r} cannot be exported to SSP "
                             f"(the SignalSource FMU reproduces {', '.join(_KIND_CODE)})")
    return {k: (v if isinstance(v, int) and k in ("kind", "method", "seed") else float(v))
            for k, v in out.items()}


def source_program(spec: Any, base_dir: Path, where: str = "source") -> Source | None:
    """The signal a native SignalSource copy must carry compiled in for ``spec``: the
    :mod:`sea_fmu.core.sources` object of a ``table`` (its points read now) or ``sum``,
    ``None`` for the kinds its parameters describe.

    Raises
    ------
    SspExportError
        If the table cannot be read (names the file and line) or a term is impossible.
    """
    if not isinstance(spec, TableSpec | SumSpec):
        return None
    try:
        return spec.build(base_dir)
    except SourceError as exc:
        raise SspExportError(f"{where}: {exc}") from None


# ----------------------------------------------------------------------------- export


def choose_variant(sc: Scenario, variant: str | None):
    """The :class:`~sea_fmu.cosim.scenario.schema.Variant` to export (the only one if ``None``).

    Raises
    ------
    SspExportError
        If ``variant`` is unknown, or ``None`` while the scenario has several runs.
    """
    runs = sc.expand_variants()
    names = [v.name for v in runs]
    if variant is None:
        if len(runs) == 1:
            return runs[0]
        raise SspExportError(f"{sc.where(('variants',))}: the scenario has {len(runs)} runs; "
                             f"choose one with --variant: {', '.join(names)}")
    for v in runs:
        if v.name == variant:
            return v
    raise SspExportError(f"{sc.where(('variants',))}: unknown variant {variant!r}; "
                         f"known: {', '.join(names)}")


def _q(ns: str, tag: str) -> str:
    return f"{{{_NS[ns]}}}{tag}"


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _connectors(comp: ET.Element, info, names: list[str]) -> None:
    """The component's connectors, typed by ``info.variables`` (the SSP 1.0 types: an
    FMI 3.0 ``Float64`` is ``Real``, ``Int32`` ``Integer``)."""
    conns = ET.SubElement(comp, _q("ssd", "Connectors"))
    by_name = info.variables
    for name in names:
        v = by_name[name]
        c = ET.SubElement(conns, _q("ssd", "Connector"), name=name, kind=v.causality)
        attrs = {}
        unit = declared_unit(v)
        if v.type == "Real" and unit:
            attrs["unit"] = unit
        ET.SubElement(c, _q("ssc", v.type if v.type != "Enumeration" else "Integer"), attrs)


def _bindings(comp: ET.Element, name: str, params: dict[str, Any], info) -> None:
    if not params:
        return
    types = {n: v.type for n, v in info.variables.items()}
    pbs = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
    pb = ET.SubElement(pbs, _q("ssd", "ParameterBinding"))
    pvs = ET.SubElement(pb, _q("ssd", "ParameterValues"))
    ps = ET.SubElement(pvs, _q("ssv", "ParameterSet"), version="1.0", name=name)
    plist = ET.SubElement(ps, _q("ssv", "Parameters"))
    for pname, value in params.items():
        p = ET.SubElement(plist, _q("ssv", "Parameter"), name=pname)
        typ = types[pname]
        if typ == "Enumeration":
            typ = "Integer"
        text = _fmt(float(value) if typ == "Real" else value)
        ET.SubElement(p, _q("ssv", typ), value=text)


def _system_outputs(sc: Scenario, infos, connected, src_names) -> dict[str, tuple[str, str]]:
    """System connector name (``out.instance.variable``) -> the output that drives it.

    The scenario's ``record`` list (every output if it has none): an output as
    itself, an input as the output or source that drives it; undriven inputs
    are left out.
    """
    refs = ([split_ref(r) for r in sc.record] if sc.record is not None else
            [(inst, name) for inst, info in infos.items() for name in info.outputs()])
    out = {}
    for inst, var in refs:
        if var in infos[inst].outputs():
            out[f"out.{inst}.{var}"] = (inst, var)
        elif (inst, var) in connected:
            out[f"out.{inst}.{var}"] = split_ref(connected[(inst, var)].from_)
        elif (inst, var) in src_names:
            out[f"out.{inst}.{var}"] = (src_names[(inst, var)], "y")
    return out


def _fmu_bytes(path: Path) -> bytes:
    """The FMU as archive bytes (an extracted folder is zipped)."""
    if path.is_file():
        return path.read_bytes()
    with tempfile.TemporaryDirectory(prefix="sea-fmu-ssp-") as tmp:
        zpath = Path(tmp) / "x.fmu"
        with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(path.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(path).as_posix())
        return zpath.read_bytes()


#: FMI versions :func:`export_ssp` can export the native FMUs as.
FMI_VERSIONS = ("2", "3")


def export_ssp(scenario_path: str | Path, out_path: str | Path,
               variant: str | None = None, system_outputs: bool = False,
               fmi: str = "2", native: bool = False) -> Path:
    """Write a scenario (one variant of it) as an SSP 1.0 archive.

    Parameters
    ----------
    scenario_path : path
        The scenario YAML file.
    out_path : path
        The ``.ssp`` file to write (replaced atomically: temp file + rename).
    variant : str, optional
        The variant to export; may be omitted when the scenario has one run.
    system_outputs : bool
        Also declare the recorded signals as outputs of the system
        (``out.<instance>.<variable>``, connected from what drives them), which
        fmucontainer needs to expose them as the container's outputs. libcosim
        0.0.6 cannot load such an archive (its parser requires ``endElement`` on
        every connection), so this is off by default.
    fmi : {"2", "3"}
        ``"3"``: every component with a native build is its FMI 3.0 build (native copies:
        co-simulation, SeaPlantME as FMI 3.0 Model Exchange, the sources as the native
        SignalSource); only FMUs given by path stay as they are (:func:`fmi2_components`
        names them). ``"3"`` implies ``native``.
    native : bool
        Every instance of a built-in model and every source as a native C FMU
        (:func:`native_components`): an archive with no Python in it. A scenario whose
        instances are all native (``native: true``, SeaPlantME) gets native sources
        without it.

    Returns
    -------
    pathlib.Path
        ``out_path``.

    Raises
    ------
    ScenarioError
        If the scenario is invalid.
    SspExportError
        If it cannot be expressed in SSP (see the module notes), or the variant
        is unknown or missing.
    BuildError
        If an FMU cannot be built.
    OSError
        If the archive cannot be written.

    Examples
    --------
    >>> export_ssp("scenarios/load_fixed_sine.yaml", "fig9.ssp",
    ...            variant="two_dof")  # doctest: +SKIP
    PosixPath('fig9.ssp')
    """
    if fmi not in FMI_VERSIONS:
        raise SspExportError(f"fmi: {fmi!r} is not an FMI version to export; give "
                             f"{' or '.join(FMI_VERSIONS)}")
    sc = load_scenario(scenario_path)
    plan = _Plan.of(sc, choose_variant(sc, variant), validate_against_fmus(sc))
    plan.paths, plan.native_sources = _native_copies(plan, fmi, native)
    plan.infos = {inst: model_info(plan.paths[inst]) if inst in plan.paths else info
                  for inst, info in plan.infos.items()}
    resources, src_info = _resources(plan)
    ssd = _ssd(plan, src_info, system_outputs)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(zipfile.ZipInfo("SystemStructure.ssd", date_time=_ZIP_DATE), ssd,
                       compress_type=zipfile.ZIP_DEFLATED)
            for rel, data in resources.items():
                z.writestr(zipfile.ZipInfo(rel, date_time=_ZIP_DATE), data,
                           compress_type=zipfile.ZIP_STORED)
        os.replace(tmp, out_path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out_path


def native_components(sc: Scenario, fmi: str = "2", native: bool = False) -> dict[str, str]:
    """Instance -> native model, for the instances an export makes native copies of.

    With ``native`` or ``fmi="3"`` every instance of a built-in model with a native build
    (:func:`sea_fmu.core.interface.native_models`); otherwise the native instances
    (``native: true``) and SeaPlantME. FMUs given by path are never copied.
    """
    models = interface.native_models()
    every = native or fmi == "3"
    return {inst: spec.fmu for inst, spec in sc.instances.items()
            if spec.fmu in models and (every or spec.native or spec.fmu in ME_FMUS)}


def native_sources(sc: Scenario, fmi: str = "2", native: bool = False) -> bool:
    """Whether the sources become native SignalSource copies: with ``native``, with
    ``fmi="3"``, and when every instance is native."""
    return (native or fmi == "3"
            or len(native_components(sc, fmi, native)) == len(sc.instances))


def native_copy(model: str, values: Mapping[str, Any], fmi: str = "2",
                where: str = "fmu", program: Source | None = None) -> Path:
    """A native build of ``model`` whose start values are ``values`` (compiled into its C
    table and declared in its model description: every host starts from them, whether it
    applies parameter bindings or not); cached by content. ``program``: the table or sum
    a SignalSource copy carries compiled in (:mod:`sea_fmu.fmu.signal_program`).

    Raises
    ------
    SspExportError
        If a name is not a variable of the model or a value does not fit its type.
    NativeBuildError
        If the FMU cannot be built.
    """
    from sea_fmu.fmu import builder

    table = {v.name: v for v in interface.native_models()[model].table}
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise SspExportError(f"{where}: {model} has no variable {', '.join(unknown)}")
    starts = {}
    for name, value in values.items():
        v = table[name]
        if v.causality not in ("parameter", "input"):
            raise SspExportError(f"{where}: {name} is not a parameter or input with a start "
                                 "value")
        text = _start_text(v.type, value, name, where)
        starts[name] = (float(text) if v.type == "Real" else
                        text == "true" if v.type == "Boolean" else
                        int(text) if v.type == "Integer" else text)
    version = "3.0" if fmi == "3" else "2.0"
    try:
        replace = ({signal_program.HEADER: signal_program.program_header(program).encode()}
                   if program is not None else {})
    except SourceError as exc:
        raise SspExportError(f"{where}: {exc}") from None
    key = hashlib.sha256(repr((sorted(starts.items()), sorted(replace.items())))
                         .encode()).hexdigest()[:16]
    out = builder.make_folder(builder.native_cache_dir() / "ssp")
    return builder.build_fmu(model, version, out / f"{model}-{version}-{key}.fmu",
                             builder.resolve_settings(None), starts=starts, replace=replace)


def _native_copies(plan: _Plan, fmi: str, native: bool) -> tuple[dict, bool]:
    """The native copies of the instances (instance -> FMU file), built in parallel, and
    whether the sources are native."""
    sc = plan.sc
    wanted = native_components(sc, fmi, native)
    jobs = call_in_threads([functools.partial(
        native_copy, model, plan.params[inst], fmi,
        f"{sc.where(('instances', inst))}: instances.{inst}") for inst, model in wanted.items()],
        max_workers=4)
    paths = {inst: job.result() for inst, job in zip(wanted, jobs, strict=True)}
    return paths, native_sources(sc, fmi, native)


def fmi2_components(scenario_path: str | Path, fmi: str = "2",
                    native: bool = False) -> list[str]:
    """The components an export with ``fmi`` leaves as FMI 2.0 FMUs (every one for
    ``"2"``; for ``"3"`` the instances without a native build, i.e. FMUs given by path)."""
    sc = load_scenario(scenario_path)
    if fmi == "2":
        return [*sc.instances, *(f"src_{k.replace('.', '_')}" for k in sc.sources)]
    copied = native_components(sc, fmi, native)
    return [inst for inst in sc.instances if inst not in copied]


def python_components(scenario_path: str | Path, fmi: str = "2",
                      native: bool = False) -> list[str]:
    """The components an export leaves as pythonfmu FMUs (a C/C++ host needs libpython
    for them): the instances of built-in models not copied natively, and the sources
    unless native. FMUs given by path are not counted."""
    sc = load_scenario(scenario_path)
    copied = native_components(sc, fmi, native)
    out = [inst for inst, spec in sc.instances.items()
           if spec.fmu in interface.MODELS and inst not in copied]
    if not native_sources(sc, fmi, native):
        out += [f"src_{k.replace('.', '_')}" for k, spec in sc.sources.items()
                if spec.kind not in signal_program.compiled_kinds()]
    return out


@dataclass
class _Plan:
    """What the archive of one variant holds, checked: components, sources, connections."""

    sc: Scenario
    run: Any
    infos: dict
    connected: dict          # (instance, input) -> ConnectionSpec
    sources: dict            # (instance, input) -> SignalSource parameters
    programs: dict           # (instance, input) -> compiled signal (table, sum) or None
    src_names: dict          # (instance, input) -> component name of its SignalSource
    params: dict             # instance -> parameter values of the variant
    paths: dict | None = None  # instance -> native copy with the variant's start values
    native_sources: bool = False  # the sources as native SignalSource copies

    @classmethod
    def of(cls, sc: Scenario, run, infos) -> _Plan:
        connected = {split_ref(c.to): c for c in sc.connections}
        sources, programs = {}, {}
        for ref, spec in sc.sources.items():
            key = split_ref(ref)
            where = f"{sc.where(('sources', ref))}: sources.{ref}"
            if key in connected:
                raise SspExportError(f"{where}: the input also has a connection; the master "
                                     "adds the two, an SSP connection cannot (give the "
                                     "source alone)")
            sources[key] = source_parameters(spec, where)
            programs[key] = source_program(spec, sc.base_dir, where)
        names, src_names = set(sc.instances), {}
        for inst, var in sources:
            base = f"src_{inst}_{var}"
            name, i = base, 2
            while name in names:
                name, i = f"{base}_{i}", i + 1
            names.add(name)
            src_names[(inst, var)] = name
        params = {inst: set_values(sc, run, inst) for inst in sc.instances}
        return cls(sc, run, infos, connected, sources, programs, src_names, params)

    def driven(self, inst: str, var: str) -> bool:
        return (inst, var) in self.connected or (inst, var) in self.sources


def _resources(plan: _Plan):
    """``resources/<component>.fmu`` -> bytes (one copy per component, its parameters as
    start values), and the SignalSource's model info (``None`` without sources)."""
    sc, resources = plan.sc, {}
    for inst, spec in sc.instances.items():
        where = f"{sc.where(('instances', inst))}: instances.{inst}"
        if inst in (plan.paths or {}):  # a native copy: its start values compiled in
            resources[f"resources/{inst}.fmu"] = Path(plan.paths[inst]).read_bytes()
            continue
        path = Path(resolve_fmu(spec.fmu, sc.base_dir, native=spec.native)).resolve()
        resources[f"resources/{inst}.fmu"] = with_start_values(_fmu_bytes(path),
                                                               plan.params[inst], where)
    if not plan.sources:
        return resources, None
    # native copies: every source of a native export, and the tables and sums of any
    native = {key: params for key, params in plan.sources.items()
              if plan.native_sources or plan.programs[key] is not None}
    fmi = "3" if any(model_info(p).description.fmiVersion == "3.0"
                     for p in (plan.paths or {}).values()) else "2"
    jobs = call_in_threads([functools.partial(native_copy, SOURCE_NAME, params, fmi,
                                              f"sources.{key[0]}.{key[1]}",
                                              plan.programs[key])
                            for key, params in native.items()], max_workers=4)
    copies = {key: job.result() for key, job in zip(native, jobs, strict=True)}
    for key, path in copies.items():
        resources[f"resources/{plan.src_names[key]}.fmu"] = path.read_bytes()
    src_path = next(iter(copies.values())) if copies else None
    for key, params in plan.sources.items():
        if key not in copies:
            src_path = build_source_fmu()
            resources[f"resources/{plan.src_names[key]}.fmu"] = with_start_values(
                src_path.read_bytes(), params, f"sources.{key[0]}.{key[1]}")
    return resources, model_info(src_path)


def _implementation(info) -> str:
    """SSP's ``implementation`` of a component: how its FMU is to be run (co-simulation
    where it has that interface, else model exchange); never SSP's default ``any``,
    which hosts read as co-simulation."""
    return "CoSimulation" if info.description.coSimulation is not None else "ModelExchange"


def _oms_master(system: ET.Element, step: float, solvers: list[dict[str, str]]) -> None:
    """OMSimulator's annotation of the system: a weakly coupled system stepped by its
    fixed-step master ``oms-ma`` at the scenario's step (Jacobi), as OMSimulator's own
    SSDs declare it (its CLI refuses a system without it), and the named solvers of the
    Model Exchange components as its Python importer reads them."""
    _oms_annotation(system, "FixedStepMaster", description="oms-ma", stepSize=_fmt(step),
                    absoluteTolerance="0.0001", relativeTolerance="0.0001")
    # the Python importer takes the attributes of each SimulationInformation as a named
    # solver; the CLI refuses one without a master or solver element, and reads only that
    # element: so the ME solver's settings are attributes of the master's
    info = system.find(f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}/"
                       f"{_q('oms', 'Annotations')}/{_q('oms', 'SimulationInformation')}")
    for solver in solvers[:1]:
        info.attrib.update(solver)


#: The solver OMSimulator's Python importer gives every Model Exchange component that
#: names none (one strongly coupled unit for all of them); declared with our settings.
OMS_ME_SOLVER = "oms_me_solver"


def _oms_solver(sc: Scenario, inst: str) -> dict[str, str]:
    """The ME solver as OMSimulator's Python importer takes it (:data:`OMS_ME_SOLVER`,
    shared by every ME component: the first ME instance's settings): CVODE at the
    instance's ``rtol`` (``euler`` at h / substeps), steps of at most h. (Naming a solver
    in the component's own annotation would do per instance, but OMSimulator's CLI
    refuses a component with annotations.)"""
    solver, h = sc.instances[inst].solver, float(sc.time.step)
    if solver is not None and solver.method != "cvode":
        return {"name": OMS_ME_SOLVER, "method": "euler",
                "fixedStepSize": _fmt(h / solver.substeps)}
    rtol = float(solver.rtol) if solver is not None else 1e-10
    return {"name": OMS_ME_SOLVER, "method": "cvode", "relativeTolerance": _fmt(rtol),
            "initialStepSize": _fmt(min(h, 1e-6)), "minimumStepSize": "1e-12",
            "maximumStepSize": _fmt(h)}


def _oms_annotation(parent: ET.Element, tag: str, **attrs: str) -> None:
    """OMSimulator's ``org.openmodelica`` annotation with one ``SimulationInformation``."""
    anns = ET.SubElement(parent, _q("ssd", "Annotations"))
    ann = ET.SubElement(anns, _q("ssc", "Annotation"), type=OMS_ANNOTATION)
    oms = ET.SubElement(ann, _q("oms", "Annotations"))
    info = ET.SubElement(oms, _q("oms", "SimulationInformation"))
    ET.SubElement(info, _q("oms", tag), attrs)


def _oms_solver_system(elements: ET.Element, inst: str, info, used: list[str],
                       sc: Scenario) -> tuple[ET.Element, str]:
    """The system that holds a Model Exchange component, named as the instance, with the
    same connectors wired through to it and OMSimulator's annotation of a strongly
    coupled system integrated by its solver: OMSimulator runs an ME FMU only inside
    one (its CLI refuses an ME component of a weakly coupled system); to other hosts it
    is a plain SSP subsystem. The solver is the instance's: CVODE at its ``rtol``
    (``euler``/``rk4`` as OMSimulator's fixed-step ``euler`` at h / substeps), the step
    at most the communication step. The component inside is ``<instance>_fmu``: the
    OMSimulator Python importer looks components up by bare name, and a component named
    as its system takes the system's connections to its own solver unit, where it drops
    them (docs/other_tools.md). Returns the system's elements and the component's name."""
    system = ET.SubElement(elements, _q("ssd", "System"), name=inst,
                           description=f"{inst} (model exchange) and its solver")
    inner_name = f"{inst}_fmu"
    _connectors(system, info, used)
    inner = ET.SubElement(system, _q("ssd", "Elements"))
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for name in used:  # no element: the system's own connector
        if info.variables[name].causality == "input":
            ET.SubElement(conns, _q("ssd", "Connection"), startConnector=name,
                          endElement=inner_name, endConnector=name)
        else:
            ET.SubElement(conns, _q("ssd", "Connection"), startElement=inner_name,
                          startConnector=name, endConnector=name)
    solver = _oms_solver(sc, inst)
    if solver["method"] == "cvode":
        _oms_annotation(system, "VariableStepSolver", description="cvode",
                        absoluteTolerance=solver["relativeTolerance"],
                        relativeTolerance=solver["relativeTolerance"],
                        minimumStepSize=solver["minimumStepSize"],
                        maximumStepSize=solver["maximumStepSize"],
                        initialStepSize=solver["initialStepSize"])
    else:
        _oms_annotation(system, "FixedStepSolver", description="euler",
                        stepSize=solver["fixedStepSize"], absoluteTolerance="0.0001",
                        relativeTolerance="0.0001")
    return inner, inner_name


def _ssd(plan: _Plan, src_info, system_outputs: bool) -> bytes:
    """The ``SystemStructure.ssd`` of the plan."""
    sc, infos = plan.sc, plan.infos
    for prefix in _NS:
        ET.register_namespace(prefix, _NS[prefix])
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=sc.name)
    system = ET.SubElement(root, _q("ssd", "System"), name=sc.name,
                           description=f"{sc.name}, variant {plan.run.name}")
    # the recorded signals (default: every output) as the system's outputs, so an importer
    # that exposes only the system interface (fmucontainer) still shows them
    exposed = (_system_outputs(sc, infos, plan.connected, plan.src_names)
               if system_outputs else {})
    if exposed:
        sys_conns = ET.SubElement(system, _q("ssd", "Connectors"))
        for name, (inst, var) in exposed.items():
            c = ET.SubElement(sys_conns, _q("ssd", "Connector"), name=name, kind="output")
            v = (infos[inst] if inst in infos else src_info).variables[var]
            ET.SubElement(c, _q("ssc", v.type), {"unit": v.unit} if getattr(v, "unit", None)
                          else {})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    solvers: list[dict[str, str]] = []
    for inst, info in infos.items():
        md = info.description
        # only the inputs that something drives: fmpy 0.3's get_connections wires an
        # undriven input connector to the source of the input before it
        used = ([v.name for v in md.modelVariables
                 if v.causality == "input" and plan.driven(inst, v.name)] + info.outputs())
        parent, name = elements, inst
        if _implementation(info) == "ModelExchange":
            parent, name = _oms_solver_system(elements, inst, info, used, sc)
        comp = ET.SubElement(parent, _q("ssd", "Component"), name=name, type=_FMU_TYPE,
                             source=f"resources/{inst}.fmu",
                             implementation=_implementation(info))
        _connectors(comp, info, used)
        _bindings(comp, inst, plan.params[inst], info)
        if name != inst and not solvers:  # OMSimulator's Python importer: its ME solver
            solvers.append(_oms_solver(sc, inst))
    for key, params in plan.sources.items():
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=plan.src_names[key],
                             type=_FMU_TYPE, source=f"resources/{plan.src_names[key]}.fmu",
                             implementation="CoSimulation")
        _connectors(comp, src_info, ["y"])
        _bindings(comp, plan.src_names[key], params, src_info)

    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for c in sc.connections:
        (si, sv), (di, dv) = split_ref(c.from_), split_ref(c.to)
        e = ET.SubElement(conns, _q("ssd", "Connection"), startElement=si, startConnector=sv,
                          endElement=di, endConnector=dv)
        if c.factor != 1.0 or c.offset != 0.0:
            ET.SubElement(e, _q("ssc", "LinearTransformation"), factor=_fmt(float(c.factor)),
                          offset=_fmt(float(c.offset)))
    for (di, dv), name in plan.src_names.items():
        ET.SubElement(conns, _q("ssd", "Connection"), startElement=name, startConnector="y",
                      endElement=di, endConnector=dv)
    for name, (inst, var) in exposed.items():
        ET.SubElement(conns, _q("ssd", "Connection"), startElement=inst, startConnector=var,
                      endConnector=name)

    t = sc.time
    _oms_master(system, float(t.step), solvers)
    exp = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_fmt(float(t.start)),
                        stopTime=_fmt(float(t.stop)))
    anns = ET.SubElement(exp, _q("ssd", "Annotations"))
    ann = ET.SubElement(anns, _q("ssc", "Annotation"), type=_ANNOTATION)
    ET.SubElement(ann, "Experiment", stepSize=_fmt(float(t.step)),
                  coupling=sc.coupling.method, variant=plan.run.name)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ----------------------------------------------------------------------------- FMU copies


def _start_text(type_: str, value: Any, name: str, where: str) -> str:
    try:
        if type_ == "Real":
            number = float(value)
            if not math.isfinite(number):
                raise ValueError("not finite")
            return repr(number)
        if type_ in ("Integer", "Enumeration"):
            if isinstance(value, bool) or int(value) != value:
                raise ValueError("not a whole number")
            return str(int(value))
        if type_ == "Boolean":
            return "true" if bool(value) else "false"
        return str(value)
    except (TypeError, ValueError) as exc:
        raise SspExportError(f"{where}: {name} = {value!r} is not a valid {type_} ({exc})") \
            from None


def with_start_values(fmu: bytes, values: Mapping[str, Any], where: str = "fmu") -> bytes:
    """A copy of the FMU archive ``fmu`` whose modelDescription declares ``values`` as starts.

    Parameters
    ----------
    fmu : bytes
        The FMU archive.
    values : mapping of str to value
        Variable name -> start value (parameters, or inputs with a start).
    where : str
        Named in the error message.

    Returns
    -------
    bytes
        The archive with ``modelDescription.xml`` rewritten; every other member
        unchanged. ``fmu`` itself when ``values`` is empty.

    Raises
    ------
    SspExportError
        If a name is not a variable with a start value, or a value does not fit
        its type.
    """
    if not values:
        return fmu
    with zipfile.ZipFile(io.BytesIO(fmu)) as zin:
        members = {name: zin.read(name) for name in zin.namelist()}
    root = ET.fromstring(members["modelDescription.xml"])
    found = set()
    for sv in root.iter("ScalarVariable"):
        name = sv.get("name")
        if name not in values:
            continue
        node = next((c for c in sv if c.tag in ("Real", "Integer", "Boolean", "String",
                                                  "Enumeration")), None)
        if node is None or sv.get("causality") not in ("parameter", "input"):
            raise SspExportError(f"{where}: {name} is not a parameter or input with a start "
                                 "value")
        node.set("start", _start_text(node.tag, values[name], name, where))
        found.add(name)
    missing = sorted(set(values) - found)
    if missing:
        raise SspExportError(f"{where}: the FMU has no variable {', '.join(missing)}")
    members["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    out = io.BytesIO()
    build.normalise_zip(members, out)
    return out.getvalue()


def importer_notes(scenario_path: str | Path) -> list[str]:
    """What each known importer does with the archive of this scenario (for the CLI).

    Returns
    -------
    list of str
        One line per importer (:data:`IMPORTERS`), then a warning for each
        scenario feature some importer drops (Gauss-Seidel coupling, factors
        and offsets on connections).
    """
    sc = load_scenario(scenario_path)
    lines = [f"{name}: {text}" for name, text in IMPORTERS.items()]
    if sc.coupling.method != "jacobi":
        lines.append("note: the scenario uses Gauss-Seidel coupling; SSP has no coupling order "
                     "and all three importers step Jacobi-style, so their result matches "
                     "'sea-fmu run' only with 'coupling: jacobi'")
    scaled = [c for c in sc.connections if c.factor != 1.0 or c.offset != 0.0]
    if scaled:
        lines.append(f"note: {len(scaled)} connection(s) have a factor or offset, which "
                     "fmpy.ssp and fmucontainer ignore (libcosim applies them): "
                     + ", ".join(f"{c.from_} -> {c.to}" for c in scaled))
    return lines
