"""What a tool user finds inside every FMU beside the binary: its documentation and icon.

:func:`documentation` gives the archive members one call of each builder adds
(:mod:`sea_fmu.fmu.build` for the pythonfmu FMUs, :mod:`sea_fmu.fmu.builder` for the
native ones, FMI 2.0 and 3.0, co-simulation and model exchange):

* ``documentation/index.html``, the entry point both standards name (FMI 2.0 section
  2.4, FMI 3.0 section 2.5): what the model does (its row's description), the FMI
  version, interfaces and implementation, the default experiment, its equations (and,
  for a native build, the leading comment of each C file its row compiles, which says
  where the C differs from the Python reference, e.g. the noise generator), and
  a table of every variable of its ``modelDescription.xml`` (name, value reference,
  causality, variability, type, unit, range, default, description);
* the icon: ``model.png`` at the archive root (FMI 2.0 section 2.4) or
  ``terminalsAndIcons/icon.png`` (FMI 3.0 section 2.5.3), a small PNG written here with
  ``zlib`` and ``struct`` (no plotting library, no timestamp: the same model gives the
  same bytes, so rebuilds stay byte-identical).

Everything comes from :mod:`sea_fmu.core.interface` (the table, description, default
experiment, interfaces) and from the docstrings of the core modules that implement
the model (:data:`EQUATIONS`: which module's text holds which model's equations, read
from the source files with :mod:`ast`, so ``python -OO`` gives the same pages). Nothing
about a variable is typed in here.
"""

from __future__ import annotations

import ast
import html
import re
import struct
import threading
import zlib
from collections.abc import Mapping
from pathlib import Path

import sea_fmu
from sea_fmu.core import interface
from sea_fmu.core.errors import SeaFmuError

__all__ = ["DocumentationError", "EQUATIONS", "IMPLEMENTATIONS", "documentation",
           "index_html", "icon_png", "icon_member", "value_range", "equations_text",
           "c_comment"]


class DocumentationError(SeaFmuError, ValueError):
    """A model's documentation cannot be made (no equations named for it, bad argument)."""


_PKG = Path(sea_fmu.__file__).resolve().parent

#: Model -> the (module file relative to ``sea_fmu/``, section) whose docstring text
#: holds its equations; section ``None`` is the docstring up to its first titled
#: section, a title the text under that title.
EQUATIONS: dict[str, tuple[tuple[str, str | None], ...]] = {
    "SeaPlant": (("core/plant.py", "Equations"), ("core/model.py", None)),
    "SeaPlantME": (("core/plant.py", "Equations"), ("core/model.py", None)),
    "SeaController": (("core/controller.py", None), ("core/synthesis.py", None),
                      ("core/synthesis.py", "Input delay"), ("core/impedance.py", None)),
    "HumanArm": (("core/human.py", None),),
    "SeaPlantBridge": (("hil/bridge.py", None), ("core/plant.py", "Equations")),
    "SignalSource": (("core/sources.py", None),),
}

#: How an FMU is implemented, as its documentation says it.
IMPLEMENTATIONS = {
    "pythonfmu": "pythonfmu: the model's Python code runs inside the host's Python "
                 "(resources/requirements.txt names what that Python needs: numpy, "
                 "scipy); a host without Python must load libpython first",
    "native": "native C: the binary needs no Python; its sources are in sources/",
}
_INTERFACES = {"cs": "Co-Simulation", "me": "Model Exchange"}


# ---------------------------------------------------------------------------- equations
#: ``ast.parse`` is not safe in concurrent threads on CPython 3.11 (FMUs are built in threads:
#: "SystemError: AST constructor recursion depth mismatch"), so every parse takes its turn.
_AST_LOCK = threading.Lock()


def parse_source(source: str, filename: str = "<unknown>") -> ast.Module:
    """``ast.parse(source, filename)``, one thread at a time (see ``_AST_LOCK``)."""
    with _AST_LOCK:
        return ast.parse(source, filename=filename)


def _docstring(rel: str) -> str:
    path = _PKG / rel
    try:
        text = ast.get_docstring(parse_source(path.read_text(encoding="utf-8"), str(path)),
                                 clean=True)
    except (OSError, SyntaxError) as exc:
        raise DocumentationError(f"cannot read the docstring of {path}: {exc}") from None
    if not text:
        raise DocumentationError(f"{path} has no module docstring to take equations from")
    return text


def _sections(text: str) -> dict[str | None, str]:
    """numpydoc sections of ``text``: title -> body; ``None`` -> the text before them."""
    lines = text.splitlines()
    out: dict[str | None, list[str]] = {None: []}
    title = None
    i = 0
    while i < len(lines):
        if (i + 1 < len(lines) and lines[i].strip() and set(lines[i + 1].strip()) == {"-"}
                and len(lines[i + 1].strip()) >= len(lines[i].strip())):
            title = lines[i].strip()
            out[title] = []
            i += 2
            continue
        out[title].append(lines[i])
        i += 1
    return {k: "\n".join(v).strip("\n") for k, v in out.items()}


