"""``sea-fmu identify``: estimate the actuator from a recorded run (work in progress)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sea_fmu.cli.errors import EXIT_INPUT, fail_lines

__all__ = ["identify_cmd"]


def identify_cmd(
    data: Annotated[Path, typer.Argument(help="Recorded run (CSV).")],
) -> None:
    """Identify the plant from a recorded run."""
    fail_lines([f"{data}: identification is not implemented yet"], EXIT_INPUT)
