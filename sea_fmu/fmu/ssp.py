"""Export a scenario as an SSP 1.0 archive (System Structure and Parameterization).

:func:`export_ssp` writes ``system.ssp``, a zip holding

* ``SystemStructure.ssd``: one ``Component`` per instance (its FMU in
  ``resources/``, its connectors with their types and units, and the scenario's
  parameter values of the chosen variant as an inline ``ParameterBinding``), one
  ``Connection`` per scenario connection with its ``ssc:LinearTransformation``
  (``factor``, ``offset``) when that is not the identity, and the
  ``DefaultExperiment`` (start and stop time). The step size and the scenario's
  coupling are written as an annotation (``org.sea-fmu.experiment``): SSP 1.0
  has no place for them.
* ``resources/<model>.fmu``: the FMUs, and ``resources/SignalSource.fmu``, a
  small pythonfmu FMU (``fmu_src/seafmu_source.py``) standing in for the
  scenario's signal sources, which SSP lacks: one instance per source, named
  ``src_<instance>_<input>``, its parameters describing the source.

What the importers do with it (measured with fmpy 0.3.32 and libcosimpy 0.0.6,
see ``tests/test_ssp.py``):

* both step every component from ``t`` with the inputs exchanged after the
  previous step, i.e. **Jacobi** coupling; a scenario with ``coupling: jacobi``
  gives the master's result, a Gauss-Seidel one differs by one step of delay
  on the connections the master resolves within a step;
* libcosim applies the parameter bindings and the linear transformations;
* ``fmpy.ssp.simulate_ssp`` reads neither: it applies only the
  ``parameter_set`` it is given (:func:`fmpy_parameter_set` builds it from the
  archive), copies connections without their transformation, and starts every
  connection at ``0.0`` rather than at the producer's initial output.

Not exportable (:class:`SspExportError`): a source on an input that also has a
connection (the master adds the two; an SSP connection cannot), and sources of
kind ``table`` and ``sum``. Not carried over: ``record``, ``metrics``,
``sweeps`` beyond the chosen variant, ``output_interval`` and the step size
(only in the annotation; give it to the importer: ``simulate_ssp(...,
step_size=h)``, ``CosimExecution.from_ssp_file(path, step_size=h_ns)``).
"""

from __future__ import annotations

import math
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.sources import CHIRP_METHODS, SOURCE_KINDS
from sea_fmu.cosim.scenario import (
    ChirpSpec,
    ConstantSpec,
    NoiseSpec,
    RampSpec,
    Scenario,
    SineSpec,
    StepSpec,
    load_scenario,
    model_info,
    resolve_fmu,
    split_ref,
    validate_against_fmus,
)
from sea_fmu.fmu import build

__all__ = ["SspExportError", "SOURCE_NAME", "export_ssp", "build_source_fmu",
           "source_parameters", "fmpy_parameter_set", "choose_variant"]

SOURCE_NAME = "SignalSource"
#: The SignalSource FMU's codes (sea_fmu.core.sources).
_KIND_CODE = {name: code for code, name in enumerate(SOURCE_KINDS)}
_METHOD_CODE = {name: code for code, name in enumerate(CHIRP_METHODS)}

_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
_FMU_TYPE = "application/x-fmu-sharedlibrary"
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
    spec : ConstantSpec, StepSpec, RampSpec, SineSpec, ChirpSpec or NoiseSpec
        A validated entry of a scenario's ``sources``.
    where : str
        Named in the error message.

    Returns
    -------
    dict
        Parameter name -> value (``kind`` and the arguments of that kind).

    Raises
    ------
    SspExportError
        For a ``table`` or ``sum`` source (the SignalSource FMU has no table or
        nesting).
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
    else:
        raise SspExportError(f"{where}: a source of kind {kind!r} cannot be exported to SSP "
                             f"(the SignalSource FMU reproduces {', '.join(_KIND_CODE)})")
    return {k: (v if isinstance(v, int) and k in ("kind", "method", "seed") else float(v))
            for k, v in out.items()}


# ----------------------------------------------------------------------------- export