def equations_text(name: str) -> list[tuple[str, str]]:
    """(``module — section``, text) of each part of :data:`EQUATIONS` for model ``name``.

    Raises
    ------
    DocumentationError
        If ``name`` has no entry, or a module or section named there does not exist.
    """
    if name not in EQUATIONS:
        raise DocumentationError(f"{name}: no equations named for this model in "
                                 "sea_fmu.fmu.docs.EQUATIONS (add the core module whose "
                                 "docstring holds them)")
    parts = []
    for rel, section in EQUATIONS[name]:
        sections = _sections(_docstring(rel))
        if section not in sections:
            raise DocumentationError(f"{name}: sea_fmu/{rel} has no docstring section "
                                     f"{section!r}")
        module = "sea_fmu." + rel.removesuffix(".py").replace("/", ".")
        parts.append((module + (f" ({section})" if section else ""), sections[section]))
    return parts


#: Where a model's C files are when its row names no folder (sea_fmu.fmu.builder's roles).
_C_FOLDERS = ("fmu/c/model", "hil/c")


def c_comment(source: str, c: interface.NativeC) -> str:
    """The leading ``/* ... */`` comment of the C file ``source`` of a native row ``c``,
    without its `` * `` margins.

    Raises
    ------
    DocumentationError
        If the file is not found or does not start with a comment.
    """
    folders = [Path(c.source_dir)] if c.source_dir else [_PKG / f for f in _C_FOLDERS]
    found = [f / source for f in folders if (f / source).is_file()]
    if not found:
        raise DocumentationError(f"C source {source!r} not found in "
                                 + ", ".join(str(f) for f in folders))
    text = found[0].read_text(encoding="utf-8").lstrip()
    if not text.startswith("/*") or "*/" not in text:
        raise DocumentationError(f"{found[0]} does not start with a /* comment */")
    lines = text[2:text.index("*/")].splitlines()
    return "\n".join(re.sub(r"^ ?\* ?", "", line) for line in lines).strip("\n")


# ---------------------------------------------------------------------------- ranges
_NUM = r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?"


def value_range(v: interface.Variable) -> str:
    """The values ``v`` may take, as its row states them ("" where it states none).

    Booleans are ``false, true``; an ``Integer`` whose description lists its codes
    (``"Load mode: 0 fixed ..., 1 ..., 2 ..."``) the codes; bounds written in the
    description (``"0 to 0.05"``, ``"1..65535"``, ``">= 0"``, ``"> 0"``, ``"non-negative"``)
    as written. The FMUs declare no ``min``/``max``: the model checks its values when it
    initialises and refuses others by name.
    """
    text = v.description.rpartition(" [")[0] or v.description
    if v.type == "Boolean":
        return "false, true"
    if v.type == "String":
        return ""
    m = re.search(rf"({_NUM})\s*(?:to|\.\.)\s*({_NUM})", text)
    if m:
        return f"{m.group(1)} to {m.group(2)}"
    m = re.search(rf"(>=|>|<=|<)\s*({_NUM})", text)
    if m:
        return f"{m.group(1).replace('>=', '≥').replace('<=', '≤')} {m.group(2)}"
    if "non-negative" in text:
        return "≥ 0"
    if v.type == "Integer" and ":" in text and "bit" not in text:
        codes = []
        for m in re.finditer(r"(?:: |, )(\d+)(?: or (\d+))? (?=\S)", text):
            codes += [c for c in m.groups() if c is not None]
        if len(codes) >= 2:
            return ", ".join(codes)
    return ""


# ---------------------------------------------------------------------------- the page
def _fmt_start(v: interface.Variable, start) -> str:
    if start is None:
        return "(calculated)"
    if v.type == "Boolean":
        return "true" if start else "false"
    if v.type == "Real":
        return f"{float(start):.16g}"
    if v.type == "Integer":
        return str(int(start))
    return repr(str(start))


def _rows(model: interface.Model, fmi_version: str, starts: Mapping) -> list[tuple]:
    rows = []
    for vr, v in enumerate(model.table):
        type_ = {"Real": "Float64", "Integer": "Int32"}.get(v.type, v.type) \
            if fmi_version == "3.0" else v.type
        rows.append((v.name, vr, v.causality, v.variability, type_, v.unit or "",
                     value_range(v), _fmt_start(v, starts.get(v.name, v.start)),
                     v.description))
    if fmi_version == "3.0":  # the independent variable FMI 3.0 requires (sea_fmu.fmu.builder)
        rows.append(("time", len(model.table), "independent", "continuous", "Float64", "s",
                     "", "", "Simulation time [s]"))
    return rows


