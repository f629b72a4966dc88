"""The ``sea-fmu`` command line: a thin layer over the library.

Only this module prints and chooses exit codes: 0 ok, 1 simulation failed,
2 bad input (one line per problem, no traceback).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from sea_fmu import __version__
from sea_fmu.errors import SeaFmuError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Torque and impedance control of a cable-driven SEA as FMI 2.0 FMUs.")

EXIT_OK, EXIT_SIMULATION, EXIT_INPUT = 0, 1, 2


def fail(message: str, code: int = EXIT_INPUT) -> None:
    """Print ``message`` to stderr and exit with ``code``."""
    typer.echo(f"sea-fmu: {message}", err=True)
    raise typer.Exit(code)


def _version(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", callback=_version,
                                                is_eager=True, help="Print the version.")] = False):
    pass


@app.command()
def design(
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="NAME=VALUE",
        help="Override J_A, b_f, K_s, K_pv, K_iv, rho, lam, k, Kp, Ki or Ts (SI units).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Synthesise the 2-DOF H2 and PI torque controllers and print their figures."""
    from sea_fmu.design_report import design_figures, format_table, jsonable, parse_settings

    try:
        fig = design_figures(parse_settings(set_ or []))
    except SeaFmuError as exc:
        fail(str(exc))
    if as_json:
        typer.echo(json.dumps(jsonable(fig), indent=2, allow_nan=False))
    else:
        typer.echo(format_table(fig), nl=False)


@app.command()
def build(
    out: Annotated[Path | None, typer.Option("--out", help="Folder for the FMUs "
                                             "(default: the per-version cache).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Rebuild even if up to date.")] = False,
):
    """Build the SeaPlant, SeaController and HumanArm FMUs."""
    from sea_fmu.build import build_fmus

    try:
        paths = build_fmus(out, force=force)
    except (SeaFmuError, OSError) as exc:
        fail(str(exc))
    for name, path in paths.items():
        typer.echo(f"{name}: {path}")


# -- commands registered by other modules go below this line --


def main() -> None:
    """Entry point of the ``sea-fmu`` console script."""
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("sea-fmu: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
