"""The generated references: ``docs/cli.md`` from the typer app, ``docs/scenario_format.md``
from the scenario schema.

Both are written from the code itself, so they cannot drift from it: the CLI
reference walks the click command tree that typer builds (``typer.main.get_command``,
each command's ``params`` with their help, type, default and range), the scenario
reference walks the pydantic models' JSON schema (``model_json_schema``: every
section and field with its type, default, constraints and description).
``tests/cli/test_reference_docs.py`` fails when a committed file differs from what this
module generates. Regenerate both with::

    python -m sea_fmu.cli.reference

from the repository root (``--check`` only compares, exit 1 naming the stale files.)
"""

from __future__ import annotations

import json
import re
import sys
from enum import Enum
from pathlib import Path, PurePath
from typing import Any

#: The generated files, relative to the repository root, and what writes each.
DOCS = {"docs/cli.md": "cli_reference", "docs/scenario_format.md": "scenario_reference"}
REGENERATE = "python -m sea_fmu.cli.reference"


def _header(title: str, source: str) -> str:
    return (f"# {title}\n\nGenerated from {source} by `{REGENERATE}`; do not edit by hand "
            f"(`tests/cli/test_reference_docs.py` fails when this file is stale).\n")


def _md(text: str) -> str:
    """reST text as one Markdown line: roles and double backticks become code spans."""
    text = " ".join(text.split()).replace("``", "`")
    return re.sub(r":\w+:`~?\.?([^`]+)`", r"`\1`", text)


def _cell(text: Any) -> str:
    """Text for one Markdown table cell: one line, pipes escaped."""
    return " ".join(str(text).split()).replace("|", "\\|")


# --------------------------------------------------------------------------- the CLI


def _default(param) -> str:
    if param.required:
        return "required"
    value = param.default
    if callable(value):
        return "computed"
    if value is None or value == () or value == []:
        return "—"
    if getattr(param, "is_flag", False) and param.secondary_opts:
        return f"`{param.opts[0] if value else param.secondary_opts[0]}`"
    if isinstance(value, Enum):
        value = value.value
    if isinstance(value, PurePath):
        value = str(value)
    return f"`{value}`"


def _type(param, ctx) -> str:
    label = param.display_type(ctx).strip("<>")
    if getattr(param, "is_flag", False):
        return "flag"
    lo, hi = getattr(param, "min", None), getattr(param, "max", None)
    if lo is not None or hi is not None:
        base = label.replace(" range", "")
        bounds = " to ".join(str(b) for b in (lo, hi) if b is not None)
        if lo is not None and hi is None:
            bounds = f">= {lo}"
        elif hi is not None and lo is None:
            bounds = f"<= {hi}"
        label = f"{base} ({bounds})"
    if param.multiple:
        label = label.removeprefix("list[").removesuffix("]") + ", repeatable"
    return label


def option_names(param) -> str:
    """``--port, -p`` (aliases) or ``--realtime/--fast`` (a flag and its negation)."""
    names = ", ".join(param.opts)
    return names + "".join(f"/{o}" for o in param.secondary_opts)


def _decl(param) -> str:
    if param.param_type_name == "argument":
        name = (param.metavar or param.name).upper()
        return f"`{name}`" + (" ..." if param.nargs == -1 else "")
    opts = option_names(param)
    metavar = param.metavar
    if not getattr(param, "is_flag", False):
        metavar = metavar or param.display_type(None).strip("<>").upper().replace(" RANGE", "")
        return f"`{opts} {metavar}`"
    return f"`{opts}`"


def _commands(group, ctx):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        if cmd is None or cmd.hidden:
            continue
        sub = type(ctx)(cmd, info_name=name, parent=ctx)
        yield name, cmd, sub
        if hasattr(cmd, "list_commands"):
            yield from _commands(cmd, sub)


