"""The files a sweep's scenario names, read once, hashed, and kept as private copies.

A sweep's rows must all come from the same inputs, and a journal continued with
``--resume`` must be refused when an input changed. The scenario names files
besides itself: an instance's ``params:`` file, a table source's ``file:``, an FMU
given by path (an archive or an extracted folder). :func:`snapshot` reads each of
them once (:func:`sea_fmu.core.sources.read_regular_file`: a regular file within
the reader's size limit, so a FIFO or ``/dev/zero`` is refused, not waited on),
hashes the bytes it read (SHA-256; a folder: every file's path and bytes, in
order) and writes them into a private folder (``<tmp>/sea-fmu-sweep-inputs-<pid>-*``,
mode 0700, removed when the process ends; a killed sweep's is removed by the next).
The scenario text is then given the copies' paths in place of the written ones
(the same lines), so the check of the scenario reads exactly the bytes that were
hashed, and the runs use what was checked: forked workers inherit the checked
scenario, spawned and Dask workers are sent it with the FMU copies (a Dask worker
writes the bytes it is sent into a folder of its own). Nobody reads the user's
files again, so a file changed after the check changes nothing until the next
sweep, whose fingerprint then differs.

Messages of the scenario's check name the copies; :meth:`Inputs.unmap` puts the
user's paths back.
"""

from __future__ import annotations

import atexit
import errno
import hashlib
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sea_fmu.sweep import adapter

__all__ = ["NamedFile", "Inputs", "snapshot", "payload", "materialise", "PREFIX", "LIMITS"]

#: Prefix of the private folders of the copies (the owner's pid follows it).
PREFIX = "sea-fmu-sweep-inputs-"
_STR = "tag:yaml.org,2002:str"
_MERGE = "tag:yaml.org,2002:merge"
_FOLDERS: list[str] = []


@dataclass(frozen=True)
class NamedFile:
    """One file the scenario names.

    Attributes
    ----------
    loc : tuple
        Where in the scenario (``("instances", "plant", "params")``).
    kind : str
        ``params``, ``table`` or ``fmu``.
    path : Path
        The file (or FMU folder) as resolved from the written name.
    digest : str
        SHA-256 of what was read.
    copy : Path
        The private copy.
    size : int
        Bytes read.
    """

    loc: tuple
    kind: str
    path: Path
    digest: str
    copy: Path
    size: int

    @property
    def label(self) -> str:
        return adapter.fmt_loc(self.loc)


@dataclass
class Inputs:
    """The named files of a scenario (:func:`snapshot`) and its text naming the copies."""

    text: str
    files: list[NamedFile] = field(default_factory=list)

    def digests(self) -> dict[str, dict[str, str]]:
        """``label -> {"path", "sha256"}`` of each file (what the fingerprint records)."""
        return {f.label: {"path": str(f.path), "sha256": f.digest} for f in self.files}

    def unmap(self, problems: list[str]) -> list[str]:
        """``problems`` with each copy's path replaced by the user's path."""
        out = []
        for p in problems:
            for f in self.files:
                p = p.replace(str(f.copy), str(f.path))
            out.append(p)
        return out

    def fmus(self) -> dict[str, dict[str, Any]]:
        """``instance -> {"path": copy, "sha256"}`` of the FMUs given by path."""
        return {f.loc[1]: {"path": str(f.copy), "sha256": f.digest}
                for f in self.files if f.kind == "fmu"}

    def unknown(self, scenario) -> list[tuple[tuple, str]]:
        """``(loc, name)`` of each file the parsed scenario names that is not a copy
        (a path the YAML reached in a way :func:`snapshot` did not follow)."""
        copies = {str(f.copy) for f in self.files}
        out = []
        for n, spec in scenario.instances.items():
            if spec.params is not None and spec.params not in copies:
                out.append((("instances", n, "params"), spec.params))
            if _is_path_fmu(spec.fmu) and spec.fmu not in copies:
                out.append((("instances", n, "fmu"), spec.fmu))
        for key, spec in scenario.sources.items():
            for loc, name in _table_files(spec, ("sources", key)):
                if name not in copies:
                    out.append((loc, name))
        return out


def _is_path_fmu(value: Any) -> bool:
    return isinstance(value, str) and value not in adapter.BUILTIN_FMUS \
        and "{builtin_dir}" not in value


