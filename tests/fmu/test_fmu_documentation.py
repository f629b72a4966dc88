"""Every FMU carries documentation/index.html and its icon, generated from interface.py.

The FMUs are those of ``sea-fmu build`` (and ``sea-fmu build SeaPlantBridge SignalSource``,
the pythonfmu FMUs it does not build by default) and ``sea-fmu build --native --fmi both``, run
as a user runs them (the CLI in a subprocess, the per-version cache: built if stale).
Each page must list exactly the variables of the FMU's own ``modelDescription.xml``
with the same causality, variability, unit, start and description, and the icon must
be a PNG a decoder reads, where the FMU's FMI version puts it.
"""

from __future__ import annotations

import html
import os
import struct
import subprocess
import sys
import zipfile
import zlib
from dataclasses import replace
from html.parser import HTMLParser
from xml.etree import ElementTree as ET

import pytest

from sea_fmu.core import interface
from sea_fmu.fmu import docs

pytestmark = pytest.mark.slow

NATIVE_CS = [n for n, m in interface.MODELS.items() if m.c is not None and "cs" in m.c.interfaces]
EXTRA_PYTHONFMU = [n for n in interface.MODELS if n not in interface.DEFAULT_BUILD]
EXPECTED = ([("pythonfmu", n) for n in interface.MODELS]
            + [("native", n) for n in NATIVE_CS]
            + [("native", f"{n} (FMI 3.0)") for n in NATIVE_CS]
            + [("native", f"{n} (FMI {v} ME)") for n in interface.NATIVE_ONLY
               for v in ("2.0", "3.0")])


def _build(*args: str) -> dict[str, str]:
    # a native build of every model compiles ~20 files per FMU on a loaded machine: no
    # timeout (the suite's own limit applies), the exit code and output are checked
    run = subprocess.run([sys.executable, "-m", "sea_fmu.cli", "build", *args],
                         capture_output=True, text=True, env={**os.environ})
    assert run.returncode == 0, run.stderr
    labels = {}
    for line in run.stdout.splitlines():
        label, sep, path = line.rpartition(": ")
        if sep and path.endswith(".fmu"):
            labels[label] = path
    return labels


@pytest.fixture(scope="module")
def built() -> dict[tuple[str, str], str]:
    out = {("pythonfmu", k): v for k, v in _build().items()}
    out.update({("pythonfmu", k): v for k, v in _build(*EXTRA_PYTHONFMU).items()})
    out.update({("native", k): v for k, v in _build("--native", "--fmi", "both").items()})
    return out


class _Table(HTMLParser):
    """The rows of ``<table id="variables">``: a list of lists of cell texts."""

    def __init__(self):
        super().__init__()
        self.rows: list[list[str]] = []
        self._in = self._cell = False
        self.images: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs.get("src", ""))
        if tag == "table" and attrs.get("id") == "variables":
            self._in = True
        elif self._in and tag == "tr" and attrs.get("class") == "variable":
            self.rows.append([])
        elif self._in and tag == "td" and self.rows:
            self._cell = True
            self.rows[-1].append("")

    def handle_endtag(self, tag):
        if tag == "table":
            self._in = False
        if tag == "td":
            self._cell = False

    def handle_data(self, data):
        if self._cell:
            self.rows[-1][-1] += data


COLUMNS = ("name", "vr", "causality", "variability", "type", "unit", "range", "default",
           "description")


def _page_rows(html_text: str) -> tuple[dict[str, dict[str, str]], list[str]]:
    parser = _Table()
    parser.feed(html_text)
    rows = {}
    for cells in parser.rows:
        assert len(cells) == len(COLUMNS), cells
        rows[cells[0]] = dict(zip(COLUMNS, cells))
    assert len(rows) == len(parser.rows), "a variable is listed twice"
    return rows, parser.images


def _md_variables(xml: bytes) -> tuple[str, dict[str, dict[str, str]]]:
    """FMI version and name -> {causality, variability, description, unit, start, vr}."""
    root = ET.fromstring(xml)
    version = root.get("fmiVersion")
    out = {}
    if version == "2.0":
        for sv in root.find("ModelVariables"):
            typ = sv[0]
            out[sv.get("name")] = {"vr": sv.get("valueReference"), "type": typ.tag,
                                   "causality": sv.get("causality", "local"),
                                   "variability": sv.get("variability", "continuous"),
                                   "description": sv.get("description", ""),
                                   "unit": typ.get("unit", ""), "start": typ.get("start")}
    else:
        for v in root.find("ModelVariables"):
            start = v.get("start")
            if v.tag == "String":
                start = v.find("Start").get("value")
            out[v.get("name")] = {"vr": v.get("valueReference"), "type": v.tag,
                                  "causality": v.get("causality", "local"),
                                  "variability": v.get("variability", "continuous"),
                                  "description": v.get("description", ""),
                                  "unit": v.get("unit", ""), "start": start}
    return version, out