def cli_reference() -> str:
    """The whole of ``docs/cli.md``, from the typer app of :mod:`sea_fmu.cli.app`."""
    import typer

    from sea_fmu.cli.app import app

    root = typer.main.get_command(app)
    ctx = root.context_class(root, info_name="sea-fmu")
    commands = list(_commands(root, ctx))
    out = [_header("sea-fmu command-line reference", "the typer app in `sea_fmu/cli/`"),
           _cell(root.help or ""), "",
           "Every command takes `--help`; `sea-fmu --version` prints the version. Exit codes: "
           "0 ok, 1 the simulation failed, 2 bad input (every problem listed, no traceback), "
           "130/143 interrupted by Ctrl-C/SIGTERM.", "",
           "| command | what it does |", "|---|---|"]
    for name, cmd, _ in commands:
        out.append(f"| [`{ctx.command_path} {name}`](#{name}) | "
                   f"{_cell(cmd.get_short_help_str(limit=200))} |")
    for name, cmd, sub in commands:
        pieces = " ".join(cmd.collect_usage_pieces(sub))
        out += ["", f'<a id="{name}"></a>', "", f"## `{sub.command_path}`", "",
                f"    {sub.command_path} {pieces}", "", (cmd.help or "").strip()]
        params = [p for p in cmd.params if not getattr(p, "hidden", False)]
        if params:
            out += ["", "| argument / option | type | default | description |",
                    "|---|---|---|---|"]
            for p in params:
                out.append(f"| {_decl(p)} | {_cell(_type(p, sub))} | {_cell(_default(p))} | "
                           f"{_cell(getattr(p, 'help', None) or '')} |")
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------ the scenario format

_CONSTRAINTS = (("exclusiveMinimum", "> {}"), ("gt", "> {}"), ("minimum", ">= {}"),
                ("ge", ">= {}"), ("exclusiveMaximum", "< {}"), ("lt", "< {}"),
                ("maximum", "<= {}"), ("le", "<= {}"), ("minLength", "length >= {}"),
                ("maxLength", "length <= {}"), ("minItems", "items >= {}"),
                ("maxItems", "items <= {}"), ("minProperties", "entries >= {}"),
                ("maxProperties", "entries <= {}"), ("pattern", "matches `{}`"))


class _Schema:
    """One JSON schema with its ``$defs``, and the section title of each definition."""

    def __init__(self, schema: dict, titles: dict[str, str]):
        self.schema, self.defs, self.titles = schema, schema.get("$defs", {}), titles

    @staticmethod
    def anchor(title: str) -> str:
        return "".join(c if c.isalnum() else "-" for c in title.lower()).strip("-")

    def ref(self, ref: str) -> str:
        name = ref.rsplit("/", 1)[-1]
        title = self.titles.get(name, name)
        return f"[{title}](#{self.anchor(title)})"

    def type(self, s: dict) -> str:
        if "$ref" in s:
            return self.ref(s["$ref"])
        if "const" in s:
            return f"`{json.dumps(s['const'])}`"
        if "enum" in s:
            return "one of " + ", ".join(f"`{json.dumps(v)}`" for v in s["enum"])
        if "discriminator" in s:
            key = s["discriminator"]["propertyName"]
            kinds = ", ".join(self.ref(r) for r in s["discriminator"]["mapping"].values())
            return f"one of (by `{key}`) {kinds}"
        for key in ("anyOf", "oneOf"):
            if key in s:
                alts = [a for a in s[key] if a.get("type") != "null"]
                text = " or ".join(self.type(a) + self._constraints(a, "; ") for a in alts)
                return text + (", or null" if len(alts) < len(s[key]) else "")
        kind = s.get("type")
        if kind == "array":
            return f"list of {self.type(s.get('items', {}))}" if s.get("items") else "list"
        if kind == "object":
            extra = s.get("additionalProperties")
            if isinstance(extra, dict) and extra:
                return f"map of name to {self.type(extra)}"
            return "map of name to any value"
        return {"number": "number", "integer": "integer", "string": "string",
                "boolean": "boolean", None: "any value"}.get(kind, str(kind))

    @staticmethod
    def _constraints(s: dict, sep: str = ", ") -> str:
        parts = [fmt.format(s[k]) for k, fmt in _CONSTRAINTS if k in s]
        return f" ({', '.join(parts)})" if parts and sep == "; " else ", ".join(parts)

    def constraints(self, s: dict) -> str:
        if "anyOf" in s:  # the constraints of an optional value are shown with its type
            return ""
        text = self._constraints(s)
        return text

    def section(self, title: str, s: dict, level: int = 2) -> list[str]:
        out = ["", f"{'#' * level} {title}", ""]
        if s.get("description"):
            out += [_md(s["description"]), ""]
        required = set(s.get("required", ()))
        out += ["| field | type | default | constraints | description |",
                "|---|---|---|---|---|"]
        for name, f in s.get("properties", {}).items():
            default = ("required" if name in required
                       else f"`{json.dumps(f['default'])}`" if "default" in f else "—")
            out.append(f"| `{name}` | {_cell(self.type(f))} | {_cell(default)} | "
                       f"{_cell(self.constraints(f))} | {_cell(f.get('description', ''))} |")
        return out