def _table_files(spec, loc: tuple) -> list[tuple[tuple, str]]:
    """``(loc, file)`` of every table file in a source spec (sums searched)."""
    out = []
    file = getattr(spec, "file", None)
    if getattr(spec, "kind", None) == "table" and isinstance(file, str):
        out.append((loc + ("file",), file))
    for i, term in enumerate(getattr(spec, "terms", None) or []):
        out += _table_files(term, loc + ("terms", i))
    return out


# ----------------------------------------------------------------------------- the YAML


def _items(node) -> list[tuple[str, Any]]:
    """``(key, value node)`` of a mapping node, merge keys (``<<``) followed; own keys win."""
    if not isinstance(node, yaml.MappingNode):
        return []
    own, merged = [], []
    for k, v in node.value:
        if k.tag == _MERGE or (k.value == "<<" and k.tag != _STR):
            for m in (v.value if isinstance(v, yaml.SequenceNode) else [v]):
                merged += _items(m)
        elif isinstance(k, yaml.ScalarNode):
            own.append((k.value, v))
    keys = {k for k, _ in own}
    return own + [(k, v) for k, v in merged if k not in keys]


def _get(node, key: str):
    return next((v for k, v in _items(node) if k == key), None)


def _scalar(node) -> str | None:
    if isinstance(node, yaml.ScalarNode) and node.tag == _STR:
        return node.value
    return None


def _source_tables(node, loc: tuple, out: list) -> None:
    if _scalar(_get(node, "kind")) == "table":
        f = _get(node, "file")
        if _scalar(f) is not None:
            out.append((loc + ("file",), "table", f))
    terms = _get(node, "terms")
    if isinstance(terms, yaml.SequenceNode):
        for i, t in enumerate(terms.value):
            _source_tables(t, loc + ("terms", i), out)


def _references(root) -> list[tuple[tuple, str, Any]]:
    """``(loc, kind, scalar node)`` of every file name in the scenario's YAML."""
    out: list = []
    for name, inst in _items(_get(root, "instances")):
        p = _get(inst, "params")
        if _scalar(p) is not None:
            out.append((("instances", name, "params"), "params", p))
        f = _get(inst, "fmu")
        if _scalar(f) is not None and _is_path_fmu(f.value):
            out.append((("instances", name, "fmu"), "fmu", f))
    for key, spec in _items(_get(root, "sources")):
        _source_tables(spec, ("sources", key), out)
    return out


# ----------------------------------------------------------------------------- reading


#: Largest file of each kind read [bytes]: what their own readers allow
#: (``MAX_PARAM_FILE_BYTES``, ``MAX_TABLE_BYTES``, ``MAX_FMU_BYTES``: :mod:`sea_fmu.cosim.limits`).
LIMITS = {"params": adapter.limits.MAX_PARAM_FILE_BYTES, "table": adapter.MAX_TABLE_BYTES,
          "fmu": adapter.MAX_FMU_BYTES}
_LIMIT_NAMES = {"params": "MAX_PARAM_FILE_BYTES", "table": "MAX_TABLE_BYTES",
                "fmu": "MAX_FMU_BYTES"}


def _read(path: Path, limit: int) -> bytes:
    return adapter.read_regular_file(path, limit)


def _read_folder(path: Path, limit: int) -> dict[str, bytes]:
    """``relative path -> bytes`` of every file in an FMU folder (sorted; at most
    ``limit`` bytes together; a link to a folder or a special file is refused)."""
    out: dict[str, bytes] = {}
    total = 0
    for top, dirs, files in os.walk(path, followlinks=False):
        dirs.sort()
        for d in dirs:
            if os.path.islink(os.path.join(top, d)):
                raise OSError(errno.EINVAL, "holds a link to a folder", os.path.join(top, d))
        for name in sorted(files):
            full = os.path.join(top, name)
            data = _read(Path(full), limit - total)
            total += len(data)
            out[os.path.relpath(full, path)] = data
    return out


def _digest(data: bytes | dict[str, bytes]) -> str:
    h = hashlib.sha256()
    if isinstance(data, bytes):
        h.update(data)
    else:
        for rel, b in sorted(data.items()):
            h.update(f"{rel}\0{len(b)}\0".encode())
            h.update(b)
    return h.hexdigest()


def _private_folder() -> Path:
    if not _FOLDERS:
        adapter.remove_stale(PREFIX)
        atexit.register(lambda: [shutil.rmtree(d, ignore_errors=True) for d in _FOLDERS])
    folder = adapter.make_temp_dir(PREFIX)
    os.chmod(folder, 0o700)
    _FOLDERS.append(str(folder))
    return folder


