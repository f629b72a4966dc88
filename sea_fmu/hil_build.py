"""Build the ``SeaPlantBridge`` FMU, the hardware-in-the-loop stand-in for SeaPlant.

Its recipe (slave script, the core plus :mod:`sea_fmu.hil`, no state rollback)
is one of :data:`sea_fmu.build.RECIPES`; this is a shortcut for it.
"""

from __future__ import annotations

from pathlib import Path

from sea_fmu.build import build_fmus

__all__ = ["BRIDGE_NAME", "build_bridge_fmu"]

BRIDGE_NAME = "SeaPlantBridge"


def build_bridge_fmu(out_dir: Path | str | None = None, force: bool = False) -> Path:
    """``SeaPlantBridge.fmu`` in ``out_dir`` (default: the built-in FMUs' cache folder).

    Raises
    ------
    sea_fmu.build.BuildError
        If the folder cannot be written, sources are missing or pythonfmu fails.
    """
    return build_fmus(out_dir, names=[BRIDGE_NAME], force=force)[BRIDGE_NAME]
