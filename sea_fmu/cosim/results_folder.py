"""Results folders replaced whole: a new run's folder takes the old one's place at once.

``sea-fmu run``, ``sweep``, ``report`` and ``identify`` write into ``--out`` the same
way (:class:`Staging`):

1. :func:`check_out` before anything runs: ``--out`` is absent or a folder, its
   parent writable, and what is in it looks like sea-fmu's results (files of the
   kinds sea-fmu writes, :data:`RESULT_SUFFIXES`, and folders of such files); a
   folder that holds anything else (``--out .`` in a repository, a home folder) is
   refused (exit 2), never replaced. Temporary folders that killed runs left
   beside ``--out`` are cleaned up (:func:`recover`).
2. The new results are written into a sibling folder ``.<out>.new-<pid>-*`` (the
   same file system, so the moves below are renames).
3. When they are complete (:meth:`Staging.commit`), the old folder is renamed aside
   (``.<out>.old-<pid>-*``), the new one renamed into its place, and the old one
   removed; SIGINT and SIGTERM wait for those renames (:mod:`.interrupt`). The
   folders of *other* commands' results nested in the old folder (a sweep's
   ``sweep/``, an identification's ``<data>_ident/``: any sub-folder holding one of
   :data:`INDEX_FILES`) are moved into the new one first, unless it has an entry of
   that name. ``<out>.incomplete`` (below) is removed last. So ``--out`` holds
   exactly the new results: no Parquet of an older run beside a new CSV, no CSV of
   a variant this run did not run.
4. If the run fails or is interrupted, ``--out`` is left exactly as it was. What the
   run finished (:meth:`Staging.keep`: a run's variants written whole, its
   ``metrics.json`` saying which were not, under ``"incomplete"``) goes into ``--out``
   if that held no results of its own, else into ``<out>.incomplete`` (replacing an
   older one), where the error message points.

A killed run (SIGKILL, a power cut) leaves its ``.new-``/``.old-`` folders; the
next command on the same ``--out`` puts an old folder back if ``--out`` is missing,
moves nested results folders back into ``--out``, and removes the rest
(:func:`recover`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
from pathlib import Path

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.cosim.interrupt import deferred
from sea_fmu.cosim.tempdirs import make_temp_dir, owner_alive, remove_stale

__all__ = ["OutputError", "WriteError", "Staging", "check_out", "recover", "holds_results",
           "incomplete_path", "temp_prefix", "INDEX_FILES", "RESULT_SUFFIXES", "INCOMPLETE"]

#: The files that make a folder the results of a sea-fmu command (run: metrics.json;
#: sweep: rows.jsonl, sweep.json; report: report.md, numbers.json; identify:
#: identify.json, params.json). A sub-folder holding one is kept when its parent is
#: replaced.
INDEX_FILES = ("metrics.json", "rows.jsonl", "sweep.json", "report.md", "numbers.json",
               "identify.json", "params.json")
#: The kinds of file sea-fmu writes into a results folder; a folder holding another
#: kind is not replaced.
RESULT_SUFFIXES = (".csv", ".parquet", ".png", ".svg", ".pdf", ".json", ".jsonl", ".md",
                   ".npy")
#: Suffix of the folder beside ``--out`` that keeps a failed run's finished results.
INCOMPLETE = ".incomplete"
#: How deep :func:`check_out` looks into sub-folders that would be removed.
MAX_DEPTH = 4
_KINDS = ("tmp", "probe", "new", "old")


class OutputError(SeaFmuError, ValueError):
    """The results folder cannot be written (checked before anything is run)."""


class WriteError(SeaFmuError, OSError):
    """The new results could not be moved into place; the results folder is as it was."""


def temp_prefix(out: Path, kind: str) -> str:
    """``.<name>.<kind>-``: the prefix of the temporary folders of ``out`` beside it
    (``tmp``: a run's files as they are written; ``probe``: the writability check;
    ``new``: the new results folder; ``old``: the replaced one, until removed)."""
    return f".{Path(out).name}.{kind}-"


def incomplete_path(out: str | Path) -> Path:
    """``<out>.incomplete``: where a failed run's finished results go when ``out`` holds
    results of its own."""
    out = Path(out)
    return out.with_name(out.name + INCOMPLETE)


def _is_temp(name: str) -> bool:
    """A temporary file or folder of sea-fmu (``.<name>.<kind>-<pid>-*``, or a file being
    written: ``.<file>.<random>.tmp``)."""
    return name.startswith(".") and (any(f".{k}-" in name for k in (*_KINDS, "replaced"))
                                     or name.endswith(".tmp"))


def _nested(entry: Path) -> bool:
    """Whether ``entry`` is a folder of another command's results (kept by a swap)."""
    try:
        if not stat.S_ISDIR(os.lstat(entry).st_mode):
            return False
        return any(os.path.isfile(entry / n) for n in INDEX_FILES)
    except OSError:
        return False


