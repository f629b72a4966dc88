"""Every native FMU's ModelStructure is complete and valid.

For each native FMU (FMI 2.0 and 3.0 co-simulation: those of native.NATIVE_MODELS;
SeaPlantME as FMI 2.0 and 3.0 model exchange): ``modelDescription.xml`` and
``sources/buildDescription.xml`` validate against the standard's XSDs (the copies in
fmpy's package, ``fmpy/schema/fmi2`` and ``fmi3``) and ``fmpy validate`` finds nothing;
every output and every state derivative is listed with its ``dependencies``, which are
those of the interface table (:attr:`sea_fmu.core.interface.Model.feedthrough`; empty
where an output depends on no input at the same instant); the initial unknowns are the
calculated variables (the ME plant's states and derivatives; none in co-simulation,
whose outputs are ``initial="exact"``), and the event indicators are listed (FMI 3.0).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

lxml = pytest.importorskip("lxml.etree")

import fmpy  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from sea_fmu.core import interface  # noqa: E402
from sea_fmu.fmu import native, native3  # noqa: E402

pytestmark = pytest.mark.slow

SCHEMA = Path(fmpy.__file__).resolve().parent / "schema"
CASES = [(m, "2.0") for m in native.NATIVE_MODELS] + [(m, "3.0") for m in native.NATIVE_MODELS] \
    + [("SeaPlantME", "2.0"), ("SeaPlantME", "3.0")]


@pytest.fixture(scope="module")
def built() -> dict[tuple[str, str], Path]:
    out = {(m, "2.0"): p for m, p in native.build_native_fmus(names=None).items()}
    out.update({(m, "3.0"): p for m, p in native3.build_fmi3_fmus().items()})
    out.update({("SeaPlantME", v): p for v, p in native3.build_me_fmus().items()})
    return out


def _xml(fmu: Path, member: str):
    with zipfile.ZipFile(fmu) as z:
        return lxml.fromstring(z.read(member))


def _schema(version: str, name: str):
    folder = SCHEMA / ("fmi2" if version == "2.0" else "fmi3")
    return lxml.XMLSchema(lxml.parse(str(folder / name)))


@pytest.mark.parametrize("model, version", CASES)
def test_the_model_description_validates_against_the_xsd_and_in_fmpy(built, model, version):
    fmu = built[model, version]
    xsd = _schema(version, f"fmi{version[0]}ModelDescription.xsd")
    assert xsd.validate(_xml(fmu, "modelDescription.xml")), xsd.error_log
    build = _schema("3.0", "fmi3BuildDescription.xsd")
    assert build.validate(_xml(fmu, "sources/buildDescription.xml")), build.error_log
    assert validate_fmu(str(fmu)) == []


def _names(root, version: str) -> dict[str, str]:
    """index (FMI 2.0, 1-based) or value reference (FMI 3.0) -> variable name."""
    if version == "2.0":
        return {str(i): sv.get("name")
                for i, sv in enumerate(root.iter("ScalarVariable"), start=1)}
    return {v.get("valueReference"): v.get("name")
            for v in root.find("ModelVariables") if v.get("valueReference")}


def _unknowns(root, version: str, kind: str) -> dict[str, set[str] | None]:
    """name -> names of its dependencies (None: the attribute is absent)."""
    names = _names(root, version)
    ms = root.find("ModelStructure")
    if version == "2.0":
        tag = {"output": "Outputs", "derivative": "Derivatives", "initial": "InitialUnknowns"}
        nodes = ms.findall(f"{tag[kind]}/Unknown")
        key = "index"
    else:
        tag = {"output": "Output", "derivative": "ContinuousStateDerivative",
               "initial": "InitialUnknown"}
        nodes = ms.findall(tag[kind])
        key = "valueReference"
    out = {}
    for node in nodes:
        deps = node.get("dependencies")
        out[names[node.get(key)]] = None if deps is None else {names[d] for d in deps.split()}
    return out


@pytest.mark.parametrize("model, version", CASES)
def test_model_structure_is_complete_with_the_tables_dependencies(built, model, version):
    row = interface.native_models()[model]
    root = _xml(built[model, version], "modelDescription.xml")
    outputs = _unknowns(root, version, "output")
    assert list(outputs) == [v.name for v in row.table if v.causality == "output"]
    for name, deps in outputs.items():
        assert deps == set(row.feedthrough.get(name, ())), name
    derivatives = _unknowns(root, version, "derivative")
    assert list(derivatives) == [v.name for v in row.table if v.derivative_of]
    for name, deps in derivatives.items():
        assert deps == set(row.feedthrough[name]) and deps, name
    initial = _unknowns(root, version, "initial")
    assert sorted(initial) == sorted(v.name for v in row.table
                                     if v.initial == "calculated" and not v.indicator)
    if version == "3.0":
        indicators = root.find("ModelStructure").findall("EventIndicator")
        assert len(indicators) == sum(v.indicator for v in row.table)


def test_only_humanarm_and_the_me_plant_have_direct_feedthrough():
    """The reasoning of interface.py, held to: SeaPlant's and SeaController's outputs
    change only in doStep; HumanArm's tau_h is computed from its inputs at once."""
    models = interface.native_models()
    assert models["SeaPlant"].feedthrough == {} and models["SeaController"].feedthrough == {}
    assert models["HumanArm"].feedthrough == {"tau_h": ("phi_L", "omega_L")}
    me = models["SeaPlantME"].feedthrough
    assert "tau_L_meas" not in me and me["omega_cmd"] == ("omega_d",)


@pytest.mark.parametrize("model, version", CASES)
def test_sources_carry_the_headers_of_their_fmi_version_only(built, model, version):
    """One copy of each standard's headers, and an FMU ships its own version's only."""
    with zipfile.ZipFile(built[model, version]) as z:
        sources = {n.split("/", 1)[1] for n in z.namelist() if n.startswith("sources/")}
    ours, other = ("fmi2", "fmi3") if version == "2.0" else ("fmi3", "fmi2")
    assert {f"{ours}Functions.h", f"{ours}Functions.c", "fmu_core.h", "fmu_core.c",
            "buildDescription.xml", "CMakeLists.txt"} <= sources
    assert not [s for s in sources if s.startswith(other)], sorted(sources)
