"""The one reader of every file a command reads, and the bounds of what it parses.

A file named by a user (a scenario, a table, a parameter file, a journal, a
record) may be anything: a FIFO that never delivers (``open`` waits for a writer
forever), a link to ``/dev/zero`` (read whole, it fills the memory), a folder, a
sparse file of 2 GB, or text that parses into a structure deep enough to exhaust
Python's recursion or an integer of 5000 digits. Every reader goes through this
module, so they all refuse the same things the same way, before any work:

* :func:`read_regular_file`: a regular file only (checked before it is opened,
  opened non-blocking, checked again on the open file), at most ``max_bytes``
  bytes (the size is checked before reading, and no more than ``max_bytes + 1``
  bytes are ever read); raises ``OSError`` with ``EINVAL`` or ``EFBIG``;
* :func:`read_text`: the same as UTF-8 text, raising :class:`InputFileError` that
  names the file;
* :func:`check_tree`: the size (nodes) and nesting depth of a parsed structure,
  walked iteratively on the shared graph, so an alias bomb or a recursive alias
  (YAML) costs no more than its text (the scenario loader uses it on YAML nodes);
* :func:`load_json` / :func:`read_json`: JSON within :data:`MAX_NODES` and
  :data:`MAX_DEPTH`, no ``NaN``/``Infinity`` and no integer longer than
  :data:`MAX_INT_DIGITS` digits, every problem an :class:`InputFileError` with the
  file and, where the parser knows it, the line.

Pure Python (the core is bundled into the FMUs): no YAML, pydantic or fmpy here.
The limits are listed with their reasons in :mod:`sea_fmu.cosim.limits`.
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .errors import SeaFmuError

__all__ = ["InputFileError", "TreeLimitError", "read_regular_file", "read_text",
           "check_tree", "load_json", "read_json", "MAX_DEPTH", "MAX_NODES",
           "MAX_INT_DIGITS", "MAX_PARAM_FILE_BYTES"]

#: Deepest nesting of a structured file (YAML or JSON; aliases expanded). The
#: deepest file sea-fmu writes or reads nests 6 levels.
MAX_DEPTH = 50
#: Most nodes of a structured file after alias expansion (keys and values count).
MAX_NODES = 100_000
#: Longest integer a JSON file may hold, in digits (a float holds at most 309;
#: Python refuses more than 4300 with a traceback-worthy ``ValueError``).
MAX_INT_DIGITS = 400
#: Largest parameter file (``sea-fmu-params`` JSON) [bytes]; one is a few hundred bytes.
MAX_PARAM_FILE_BYTES = 1 << 20


class InputFileError(SeaFmuError, ValueError):
    """A file cannot be read as the input it should be; the message names it.

    Attributes
    ----------
    path : str
        The file.
    line : int or None
        The line (1-based) where the problem is, if known.
    reason : str
        What is wrong, without the file.
    """

    def __init__(self, path: Any, reason: str, line: int | None = None):
        self.path = str(path)
        self.line = line
        self.reason = reason
        where = f"{self.path}:{line}" if line else self.path
        super().__init__(f"{where}: {reason}")


class TreeLimitError(SeaFmuError, ValueError):
    """A parsed structure exceeds :func:`check_tree`'s bounds.

    Attributes
    ----------
    kind : str
        ``"nodes"``, ``"depth"`` or ``"cycle"``.
    node : object
        The node at which the bound was passed (for its line, where it has one).
    """

    def __init__(self, kind: str, node: Any, message: str):
        self.kind = kind
        self.node = node
        super().__init__(message)


_NOT_REGULAR = "not a regular file (a folder, FIFO or device)"


def read_regular_file(path: str | Path, max_bytes: int) -> bytes:
    """The content of a *regular* file of at most ``max_bytes`` bytes.

    The file is checked with ``os.stat`` before it is opened and opened
    non-blocking, so a FIFO, a device (``/dev/zero``) or a folder is refused
    without reading it or waiting for a writer; at most ``max_bytes + 1`` bytes
    are ever read, so a file that grows meanwhile is refused too.

    Raises
    ------
    OSError
        If the file cannot be read, is not a regular file (``EINVAL``) or is larger
        than ``max_bytes`` (``EFBIG``); ``strerror`` says which.
    """
    path = os.fspath(path)
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise OSError(errno.EINVAL, _NOT_REGULAR, path)
    if st.st_size > max_bytes:
        raise OSError(errno.EFBIG, f"larger than the limit of {max_bytes} bytes", path)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
                 | getattr(os, "O_NOCTTY", 0))
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):  # replaced since the stat
            raise OSError(errno.EINVAL, _NOT_REGULAR, path)
        data = fh.read(min(max_bytes, st.st_size) + 1)  # read(n) allocates n bytes first
        if len(data) > st.st_size:                        # grown since the stat
            data += fh.read(max_bytes + 1 - len(data))
    if len(data) > max_bytes:
        raise OSError(errno.EFBIG, f"larger than the limit of {max_bytes} bytes", path)
    return data


def read_text(path: str | Path, max_bytes: int, limit_name: str | None = None) -> str:
    """:func:`read_regular_file` as UTF-8 text (a BOM is dropped).

    Parameters
    ----------
    path : str or Path
        The file.
    max_bytes : int
        Its largest accepted size [bytes].
    limit_name : str, optional
        The name of the limit, said in the message (``MAX_PARAM_FILE_BYTES``).

    Raises
    ------
    InputFileError
        ``<path>: cannot be read: <why>`` (missing, not a regular file, too large,
        not UTF-8).
    """
    try:
        data = read_regular_file(path, max_bytes)
    except OSError as exc:
        why = exc.strerror or str(exc)
        if exc.errno == errno.EFBIG:
            why = (f"larger than {limit_name} = {max_bytes} bytes" if limit_name
                   else f"larger than the limit of {max_bytes} bytes")
        raise InputFileError(path, f"cannot be read: {why}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputFileError(path, f"cannot be read: not UTF-8 text ({exc.reason} at byte "
                             f"{exc.start})", line) from None


def check_tree(root: Any, children: Callable[[Any], Iterable[Any]], *,
               max_nodes: int = MAX_NODES, max_depth: int = MAX_DEPTH) -> tuple[int, int]:
    """Refuse a structure that expands to too many nodes, too deep, or into itself.

    The walk is iterative and memoised on the identity of the nodes, so a node
    shared by many parents (a YAML anchor and its aliases) is walked once while
    it counts once per parent: the *expanded* size and depth are computed
    without expanding anything.

    Parameters
    ----------
    root : object
        The top node.
    children : callable
        ``children(node)`` -> the node's children (empty for a leaf).
    max_nodes, max_depth : int
        The bounds.

    Returns
    -------
    (nodes, depth) : tuple of int
        The expanded size and depth.

    Raises
    ------
    TreeLimitError
        ``kind`` ``"nodes"``, ``"depth"`` or ``"cycle"`` (a node that contains
        itself), with the node where it was found.
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    kids_of: dict[int, list] = {}
    on_path: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        n, done = stack.pop()
        key = id(n)
        if done:
            kids = kids_of.pop(key)
            size[key] = 1 + sum(size[id(c)] for c in kids)
            depth[key] = 1 + max((depth[id(c)] for c in kids), default=0)
            on_path.discard(key)
            if size[key] > max_nodes:
                raise TreeLimitError("nodes", n, f"more than {max_nodes} nodes")
            if depth[key] > max_depth:
                raise TreeLimitError("depth", n, f"nested deeper than {max_depth} levels")
            continue
        if key in size:
            continue
        if key in on_path:
            raise TreeLimitError("cycle", n, "a node contains itself (a recursive structure)")
        kids = list(children(n))
        if len(kids) >= max_nodes:
            raise TreeLimitError("nodes", n, f"more than {max_nodes} nodes")
        on_path.add(key)
        kids_of[key] = kids
        stack.append((n, True))
        stack.extend((c, False) for c in kids if id(c) not in size)
        if len(on_path) > max_depth:
            raise TreeLimitError("depth", n, f"nested deeper than {max_depth} levels")
    return size[id(root)], depth[id(root)]