def _entries(folder: Path) -> list[Path]:
    try:
        return sorted(folder / n for n in os.listdir(folder))
    except FileNotFoundError:
        return []


def holds_results(out: str | Path) -> bool:
    """Whether ``out`` holds results of its own (anything but nested results folders and
    temporary folders)."""
    return any(not (_nested(e) or _is_temp(e.name)) for e in _entries(Path(out)))


def _foreign(folder: Path, depth: int = 0, own: tuple[str, ...] = ()) -> str | None:
    """The first entry of ``folder`` that is not a result sea-fmu writes (relative to
    ``folder``; ``own``: names the caller checks itself), or ``None``."""
    for entry in _entries(folder):
        name = entry.name
        if name in own:
            continue
        try:
            mode = os.lstat(entry).st_mode
        except OSError:
            continue
        if name.startswith("."):
            if _is_temp(name) or name == ".DS_Store":
                continue
            return name
        if stat.S_ISDIR(mode):
            if Path(name).suffix in RESULT_SUFFIXES:
                return f"{name} (a folder where sea-fmu writes a file)"
            if _nested(entry):
                continue
            inner = _foreign(entry, depth + 1) if depth < MAX_DEPTH else f"{name}/..."
            if inner is not None:
                return f"{name}/{inner}"
        elif stat.S_ISREG(mode) or stat.S_ISLNK(mode):
            if Path(name).suffix.lower() not in RESULT_SUFFIXES:
                return name
        else:
            return f"{name} (not a file)"
    return None


def recover(out: Path) -> None:
    """Clean up after commands on ``out`` that were killed: their temporary folders
    beside it are removed, but first an old folder goes back to ``out`` if ``out`` is
    missing (killed between the two renames of a swap), and nested results folders
    in them go back into ``out`` (killed while moving them)."""
    parent = out.parent
    for kind in ("tmp", "probe"):
        remove_stale(temp_prefix(out, kind), parent)
    for kind in ("old", "new"):
        prefix = temp_prefix(out, kind)
        for entry in _entries(parent):
            pid, sep, _ = entry.name[len(prefix):].partition("-")
            if not (entry.name.startswith(prefix) and sep and pid.isdigit()) \
                    or owner_alive(int(pid)):
                continue
            with contextlib.suppress(OSError):
                if kind == "old" and not os.path.lexists(out):
                    os.rename(entry, out)
                    continue
                if out.is_dir():
                    for sub in _entries(entry):
                        if _nested(sub) and not os.path.lexists(out / sub.name):
                            os.rename(sub, out / sub.name)
        remove_stale(prefix, parent)


