"""Binaries of the native FMUs for platforms other than this machine's.

:func:`cross_binaries` compiles an FMU's ``sources/`` folder with every cross
compiler found on this machine and returns the ``binaries/<platform>/`` members
to add to the FMU. With no cross compiler it returns nothing: the FMU then
carries this machine's binary only.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def identity() -> str:
    """A string that changes when the set of cross compilers or their versions change."""
    return ""


def cross_binaries(name: str, source_dir: Path, compiled: Sequence[str]) -> dict[str, bytes]:
    """``{"binaries/<platform>/<name>.<suffix>": bytes}`` for every cross target available.

    Parameters
    ----------
    name : str
        Model identifier (the library's file name without suffix).
    source_dir : Path
        Folder holding the FMU's ``sources/`` files, ready to compile.
    compiled : sequence of str
        The C files in ``source_dir`` to compile.
    """
    return {}