def _json_children(value: Any) -> Iterable[Any]:
    if isinstance(value, dict):
        return [x for kv in value.items() for x in kv]
    if isinstance(value, list):
        return value
    return ()


_JSON_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', re.S)


def _line_deeper_than(text: str, max_depth: int) -> int | None:
    """The line where JSON ``text`` first reaches ``max_depth`` levels (a lexical scan).

    Only for the message of a file already found too deep: a value inside
    ``max_depth`` brackets is one level more (the walk counts values as levels).
    """
    level = 0
    for m in _JSON_TOKEN.finditer(text):
        tok = m.group()
        if tok in "[{":
            level += 1
            if level >= max_depth:
                return text.count("\n", 0, m.start()) + 1
        elif tok in "]}":
            level -= 1
    return None


class _LongInteger(ValueError):
    def __init__(self, digits: str):
        self.digits = digits
        super().__init__(digits)


def _parse_int(digits: str) -> int:
    if len(digits.lstrip("-")) > MAX_INT_DIGITS:
        raise _LongInteger(digits)
    return int(digits)


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def load_json(text: str, name: Any, *, max_nodes: int = MAX_NODES,
              max_depth: int = MAX_DEPTH) -> Any:
    """Parse JSON ``text`` (from the file ``name``) within the bounds of this module.

    Raises
    ------
    InputFileError
        If the text is not JSON (with its line), uses ``NaN``/``Infinity``, holds an
        integer of more than :data:`MAX_INT_DIGITS` digits, nests deeper than
        ``max_depth`` or has more than ``max_nodes`` nodes.
    """
    too_deep = f"nested deeper than MAX_DEPTH = {max_depth} levels"
    try:
        data = json.loads(text, parse_constant=_refuse_constant, parse_int=_parse_int)
    except _LongInteger as exc:
        at = text.find(exc.digits)
        raise InputFileError(name, f"an integer of {len(exc.digits.lstrip('-'))} digits; "
                             f"at most MAX_INT_DIGITS = {MAX_INT_DIGITS} are read",
                             text.count("\n", 0, at) + 1 if at >= 0 else None) from None
    except json.JSONDecodeError as exc:
        raise InputFileError(name, f"is not JSON: {exc.msg} (column {exc.colno})",
                             exc.lineno) from None
    except RecursionError:
        raise InputFileError(name, too_deep, _line_deeper_than(text, max_depth)) from None
    except ValueError as exc:  # a constant refused, or Python's own int-string limit
        why = str(exc).split("; use ")[0]
        raise InputFileError(name, f"is not JSON: {why}") from None
    try:
        check_tree(data, _json_children, max_nodes=max_nodes, max_depth=max_depth)
    except TreeLimitError as exc:
        if exc.kind == "depth":
            raise InputFileError(name, too_deep, _line_deeper_than(text, max_depth)) from None
        raise InputFileError(name, f"more than MAX_NODES = {max_nodes} nodes") from None
    return data


def read_json(path: str | Path, max_bytes: int, limit_name: str | None = None, *,
              max_nodes: int = MAX_NODES, max_depth: int = MAX_DEPTH) -> Any:
    """:func:`read_text` then :func:`load_json`: a bounded JSON file.

    Raises
    ------
    InputFileError
        Naming the file (and the line where the parser knows it).
    """
    return load_json(read_text(path, max_bytes, limit_name), path, max_nodes=max_nodes,
                     max_depth=max_depth)