def choose_variant(sc: Scenario, variant: str | None):
    """The :class:`~sea_fmu.cosim.scenario.Variant` to export (the only one if ``None``).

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


def _connectors(comp: ET.Element, md, names: list[str]) -> None:
    conns = ET.SubElement(comp, _q("ssd", "Connectors"))
    by_name = {v.name: v for v in md.modelVariables}
    for name in names:
        v = by_name[name]
        c = ET.SubElement(conns, _q("ssd", "Connector"), name=name, kind=v.causality)
        attrs = {}
        unit = getattr(v, "unit", None) or getattr(getattr(v, "declaredType", None),
                                                   "unit", None)
        if v.type == "Real" and unit:
            attrs["unit"] = str(unit)
        ET.SubElement(c, _q("ssc", v.type if v.type != "Enumeration" else "Integer"), attrs)


def _bindings(comp: ET.Element, name: str, params: dict[str, Any], md) -> None:
    if not params:
        return
    types = {v.name: v.type for v in md.modelVariables}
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


def export_ssp(scenario_path: str | Path, out_path: str | Path,
               variant: str | None = None) -> Path:
    """Write a scenario (one variant of it) as an SSP 1.0 archive.

    Parameters
    ----------
    scenario_path : path
        The scenario YAML file.
    out_path : path
        The ``.ssp`` file to write (replaced atomically: temp file + rename).
    variant : str, optional
        The variant to export; may be omitted when the scenario has one run.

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
    sc = load_scenario(scenario_path)
    run = choose_variant(sc, variant)
    infos = validate_against_fmus(sc)
    out_path = Path(out_path)

    connected = {split_ref(c.to): c for c in sc.connections}
    sources = {}
    for ref, spec in sc.sources.items():
        key = split_ref(ref)
        where = f"{sc.where(('sources', ref))}: sources.{ref}"
        if key in connected:
            raise SspExportError(f"{where}: the input also has a connection; the master adds "
                                 "the two, an SSP connection cannot (give the source alone)")
        sources[key] = source_parameters(spec, where)
    names = set(sc.instances)
    src_names = {}
    for inst, var in sources:
        base = f"src_{inst}_{var}"
        name, i = base, 2
        while name in names:
            name, i = f"{base}_{i}", i + 1
        names.add(name)
        src_names[(inst, var)] = name

    # FMU files -> resources/<basename>.fmu (one copy per distinct file)
    resources: dict[str, bytes] = {}
    source_of: dict[str, str] = {}
    by_file: dict[Path, str] = {}
    for inst, spec in sc.instances.items():
        path = Path(resolve_fmu(spec.fmu, sc.base_dir, native=spec.native)).resolve()
        if path not in by_file:
            stem = path.name[:-4] if path.name.endswith(".fmu") else path.name
            rel, i = f"resources/{stem}.fmu", 2
            while rel in resources:
                rel, i = f"resources/{stem}_{i}.fmu", i + 1
            resources[rel] = _fmu_bytes(path)
            by_file[path] = rel
        source_of[inst] = by_file[path]
    src_info = None
    if sources:
        src_path = build_source_fmu()
        src_info = model_info(src_path)
        resources[f"resources/{SOURCE_NAME}.fmu"] = src_path.read_bytes()

    ET.register_namespace("ssd", _NS["ssd"])
    ET.register_namespace("ssc", _NS["ssc"])
    ET.register_namespace("ssv", _NS["ssv"])
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=sc.name)
    system = ET.SubElement(root, _q("ssd", "System"), name=sc.name,
                           description=f"{sc.name}, variant {run.name}")
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for inst in sc.instances:
        info = infos[inst]
        md = info.description
        used = ([v.name for v in md.modelVariables if v.causality == "input"]
                + info.outputs())
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=inst, type=_FMU_TYPE,
                             source=source_of[inst])
        _connectors(comp, md, used)
        params = dict(sc.instances[inst].parameters)
        params.update({p: v for (i, p), v in run.overrides.items() if i == inst})
        _bindings(comp, inst, params, md)
    for key, params in sources.items():
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=src_names[key],
                             type=_FMU_TYPE, source=f"resources/{SOURCE_NAME}.fmu")
        _connectors(comp, src_info.description, ["y"])
        _bindings(comp, src_names[key], params, src_info.description)

    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for c in sc.connections:
        (si, sv), (di, dv) = split_ref(c.from_), split_ref(c.to)
        e = ET.SubElement(conns, _q("ssd", "Connection"), startElement=si, startConnector=sv,
                          endElement=di, endConnector=dv)
        if c.factor != 1.0 or c.offset != 0.0:
            ET.SubElement(e, _q("ssc", "LinearTransformation"), factor=_fmt(float(c.factor)),
                          offset=_fmt(float(c.offset)))
    for (di, dv), name in src_names.items():
        ET.SubElement(conns, _q("ssd", "Connection"), startElement=name, startConnector="y",
                      endElement=di, endConnector=dv)

    t = sc.time
    exp = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_fmt(float(t.start)),
                        stopTime=_fmt(float(t.stop)))
    anns = ET.SubElement(exp, _q("ssd", "Annotations"))
    ann = ET.SubElement(anns, _q("ssc", "Annotation"), type=_ANNOTATION)
    ET.SubElement(ann, "Experiment", stepSize=_fmt(float(t.step)),
                  coupling=sc.coupling.method, variant=run.name)
    ssd = ET.tostring(root, encoding="UTF-8", xml_declaration=True)

    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            for rel, data in resources.items():
                z.writestr(zipfile.ZipInfo(rel, date_time=(1980, 1, 1, 0, 0, 0)), data,
                           compress_type=zipfile.ZIP_STORED)
        os.replace(tmp, out_path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out_path


# ----------------------------------------------------------------------------- importers


def fmpy_parameter_set(ssp_path: str | Path):
    """The archive's parameter bindings as the ``parameter_set`` of ``fmpy.ssp.simulate_ssp``.

    fmpy 0.3.32 reads the inline ``ParameterBinding`` elements but
    ``simulate_ssp`` applies only the set passed to it, with names
    ``component.variable``; its Boolean conversion is ``value != 0.0``, so
    Booleans are given as ``1.0``/``0.0``. It cannot set String parameters.

    Raises
    ------
    SspExportError
        If a binding sets a String, or one component name starts with another
        (simulate_ssp would apply one's parameters to both).

    Returns
    -------
    fmpy.ssp.ssd.ParameterSet
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ssd = read_ssd(str(ssp_path))
    names = [c.name for c in ssd.system.elements]
    clash = [(a, b) for a in names for b in names if a != b and b.startswith(a)]
    if clash:  # simulate_ssp matches parameters to components by name prefix
        raise SspExportError(f"fmpy.ssp would apply the parameters of {clash[0][1]!r} to "
                             f"{clash[0][0]!r} too (one name starts with the other); rename one")
    out = ParameterSet(name="bindings")
    for comp in ssd.system.elements:
        for binding in getattr(comp, "parameterBindings", []):
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    q = Parameter(name=f"{comp.name}.{p.name}")
                    q.type = p.type
                    if p.type == "Boolean":
                        q.value = 1.0 if str(p.value).lower() in ("true", "1") else 0.0
                    elif p.type == "String":
                        raise SspExportError(f"{comp.name}.{p.name}: fmpy.ssp cannot set "
                                             "String parameters")
                    else:
                        q.value = p.value
                    out.parameters.append(q)
    return out