_STYLE = ("body{font-family:sans-serif;max-width:72em;margin:1em auto;padding:0 1em}"
          "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 6px;"
          "text-align:left;vertical-align:top}th{background:#eee}pre{background:#f6f6f6;"
          "padding:.5em;overflow-x:auto}code{font-size:95%}")


def index_html(name: str, fmi_version: str, interfaces: tuple[str, ...], implementation: str,
               *, model: interface.Model | None = None,
               starts: Mapping[str, object] | None = None) -> str:
    """``documentation/index.html`` of the FMU ``name`` (see the module docstring).

    Parameters
    ----------
    name : str
        A model of :data:`sea_fmu.core.interface.MODELS` or ``NATIVE_ONLY``.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    interfaces : tuple of str
        ``"cs"`` and/or ``"me"``.
    implementation : str
        A key of :data:`IMPLEMENTATIONS`.
    model : Model, optional
        The row (default: the interface's row of ``name``; a test passes a changed copy).
    starts : mapping, optional
        Start values this build compiles in instead of the table's (native builds with
        settings, or the scenario copies of an SSP export).

    Raises
    ------
    DocumentationError
        Unknown model, version, interface or implementation; no equations for the model.
    """
    if model is None:
        models = {**interface.MODELS, **interface.NATIVE_ONLY}
        if name not in models:
            raise DocumentationError(f"unknown FMU {name!r}; known: {', '.join(models)}")
        model = models[name]
    if fmi_version not in ("2.0", "3.0"):
        raise DocumentationError(f"{name}: unknown FMI version {fmi_version!r}")
    bad = [i for i in interfaces if i not in _INTERFACES]
    if bad or not interfaces:
        raise DocumentationError(f"{name}: interfaces must be 'cs' and/or 'me', got "
                                 f"{interfaces!r}")
    if implementation not in IMPLEMENTATIONS:
        raise DocumentationError(f"{name}: unknown implementation {implementation!r}")
    starts = dict(starts or {})
    e = html.escape
    stop, step = model.experiment
    icon = icon_member(fmi_version)
    kinds = " and ".join(_INTERFACES[i] for i in interfaces)
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           f"<title>{e(name)}</title>", f"<style>{_STYLE}</style>", "</head>", "<body>",
           f'<h1><img src="../{icon}" alt="" width="64" height="64" '
           f'style="vertical-align:middle"> {e(name)}</h1>',
           f"<p>{e(model.description)}.</p>",
           "<table>",
           f"<tr><th>FMI version</th><td>{e(fmi_version)}</td></tr>",
           f"<tr><th>Interfaces</th><td>{e(kinds)}</td></tr>",
           f"<tr><th>Implementation</th><td>{e(IMPLEMENTATIONS[implementation])}</td></tr>",
           f"<tr><th>Generated by</th><td>sea-fmu {e(sea_fmu.__version__)} "
           "(sea_fmu.fmu.docs, from sea_fmu/core/interface.py)</td></tr>",
           f"<tr><th>Default experiment</th><td>start 0 s, stop {stop:g} s, step "
           f"{float(starts.get('Ts', step)) if name == 'SeaController' else step:g} s"
           "</td></tr>",
           f"<tr><th>Capabilities</th><td>{e(_capabilities(model))}</td></tr>",
           "</table>", "<h2>Equations</h2>"]
    if name in EQUATIONS or implementation != "native" or model.c is None:
        for title, text in equations_text(name):
            out += [f"<h3>{e(title)}</h3>", f"<pre>{e(text)}</pre>"]
    else:  # a model that is one C file and its row: its equations are in that file
        out.append("<p>This model has no Python core module: its equations are in the "
                   "leading comment of its C file, below.</p>")
    if implementation == "native" and model.c is not None:
        out += ["<h2>The C implementation</h2>", "<p>The leading comment of each C file "
                "compiled for this model (all of them are in <code>sources/</code>).</p>"]
        for source in model.c.sources:
            out += [f"<h3>{e(source)}</h3>", f"<pre>{e(c_comment(source, model.c))}</pre>"]
    if model.feedthrough:
        out += ["<h2>Direct feedthrough</h2>", "<ul>"]
        out += [f"<li><code>{e(k)}</code> depends on <code>{e(', '.join(d))}</code> at the "
                "same instant</li>" for k, d in model.feedthrough.items()]
        out += ["</ul>"]
    else:
        out.append("<p>No output depends on an input at the same instant: outputs change "
                   "only in a step (or at events).</p>")
    out += ["<h2>Variables</h2>",
            "<p>The value reference is the row of the interface table; the tables are "
            "append-only. The range is what the model accepts as its description states "
            "it; values outside are refused by name when the FMU initialises.</p>",
            '<table id="variables">',
            "<tr><th>name</th><th>vr</th><th>causality</th><th>variability</th><th>type</th>"
            "<th>unit</th><th>range</th><th>default</th><th>description</th></tr>"]
    for row in _rows(model, fmi_version, starts):
        cells = [f"<td><code>{e(str(row[0]))}</code></td>"]
        cells += [f"<td>{e(str(c))}</td>" for c in row[1:]]
        out.append('<tr class="variable">' + "".join(cells) + "</tr>")
    out += ["</table>", "<h2>Units</h2>", "<table>", "<tr><th>unit</th><th>SI base units</th>"
            "</tr>"]
    for unit in _units(model):
        base = " ".join(f"{k}^{x}" for k, x in interface.UNITS.get(unit, {}).items()) or "1"
        out.append(f"<tr><td>{e(unit)}</td><td>{e(base)}</td></tr>")
    out += ["</table>", "</body>", "</html>", ""]
    return "\n".join(out)


