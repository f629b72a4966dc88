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
        "--fmi", metavar="2|3", help="3: the native instances (native: true, SeaPlantME) as "
        "their FMI 3.0 builds; the pythonfmu FMUs and the sources stay FMI 2.0.")] = "2",
):
    """Export a scenario as an SSP 1.0 archive (FMUs, connections, parameters)."""
    from sea_fmu.core.errors import SeaFmuError
    from sea_fmu.cosim.scenario.schema import ScenarioError
    from sea_fmu.cosim.ssp import export_ssp, fmi2_components, importer_notes

    try:
        path = export_ssp(scenario, output, variant, system_outputs=system_outputs, fmi=fmi)
        notes = importer_notes(scenario)
        kept = fmi2_components(scenario, fmi) if fmi == "3" else []
    except ScenarioError as exc:
        fail_lines(exc.problems)
    except (SeaFmuError, OSError) as exc:
        fail_lines([exc])
    typer.echo(f"wrote {path}")
    if kept:
        typer.echo(f"FMI 2.0 components (no FMI 3.0 build): {', '.join(kept)}")
    typer.echo("importers (run in the tests):")
    for line in notes:
        typer.echo(f"  {line}")
