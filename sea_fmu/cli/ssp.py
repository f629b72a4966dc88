"""``sea-fmu export-ssp``: write a scenario as an SSP 1.0 archive.

A typer command function; :mod:`sea_fmu.cli.app` registers it
(``app.command("export-ssp")(export_ssp_cmd)``). Like the rest of the CLI it only
prints and picks exit codes: 0 written, 2 bad input (the scenario, the variant,
something SSP cannot express, an FMU that cannot be built or a file that cannot
be written), with the problem on stderr (one line per problem).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sea_fmu.cli.errors import fail_lines

__all__ = ["export_ssp_cmd"]


def export_ssp_cmd(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="The .ssp file to write.")]
    = Path("system.ssp"),
    variant: Annotated[str | None, typer.Option(
        "--variant", "-v", help="Variant to export (needed if the scenario has several).")]
    = None,
    system_outputs: Annotated[bool, typer.Option(
        "--system-outputs", help="Declare the recorded signals as outputs of the system, so "
        "fmucontainer exposes them (libcosim 0.0.6 cannot load such an archive).")] = False,
    fmi: Annotated[str, typer.Option(
        "--fmi", metavar="2|3", help="3: every component with a native build (the built-in "
        "models and the sources) as its FMI 3.0 build, carrying the scenario's values; "
        "implies --native.")] = "2",
    native: Annotated[bool, typer.Option(
        "--native", help="Every built-in instance and every source as a native C FMU "
        "built with the scenario's values as start values: no Python in the archive.")]
    = False,
):
    """Export a scenario as an SSP 1.0 archive (FMUs, connections, parameters)."""
    from sea_fmu.core.errors import SeaFmuError
    from sea_fmu.cosim.scenario.schema import ScenarioError
    from sea_fmu.cosim.ssp import (
        export_ssp,
        fmi2_components,
        importer_notes,
        python_components,
    )

    try:
        path = export_ssp(scenario, output, variant, system_outputs=system_outputs, fmi=fmi,
                          native=native)
        notes = importer_notes(scenario)
        kept = fmi2_components(scenario, fmi, native) if fmi == "3" else []
        python = python_components(scenario, fmi, native)
    except ScenarioError as exc:
        fail_lines(exc.problems)
    except (SeaFmuError, OSError) as exc:
        fail_lines([exc])
    typer.echo(f"wrote {path}")
    if kept:
        typer.echo(f"FMI 2.0 components (no FMI 3.0 build): {', '.join(kept)}")
    if python:
        typer.echo(f"pythonfmu components (a C/C++ host must load libpython): "
                   f"{', '.join(python)}")
    else:
        typer.echo("no Python in the archive: every component is a native C FMU")
    typer.echo("importers (run in the tests):")
    for line in notes:
        typer.echo(f"  {line}")