def _units(model: interface.Model) -> list[str]:
    return list(dict.fromkeys(v.unit for v in model.table if v.unit))


def _capabilities(model: interface.Model) -> str:
    caps = model.capabilities()
    return ", ".join(f"{k} {'true' if v else 'false'}" for k, v in caps.items())


# ---------------------------------------------------------------------------- the icon
#: 5x7 glyphs of the capitals in the models' names (rows top to bottom, 5 bits each).
_GLYPHS = {
    "A": (14, 17, 17, 31, 17, 17, 17), "B": (30, 17, 17, 30, 17, 17, 30),
    "C": (14, 17, 16, 16, 16, 17, 14), "E": (31, 16, 16, 30, 16, 16, 31),
    "H": (17, 17, 17, 31, 17, 17, 17), "M": (17, 27, 21, 21, 17, 17, 17),
    "P": (30, 17, 17, 30, 16, 16, 16), "S": (15, 16, 16, 14, 1, 1, 30),
}
_BOX = (31, 17, 17, 17, 17, 17, 31)
ICON_SIZE = 64


def _initials(name: str) -> str:
    return "".join(c for c in name if c.isupper())[:4] or name[:1].upper()


def icon_png(name: str) -> bytes:
    """A 64 x 64 RGB PNG for the model ``name``: its capitals (``SeaPlant`` -> ``SP``) above
    a cable spring, on a colour taken from the name (a digest, so always the same)."""
    size = ICON_SIZE
    hue = zlib.crc32(name.encode())
    bg = (40 + hue % 120, 60 + (hue >> 8) % 120, 90 + (hue >> 16) % 120)
    px = [[bg] * size for _ in range(size)]
    white = (255, 255, 255)
    text = _initials(name)
    scale = 3 if len(text) <= 3 else 2
    width = len(text) * 6 * scale - scale
    x0, y0 = (size - width) // 2, 8
    for k, ch in enumerate(text):
        for r, bits in enumerate(_GLYPHS.get(ch, _BOX)):
            for c in range(5):
                if bits >> (4 - c) & 1:
                    for dy in range(scale):
                        for dx in range(scale):
                            px[y0 + r * scale + dy][x0 + k * 6 * scale + c * scale + dx] = white
    for x in range(6, size - 6):  # the spring: a zigzag between two anchors
        phase = (x - 6) % 8
        y = 46 + (phase if phase < 4 else 8 - phase) * 2 - 4
        for dy in (0, 1):
            px[y + dy][x] = white
    for y in range(38, 56):
        for x in (4, 5, size - 6, size - 5):
            px[y][x] = white
    raw = b"".join(b"\0" + bytes(v for p in row for v in p) for row in px)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 2,
                                                              0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def icon_member(fmi_version: str) -> str:
    """Where the icon goes in the archive: FMI 2.0 ``model.png``, FMI 3.0
    ``terminalsAndIcons/icon.png``."""
    return "terminalsAndIcons/icon.png" if fmi_version == "3.0" else "model.png"


def documentation(name: str, fmi_version: str, interfaces: tuple[str, ...],
                  implementation: str, *, model: interface.Model | None = None,
                  starts: Mapping[str, object] | None = None) -> dict[str, bytes]:
    """The archive members that document FMU ``name``: ``documentation/index.html`` and
    the icon (:func:`icon_member`). Arguments as for :func:`index_html`."""
    page = index_html(name, fmi_version, interfaces, implementation, model=model,
                      starts=starts)
    return {"documentation/index.html": page.encode("utf-8"),
            icon_member(fmi_version): icon_png(name)}