def _def_titles(defs: dict) -> dict[str, str]:
    titles = {}
    for name, s in defs.items():
        kind = s.get("properties", {}).get("kind", {}).get("const")
        if "__metrics__" in name and kind:
            titles[name] = f"metric {kind}"
        elif name.endswith("Spec") and kind and "Variation" not in name:
            titles[name] = f"source {kind}"
        elif name.endswith("Variation") and kind:
            titles[name] = f"sweep variation {kind}"
        else:
            titles[name] = name
    return titles


def _prose(doc: str) -> tuple[list[str], list[str]]:
    """A module docstring's ``::`` example block (unindented) and the Markdown paragraphs
    after it (reST roles and double backticks turned into Markdown code)."""
    _, _, rest = doc.partition("::\n\n")
    block, _, after = rest.partition("\n\n")
    while after.startswith("    "):  # a blank line inside the example
        more, _, after = after.partition("\n\n")
        block += "\n\n" + more
    example = [line[4:] for line in block.splitlines()]
    return example, [_md(para) for para in after.strip().split("\n\n")]


def scenario_reference() -> str:
    """The whole of ``docs/scenario_format.md``, from :mod:`sea_fmu.cosim.scenario.schema`
    and the ``sweep:`` section's models (:mod:`sea_fmu.sweep.spec`)."""
    from sea_fmu.cosim.scenario import __doc__ as package_doc
    from sea_fmu.cosim.scenario.schema import Scenario
    from sea_fmu.sweep.spec import SweepSection
    from sea_fmu.sweep.spec import __doc__ as sweep_doc

    scen = Scenario.model_json_schema(mode="validation")
    sweep = SweepSection.model_json_schema(mode="validation")
    defs = {**scen.get("$defs", {}), **sweep.get("$defs", {})}
    schema = _Schema({"$defs": defs}, _def_titles(defs))
    example, notes = _prose(package_doc)
    sweep_example, sweep_notes = _prose(sweep_doc)
    out = [_header("Scenario file format",
                   "`sea_fmu/cosim/scenario/schema.py` and `sea_fmu/sweep/spec.py`"),
           "A scenario is a YAML file read with `yaml.safe_load` semantics; every section "
           "below refuses unknown fields, and types are strict (an integer is accepted where "
           "a number is expected, nothing else is coerced). Every problem is reported at "
           "once as `file:line: path.to.field: message`; `sea-fmu validate` checks a file "
           "without running it. An example (from `sea_fmu/cosim/scenario/__init__.py`):", "",
           "```yaml", *example, "```", ""]
    out += [p for n in notes for p in (n, "")][:-1]
    out += schema.section("Scenario (the top level)", scen)
    order = sorted(defs, key=lambda n: (schema.titles[n].startswith(("source", "metric",
                                                                     "sweep")),
                                        schema.titles[n]))
    for name in order:
        if name in sweep.get("$defs", {}):
            continue
        out += schema.section(schema.titles[name], defs[name])
    out += ["", "## The `sweep:` section", "",
            "Read by `sea-fmu sweep` (a run ignores it), from `sea_fmu/sweep/spec.py`:", "",
            "```yaml", *sweep_example, "```", ""]
    out += [p for n in sweep_notes for p in (n, "")][:-1]
    out += schema.section("SweepSection", sweep, level=3)[1:]
    for name in order:
        if name in sweep.get("$defs", {}):
            out += schema.section(schema.titles[name], defs[name], level=3)
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------ entry point


def stale(root: Path) -> list[str]:
    """The generated files under ``root`` that differ from what the code generates."""
    return [rel for rel, fn in DOCS.items()
            if not (root / rel).is_file() or (root / rel).read_text() != globals()[fn]()]


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` compare) the generated references; 0 ok, 1 stale."""
    argv = sys.argv[1:] if argv is None else argv
    root = Path.cwd()
    if "--check" in argv:
        bad = stale(root)
        for rel in bad:
            print(f"{rel} is stale: regenerate with {REGENERATE}", file=sys.stderr)
        return 1 if bad else 0
    for rel, fn in DOCS.items():
        (root / rel).write_text(globals()[fn]())
        print(f"wrote {rel}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
