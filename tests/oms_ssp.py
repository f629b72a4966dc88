"""An SSP archive for OMSimulator's CLI: components, connections and a stop time, with the
``org.openmodelica`` annotations its CLI reads the system type and the step from (it
ignores an SSD without them). Used by tests/fmu/test_omsimulator_loop.py and
tests/hil/test_native_bridge.py."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

#: component -> (FMU, {connector: kind}, {parameter: (SSV type, value)})
Components = dict[str, tuple[str, dict[str, str], dict[str, tuple[str, object]]]]
#: (from component, connector, to component, connector)
Connections = tuple[tuple[str, str, str, str], ...]

_NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
       'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
       'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
       'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/'
       'oms.xsd"')


def _component(name: str, fmu: str, connectors: dict[str, str],
               parameters: dict[str, tuple[str, object]]) -> str:
    conns = "".join(f'<ssd:Connector name="{c}" kind="{k}"><ssc:Real/></ssd:Connector>'
                    for c, k in connectors.items())
    pars = "".join(f'<ssv:Parameter name="{p}"><ssv:{t} value="{v}"/></ssv:Parameter>'
                   for p, (t, v) in parameters.items())
    return (f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{fmu}.fmu"><ssd:Connectors>{conns}</ssd:Connectors>'
            '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
            f'<ssv:ParameterSet version="1.0" name="{name}"><ssv:Parameters>{pars}'
            '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
            '</ssd:ParameterBindings></ssd:Component>')


def _oms_annotation(info: str) -> str:
    return ('<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations>'
            f'{info}</oms:Annotations></ssc:Annotation></ssd:Annotations>')


def ssd(components: Components, connections: Connections, stop: float) -> str:
    """The loop's SystemStructure.ssd, with OMSimulator's annotations (fixed step 1 ms)."""
    links = "".join(f'<ssd:Connection startElement="{a}" startConnector="{b}" '
                    f'endElement="{c}" endConnector="{d}"/>' for a, b, c, d in connections)
    master = ('<oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" '
              'stepSize="0.001" absoluteTolerance="0.0001" relativeTolerance="0.0001"/>'
              '</oms:SimulationInformation>')
    experiment = '<oms:SimulationInformation resultFile="loop_res.csv" loggingInterval="0" ' \
                 'bufferSize="10"/>'
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<ssd:SystemStructureDescription {_NS} name="loop" version="1.0">'
            '<ssd:System name="root"><ssd:Elements>'
            + "".join(_component(n, *c) for n, c in components.items())
            + f'</ssd:Elements><ssd:Connections>{links}</ssd:Connections>'
            + _oms_annotation(master) + '</ssd:System>'
            + f'<ssd:DefaultExperiment startTime="0" stopTime="{stop}">'
            + _oms_annotation(experiment) + '</ssd:DefaultExperiment>'
            '</ssd:SystemStructureDescription>\n')


def _without_dependencies(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as z:
        members = {n: z.read(n) for n in z.namelist()}
    text = members["modelDescription.xml"].decode()
    members["modelDescription.xml"] = re.sub(r' dependencies="[^"]*"', "", text).encode()
    return members


def write_ssp(path: Path, fmus: dict[str, Path], components: Components,
              connections: Connections, stop: float, declared: bool = True) -> Path:
    """The archive at ``path``: ``fmus`` (FMU name -> file) as the components' sources;
    with ``declared=False`` their model descriptions lose every ``dependencies``
    attribute (each output then depends on every input)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd(components, connections, stop))
        for fmu, _, _ in components.values():
            if declared:
                z.write(fmus[fmu], f"resources/{fmu}.fmu")
                continue
            inner = path.parent / f"{fmu}-nodeps.fmu"
            with zipfile.ZipFile(inner, "w", zipfile.ZIP_DEFLATED) as f:
                for name, data in _without_dependencies(fmus[fmu]).items():
                    f.writestr(name, data)
            z.write(inner, f"resources/{fmu}.fmu")
    return path