def check_out(out: str | Path, own: tuple[str, ...] = ()) -> Path:
    """Check that results can replace what is at ``out``; return its real path.

    ``own``: the names in ``out`` that the caller reads and checks as input itself (a
    sweep's journal), passed over here.

    Raises
    ------
    OutputError
        Naming ``out``: not a folder, not writable (nor its parent), or holding
        something that is not a sea-fmu result (named).
    """
    given = Path(out)
    real = Path(os.path.realpath(given))
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
        recover(real)
        os.rmdir(make_temp_dir(temp_prefix(real, "probe"), real.parent))
        if os.path.lexists(real) and not (real.is_dir()
                                          and os.access(real, os.W_OK | os.X_OK)):
            raise OSError(f"{given} is not a writable folder")
    except OSError as exc:
        raise OutputError(f"cannot write results to {given}: "
                          f"{exc.strerror or exc}") from None
    culprit = _foreign(real, own=own) if real.is_dir() else None
    if culprit is not None:
        raise OutputError(f"cannot write results to {given}: it holds {given / culprit}, "
                          "which sea-fmu did not write; sea-fmu replaces a results folder "
                          "whole, so it takes a new or empty folder, or one of its results")
    return real


class Staging:
    """A new results folder, written beside ``out`` and put in its place whole.

    Parameters
    ----------
    out : path
        The results folder (``--out``); checked by :func:`check_out`.

    Attributes
    ----------
    out : Path
        Its real path.
    path : Path
        The folder to write the new results into.
    """

    def __init__(self, out: str | Path):
        self.given = Path(out)
        self.out = check_out(out)
        try:
            self.path = make_temp_dir(temp_prefix(self.out, "new"), self.out.parent)
        except OSError as exc:
            raise OutputError(f"cannot write results to {self.given}: "
                              f"{exc.strerror or exc}") from None
        self.placed: Path | None = None

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, *exc) -> None:
        self.discard()

    def discard(self) -> None:
        """Remove the new folder unless it was put in place."""
        if self.placed is None:
            shutil.rmtree(self.path, ignore_errors=True)

    def commit(self) -> Path:
        """Put the new folder in ``out``'s place (the module's step 3); return ``out`` (as
        given).

        Raises
        ------
        WriteError
            If a rename fails; ``out`` is then as it was.
        """
        self._swap(self.out)
        with contextlib.suppress(OSError):
            shutil.rmtree(incomplete_path(self.out))
        return self.given

    def keep(self, names: list[str] | None = None) -> Path | None:
        """After a failure: keep what was finished (the module's step 4).

        ``names``: the entries of :attr:`path` to keep (default all). Returns where they
        went (``out`` or ``<out>.incomplete``, as given), or ``None`` if there was
        nothing.
        """
        if names is not None:
            for entry in _entries(self.path):
                if entry.name not in names:
                    if entry.is_dir() and not entry.is_symlink():
                        shutil.rmtree(entry, ignore_errors=True)
                    else:
                        entry.unlink(missing_ok=True)
        if not _entries(self.path):
            self.discard()
            return None
        aside = holds_results(self.out)
        target = incomplete_path(self.out) if aside else self.out
        self._swap(target, carry=not aside)
        return incomplete_path(self.given) if aside else self.given

    def _swap(self, target: Path, carry: bool = True) -> None:
        moved: list[str] = []
        aside: Path | None = None
        with deferred():
            try:
                if os.path.lexists(target):
                    if carry:
                        for sub in _entries(target):
                            if _nested(sub) and not os.path.lexists(self.path / sub.name):
                                os.rename(sub, self.path / sub.name)
                                moved.append(sub.name)
                    aside = make_temp_dir(temp_prefix(self.out, "old"), target.parent)
                    os.rename(target, aside)
                os.rename(self.path, target)
            except OSError as exc:
                if aside is not None and not os.path.lexists(target):
                    with contextlib.suppress(OSError):
                        os.rename(aside, target)
                for name in moved:
                    with contextlib.suppress(OSError):
                        os.rename(self.path / name, target / name)
                if aside is not None and os.path.isdir(aside) and not os.listdir(aside):
                    os.rmdir(aside)
                raise WriteError(f"cannot put the results in {target}: "
                                 f"{exc.strerror or exc}; {target} is as it was") from None
            self.placed = target
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
