"""Where a problem is in a scenario file: YAML reading with a line map, and pydantic errors
turned into ``file:line: path: message``."""

from __future__ import annotations

import difflib
import re
import typing
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml
from pydantic import (
    BaseModel,
    ValidationError,
)

from sea_fmu.core.inputfile import TreeLimitError, check_tree
from sea_fmu.cosim import limits

from .schema import Scenario, ScenarioError

# ----------------------------------------------------------------------------- errors

def _models_in(annotation: Any, seen: list) -> None:
    """Every pydantic model reachable from a field annotation (unions, lists, dicts)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        if annotation not in seen:
            seen.append(annotation)
            for f in annotation.model_fields.values():
                _models_in(f.annotation, seen)
        return
    for arg in typing.get_args(annotation):
        _models_in(arg, seen)


def _all_fields() -> list[str]:
    """Every key the schema knows (for "did you mean" hints)."""
    models: list = []
    _models_in(Scenario, models)
    return sorted({a for m in models for name, f in m.model_fields.items()
                   for a in (name, f.alias) if a})


_ALL_FIELDS = _all_fields()


def fmt_loc(loc: Iterable) -> str:
    out = ""
    for item in loc:
        if isinstance(item, int):
            out += f"[{item}]"
        elif "." in str(item) or not str(item):
            out += f"[{str(item)!r}]"
        else:
            out += ("." if out else "") + str(item)
    return out or "(top level)"


def where(file: Path | None, lines: dict[tuple, int], loc: tuple) -> str:
    name = str(file) if file is not None else "<scenario>"
    loc = tuple(loc)
    while loc and loc not in lines:
        loc = loc[:-1]
    line = lines.get(loc)
    return f"{name}:{line}" if line else name


def clean_loc(loc: tuple, data: Any) -> tuple:
    """Drop pydantic's union/discriminator labels from ``loc`` by walking the raw data."""
    out = []
    cur = data
    for i, item in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(cur, dict) and item in cur:
            out.append(item)
            cur = cur[item]
        elif isinstance(cur, list) and isinstance(item, int) and 0 <= item < len(cur):
            out.append(item)
            cur = cur[item]
        elif isinstance(cur, dict) and cur.get("kind") == item:
            continue  # discriminator tag
        elif item == "from" or (last and isinstance(cur, dict) and isinstance(item, str)
                                and not item.startswith(("function-", "literal[", "union["))
                                and item not in ("float", "int", "str", "bool", "list")):
            out.append(item)  # a missing field
            cur = None
        else:
            continue  # a union member label
    return tuple(out)


def _shown(value: Any) -> str:
    """A short ``repr`` for a message (long numbers and strings are cut)."""
    if isinstance(value, dict | list):
        text = repr(value)
        return text if len(text) < 60 else type(value).__name__
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10 ** 40:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= 80 else text[:60] + "..." + text[-10:]


def message(err: dict) -> str:
    typ = err["type"]
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if typ == "extra_forbidden":
        key = str(err["loc"][-1])
        # a key the schema knows elsewhere (``order`` of coupling) is no typo of itself
        close = difflib.get_close_matches(key, [f for f in _ALL_FIELDS if f != key], n=1,
                                          cutoff=0.75)
        return f"unknown key {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
    if typ == "missing":
        return "required field is missing"
    if typ == "union_tag_invalid":
        ctx = err.get("ctx", {})
        return (f"unknown kind {ctx.get('tag')!r}; expected one of "
                f"{ctx.get('expected_tags')}")
    if typ == "union_tag_not_found":
        return "missing 'kind' (the type of this entry)"
    inp = err.get("input")
    if typ in ("float_type", "int_type", "string_type", "bool_type", "dict_type", "list_type",
               "model_type", "model_attributes_type", "literal_error", "float_parsing",
               "int_from_float", "too_short", "greater_than", "greater_than_equal",
               "less_than", "less_than_equal", "tuple_type"):
        shown = _shown(inp)
        return f"{msg[0].lower()}{msg[1:]} (got {shown})"
    return msg