def _same_start(page: str, md: str | None, typ: str) -> bool:
    if md is None:
        return page in ("(calculated)", "")
    if typ in ("Real", "Float64"):
        return float(page) == float(md)
    if typ == "String":
        return page == repr(md)
    return page == md


def check_png(data: bytes) -> tuple[int, int]:
    """Width and height of a PNG after checking its signature, every chunk's CRC, the
    header and that the image data inflates to exactly the rows the header announces."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG signature"
    pos, chunks, idat = 8, [], b""
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        assert crc == zlib.crc32(kind + body) & 0xFFFFFFFF, f"bad CRC in {kind!r}"
        chunks.append(kind)
        if kind == b"IDAT":
            idat += body
        pos += 12 + length
    assert chunks[0] == b"IHDR" and chunks[-1] == b"IEND" and b"IDAT" in chunks, chunks
    header = data[16:29]
    width, height, depth, colour = struct.unpack(">IIBB", header[:10])
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[colour]
    assert depth == 8
    assert len(zlib.decompress(idat)) == height * (1 + width * channels)
    return width, height


@pytest.mark.parametrize("key", EXPECTED, ids=[f"{k}:{n}" for k, n in EXPECTED])
def test_fmu_documents_every_variable_and_has_its_icon(built, key):
    assert key in built, f"{key} was not built; built: {sorted(built)}"
    with zipfile.ZipFile(built[key]) as z:
        names = set(z.namelist())
        version, variables = _md_variables(z.read("modelDescription.xml"))
        page = z.read("documentation/index.html").decode("utf-8")
        icon = docs.icon_member(version)
        other = docs.icon_member("2.0" if version == "3.0" else "3.0")
        assert icon in names and other not in names, sorted(names)
        width, height = check_png(z.read(icon))
    assert (width, height) == (docs.ICON_SIZE, docs.ICON_SIZE)
    rows, images = _page_rows(page)
    assert f"../{icon}" in images
    assert sorted(rows) == sorted(variables)
    for name, md in variables.items():
        row = rows[name]
        wrong = [f"{col}: page {row[col]!r}, modelDescription {md[col]!r}"
                 for col in ("vr", "causality", "variability", "unit", "description", "type")
                 if row[col] != md[col]]
        if not _same_start(row["default"], md["start"], md["type"]):
            wrong.append(f"default: page {row['default']!r}, modelDescription {md['start']!r}")
        assert not wrong, f"{key} {name}: " + "; ".join(wrong)
    assert f"FMI version</th><td>{version}<" in page


def test_page_is_generated_from_the_interface_table():
    """A changed description in a copy of the row changes the page there, and only there."""
    model = interface.MODELS["HumanArm"]
    vr, v = interface.variable("HumanArm", "K_h")
    changed_table = list(model.table)
    changed_table[vr] = replace(v, description="A changed arm stiffness text [N.m/rad]")
    changed = replace(model, table=tuple(changed_table))
    before = docs.index_html("HumanArm", "2.0", ("cs",), "native", model=model)
    after = docs.index_html("HumanArm", "2.0", ("cs",), "native", model=changed)
    assert before != after
    assert "A changed arm stiffness text [N.m/rad]" in after
    assert "A changed arm stiffness text" not in before
    assert _page_rows(after)[0]["K_h"]["description"] == "A changed arm stiffness text [N.m/rad]"
    assert before.replace(v.description, "A changed arm stiffness text [N.m/rad]") == after


def test_build_start_values_are_the_pages_defaults():
    """A native copy with start values (settings, SSP scenario copies) documents them."""
    page = docs.index_html("SeaController", "3.0", ("cs",), "native",
                           starts={"rho": 0.001, "mode": 1})
    rows = _page_rows(page)[0]
    assert float(rows["rho"]["default"]) == 0.001 and rows["mode"]["default"] == "1"


@pytest.mark.parametrize("name", [*interface.MODELS, *interface.NATIVE_ONLY])
def test_every_model_has_its_equations_from_the_core_docstrings(name):
    parts = docs.equations_text(name)
    assert parts and all(text.strip() for _, text in parts)
    page = docs.index_html(name, "2.0", ("cs",), "native")
    for _, text in parts:
        assert f"<pre>{html.escape(text)}</pre>" in page


@pytest.mark.parametrize("name, marker", [
    ("SeaPlant", "tau_L = r (T1 - T2)"),                     # plant.py, Equations
    ("SeaPlantME", "J_A domega_A/dt = tau_A - b_f omega_A - tau_L"),
    ("SeaController", "omega_d = sat(C1 r - C2 tau_meas)"),  # controller.py
    ("SeaController", "a p + b q = d_rho d_lk"),             # synthesis.py, paper Sec. III-A
    ("HumanArm", "K_h (phi_int - phi_L)"),                   # human.py
    ("SignalSource", "t_n = t0 + n h"),                      # sources.py
])
def test_equations_are_the_models(name, marker):
    assert any(marker in text for _, text in docs.equations_text(name))


def test_a_model_without_equations_is_refused_by_name():
    with pytest.raises(docs.DocumentationError, match=r"NoSuchModel.*EQUATIONS"):
        docs.equations_text("NoSuchModel")
    with pytest.raises(docs.DocumentationError, match="unknown FMU 'NoSuchModel'"):
        docs.index_html("NoSuchModel", "2.0", ("cs",), "native")
    with pytest.raises(docs.DocumentationError, match="FMI version '1.0'"):
        docs.index_html("SeaPlant", "1.0", ("cs",), "native")


@pytest.mark.parametrize("model, name, expected", [
    ("SeaPlant", "load_mode", "0, 1, 2"),       # "0 fixed ..., 1 prescribed ..., 2 free ..."
    ("SeaPlant", "slack", "0, 1, 2"),           # "0 both taut, 1 or 2 the slack side"
    ("SeaPlant", "T_d", "0 to 0.05"),
    ("SeaController", "structure", "0, 1"),     # "0 2-DOF H2 design, 1 PI"
    ("SeaController", "compensator", "false, true"),
    ("SeaController", "pade_order", "1 to 4"),
    ("SeaPlantBridge", "port", "1 to 65535"),   # "1..65535"
    ("SignalSource", "duration", "> 0"),
    ("SignalSource", "f0", "≥ 0"),
    ("SeaPlant", "seed", "≥ 0"),                # "non-negative"
    ("SeaPlant", "J_A", ""),                    # states none
    ("SeaPlantBridge", "rig_status", ""),       # a bit field, not codes
])
def test_value_range_is_what_the_description_states(model, name, expected):
    assert docs.value_range(interface.variable(model, name)[1]) == expected


def test_documentation_is_reproducible_and_icons_are_distinct():
    one = docs.documentation("SeaPlant", "3.0", ("cs",), "native")
    assert one == docs.documentation("SeaPlant", "3.0", ("cs",), "native")
    icons = {n: docs.icon_png(n) for n in [*interface.MODELS, *interface.NATIVE_ONLY]}
    assert len(set(icons.values())) == len(icons)
    for data in icons.values():
        assert check_png(data) == (docs.ICON_SIZE, docs.ICON_SIZE)


def test_native_rebuild_with_its_documentation_is_byte_identical(tmp_path):
    """The pages and icons carry no time or path: two forced builds give the same bytes
    (FMI 3.0 HumanArm; the pythonfmu rebuild is tests/fmu/test_fmus.py's)."""
    from sea_fmu.fmu.builder import build_fmu

    paths = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        paths.append(build_fmu("HumanArm", "3.0", tmp_path / folder / "HumanArm.fmu", {},
                               force=True))
    one, two = paths
    assert one.read_bytes() == two.read_bytes()
    with zipfile.ZipFile(one) as z:
        page = z.read("documentation/index.html").decode()
    assert str(tmp_path) not in page


def test_native_pages_carry_their_c_files_notes():
    """A native page adds the leading comment of each C file of its row (what differs from
    the Python reference); the pythonfmu page of the same model does not."""
    native = docs.index_html("SignalSource", "2.0", ("cs",), "native")
    python = docs.index_html("SignalSource", "2.0", ("cs",), "pythonfmu")
    assert "<h3>signal_source_fmu.c</h3>" in native and "splitmix64" in native
    assert "signal_source_fmu.c" not in python and "PCG64" in python
    c = interface.MODELS["SignalSource"].c
    with pytest.raises(docs.DocumentationError, match="'missing.c' not found"):
        docs.c_comment("missing.c", c)