def _write_copy(folder: Path, digest: str, name: str, data: bytes | dict[str, bytes]) -> Path:
    """The copy ``<folder>/<digest[:16]>/<name>`` of ``data`` (a file or a folder tree)."""
    target = folder / digest[:16] / name
    target.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    if isinstance(data, bytes):
        _write_file(target, data)
    else:
        target.mkdir(mode=0o700, exist_ok=True)
        for rel, b in data.items():
            dest = target / rel
            dest.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            _write_file(dest, b)
    return target


def _write_file(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0),
                 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)


def snapshot(text: str, root, file: Path, lines: dict) -> Inputs:
    """Read, hash and copy every file the scenario ``text`` names; see the module docstring.

    Parameters
    ----------
    text : str
        The scenario text (the sweep: section blanked).
    root : yaml.Node
        Its composed YAML (same character offsets).
    file : Path
        The scenario file (relative names are resolved against its folder).
    lines : dict
        Its line map (for messages).

    Returns
    -------
    Inputs
        The copies and the text that names them (a name that cannot be resolved, e.g.
        a relative table path leaving the scenario's folder, is left as written for the
        scenario's check to report).

    Raises
    ------
    ScenarioError
        A ``file:line: path: cannot read NAME: why`` per file that cannot be read.
    """
    refs = _references(root) if root is not None else []
    if not refs:
        return Inputs(text)
    base = Path(file).parent
    limit = LIMITS
    problems: list[str] = []
    spans: dict[tuple[int, int], tuple[tuple, str, Path, str, bytes | dict]] = {}
    for loc, kind, node in refs:
        span = (node.start_mark.index, node.end_mark.index)
        if span in spans or text[span[0]:span[1]] == "":
            continue
        try:
            path = adapter.resolve_fmu(node.value, base, build=False) if kind == "fmu" \
                else adapter.table_path(node.value, base)
        except (adapter.SeaFmuError, ValueError):
            continue  # the scenario's check says why
        try:
            data = _read_folder(path, limit[kind]) if path.is_dir() and kind == "fmu" \
                else _read(path, limit[kind])
        except OSError as exc:
            why = exc.strerror or str(exc)
            if exc.errno == errno.EFBIG:
                why = f"larger than {_LIMIT_NAMES[kind]} = {limit[kind]} bytes"
            problems.append(f"{adapter.where(file, lines, loc)}: {adapter.fmt_loc(loc)}: "
                            f"cannot read {path}: {why}")
            continue
        spans[span] = (loc, kind, path, _digest(data), data)
    if problems:
        raise adapter.ScenarioError(problems)
    if not spans:
        return Inputs(text)
    folder = _private_folder()
    files: list[NamedFile] = []
    out, pos = [], 0
    for (start, end), (loc, kind, path, digest, data) in sorted(spans.items()):
        copy = _write_copy(folder, digest, path.name, data)
        size = len(data) if isinstance(data, bytes) else sum(map(len, data.values()))
        files.append(NamedFile(loc, kind, path, digest, copy, size))
        # the copy's name as a double-quoted scalar, on the same lines as the original
        out += [text[pos:start], json.dumps(str(copy)), "\n" * text.count("\n", start, end)]
        pos = end
    out.append(text[pos:])
    return Inputs("".join(out), files)


# ----------------------------------------------------------------------------- workers


def payload(path: str | Path) -> bytes | dict[str, bytes]:
    """The bytes of a copy (a file, or a folder's files), to send to a remote worker."""
    path = Path(path)
    if path.is_dir():
        return _read_folder(path, adapter.MAX_FMU_BYTES)
    return _read(path, adapter.MAX_FMU_BYTES)


def materialise(scenario, fmus: dict[str, dict[str, Any]]):
    """``scenario`` with each path FMU pointing at a copy this process can read.

    ``fmus`` is :meth:`Inputs.fmus`, each entry with ``data`` (its bytes, sent to a
    Dask worker: written into a private folder of this process, checked against the
    digest) or without (a worker on the caller's machine: the caller's copy).
    """
    if not fmus:
        return scenario
    instances = dict(scenario.instances)
    folder = None
    for name, entry in fmus.items():
        path = entry["path"]
        data = entry.get("data")
        if data is not None:
            if _digest(data) != entry["sha256"]:
                raise OSError(errno.EIO, f"the FMU of {name!r} arrived damaged "
                                         f"(its SHA-256 differs)")
            folder = folder or _private_folder()
            path = str(_write_copy(folder, entry["sha256"], Path(path).name, data))
        instances[name] = instances[name].model_copy(update={"fmu": path})
    return scenario.model_copy(update={"instances": instances})
