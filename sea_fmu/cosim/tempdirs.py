"""Temporary folders named after the process that owns them, and removal of stale ones.

A run makes temporary folders: the master extracts each FMU archive into
``<tmp>/sea-fmu-run-<pid>-*-<stem>`` and the runner writes results into
``.<out>.tmp-<pid>-*`` beside ``--out`` before moving them in. A run removes its
own folders when it ends, however it ends, except when it is killed outright
(SIGKILL, a power cut). So the folders carry the owner's process id, and the
next run removes every such folder whose owner no longer exists
(:func:`remove_stale`), and only those: a folder of a live run is never touched,
nor one of another user.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["make_temp_dir", "remove_stale", "owner_alive"]


def make_temp_dir(prefix: str, folder: str | Path | None = None, suffix: str = "") -> Path:
    """A new folder ``<folder>/<prefix><pid>-XXXXXXXX<suffix>``.

    ``folder`` defaults to the system's temporary folder.
    """
    return Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", suffix=suffix, dir=folder))


def owner_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (``True`` when in doubt, and off POSIX)."""
    if os.name != "posix" or pid == os.getpid():
        return True
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, someone else's
        return True
    return True


def remove_stale(prefix: str, folder: str | Path | None = None) -> list[Path]:
    """Remove the folders ``<prefix><pid>-*`` in ``folder`` whose process is gone.

    Only folders owned by this user whose name carries a process id that no
    longer exists are removed; errors are ignored (the next run tries again).

    Returns
    -------
    list of Path
        The folders removed.
    """
    folder = Path(folder) if folder is not None else Path(tempfile.gettempdir())
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    uid = os.getuid() if hasattr(os, "getuid") else None
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        pid, sep, _ = entry.name[len(prefix):].partition("-")
        if not (sep and pid.isdigit()):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            if not entry.is_dir(follow_symlinks=False) or (uid is not None
                                                            and st.st_uid != uid):
                continue
        except OSError:
            continue
        if owner_alive(int(pid)):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        if not os.path.exists(entry.path):
            removed.append(Path(entry.path))
    return removed