def format_errors(exc: ValidationError, file: Path | None, lines: dict[tuple, int],
                   data: Any, prefix: tuple = ()) -> list[str]:
    grouped: dict[tuple, list[str]] = {}
    for err in exc.errors():
        loc = clean_loc(tuple(err["loc"]), data)
        msg = message(err)
        msgs = grouped.setdefault(loc, [])
        if msg not in msgs:
            msgs.append(msg)
    out = []
    for loc, msgs in grouped.items():
        path = fmt_loc(prefix + loc)
        out.append(f"{where(file, lines, loc)}: {path}: {'; or '.join(msgs)}")
    return out


# ----------------------------------------------------------------------------- YAML


def line_map(node: yaml.Node, path: tuple = (), out: dict | None = None,
              dups: list | None = None) -> dict[tuple, int]:
    """Map each path in the YAML node tree to its (1-based) line."""
    if out is None:
        out = {}
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen = set()
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
            if key in seen and dups is not None:
                dups.append((path + (key,), k.start_mark.line + 1))
            seen.add(key)
            out[path + (key,)] = k.start_mark.line + 1
            line_map(v, path + (key,), out, dups)
            out[path + (key,)] = k.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            line_map(v, path + (i,), out, dups)
    return out


#: libyaml's loader where PyYAML has it (about 6 times faster), else the Python one.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _node_children(n: yaml.Node) -> list:
    if isinstance(n, yaml.MappingNode):
        return [x for kv in n.value for x in kv]
    if isinstance(n, yaml.SequenceNode):
        return list(n.value)
    return []


def _check_node_graph(node: yaml.Node, name: str) -> None:
    """Refuse a node graph that expands to too many nodes, too deep, or into itself.

    ``yaml.compose`` shares the node of an anchor among its aliases and
    ``yaml.safe_load`` shares the constructed object, so neither costs more than
    the text; but validation and the line map walk the *expanded* tree, where
    nine aliases of nine aliases of ... make billions of nodes from 500 bytes.
    :func:`sea_fmu.core.inputfile.check_tree` (the walk every structured file
    gets) computes the expanded size and depth on the shared graph, without
    expanding it.
    """
    try:
        check_tree(node, _node_children, max_nodes=limits.MAX_YAML_NODES,
                   max_depth=limits.MAX_YAML_DEPTH)
    except TreeLimitError as exc:
        at = f"{name}:{exc.node.start_mark.line + 1}: (yaml)"
        why = {"nodes": f"the document expands to more than MAX_YAML_NODES = "
                        f"{limits.MAX_YAML_NODES} nodes (each alias counts as a copy of what "
                        f"it refers to)",
               "depth": f"nested deeper than MAX_YAML_DEPTH = {limits.MAX_YAML_DEPTH} levels "
                        f"(aliases included)",
               "cycle": "an alias refers to a node that contains it (a recursive structure)"}
        raise ScenarioError([f"{at}: {why[exc.kind]}"]) from None


def load_yaml(text: str, name: str) -> tuple[Any, yaml.Node | None]:
    """``(data, node)`` of a YAML document, within the limits of :mod:`.limits`."""
    if len(text) > limits.MAX_SCENARIO_BYTES:
        raise ScenarioError([f"{name}: larger than MAX_SCENARIO_BYTES = "
                             f"{limits.MAX_SCENARIO_BYTES} bytes"])
    loader = _LOADER(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, None
        _check_node_graph(node, name)
        return loader.construct_document(node), node
    except ScenarioError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark else ""
        problem = " ".join(str(exc.problem or exc).split())
        raise ScenarioError([f"{name}{line}: (yaml): {problem}"]) from None
    except yaml.YAMLError as exc:
        raise ScenarioError([f"{name}: (yaml): {exc}"]) from None
    except RecursionError:
        raise ScenarioError([f"{name}: (yaml): nested too deeply (the limit is "
                             f"MAX_YAML_DEPTH = {limits.MAX_YAML_DEPTH} levels)"]) from None
    except (ValueError, OverflowError) as exc:  # e.g. an integer of 5000 digits
        why = str(exc).split("; use ")[0]  # not Python's advice to raise its limit
        raise ScenarioError([f"{name}: (yaml): a value cannot be read: {why}"]) from None
    finally:
        loader.dispose()


def by_line(problems: list[str]) -> list[str]:
    """Sort ``file:line: ...`` problems by line (stable; lines-less ones first)."""
    def key(p: str) -> int:
        m = re.match(r"^.*?:(\d+): ", p)
        return int(m.group(1)) if m else 0
    return sorted(problems, key=key)
