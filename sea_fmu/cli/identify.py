"""``sea-fmu identify``: estimate the actuator (load fixed) from a recorded run.

A typer command function registered by :mod:`sea_fmu.cli.app`. It prints the estimates
with their 95 % intervals, P(s)'s coefficients, the fit quality and one line on what this
fit identifies (the explanation of what a record can identify is in ``identify.md``
only), and writes ``params.json`` (the parameter file ``sea-fmu design
--params``, ``sea-fmu build --native --params``, ``sea-fmu rig --params`` and scenario
parameters read), ``identify.json``, ``identify.md`` and two plots into ``--out``.
Exit 0 on success, 2 for data that cannot identify the plant (the message names the
column or parameter and says why).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from sea_fmu.cli.errors import EXIT_INPUT, fail, fail_lines

__all__ = ["identify_cmd", "parse_fixed"]


def parse_fixed(items: list[str], free: list[str]) -> dict[str, float]:
    """``--fix NAME=VALUE`` items over the default (K_s at its datasheet value) less ``--free``.

    Each value is checked against the range that ``sea-fmu design``, ``rig`` and
    ``build`` accept (:func:`sea_fmu.ident.ranges.check_fixed`) before anything is read.

    Raises
    ------
    ValueError
        Naming the item that is not ``NAME=VALUE`` with a number, a name that is not a
        plant parameter, a value out of its range (with the range), or a name both fixed
        and freed.
    """
    from sea_fmu.ident import PARAMETERS, IdentificationError, default_fixed
    from sea_fmu.ident.ranges import check_fixed

    fixed = default_fixed()
    given: dict[str, float] = {}
    for item in items:
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise ValueError(f"--fix {item}: expected NAME=VALUE")
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"--fix {item}: {text.strip()!r} is not a number") from None
        if not math.isfinite(value):
            raise ValueError(f"--fix {item}: the value must be finite")
        if name in given:
            raise ValueError(f"--fix {name}: given twice")
        given[name] = value
    for name in free:
        if name.strip() not in PARAMETERS:
            raise ValueError(f"--free {name}: not a plant parameter; free one of "
                             f"{', '.join(PARAMETERS)}")
        if name.strip() in given:
            raise ValueError(f"--free {name}: also given to --fix; give one")
        fixed.pop(name.strip(), None)
    fixed.update(given)
    try:
        check_fixed(fixed)
    except IdentificationError as exc:
        item = f"{exc.field}={given[exc.field]:g}" if exc.field in given else exc.field
        raise ValueError(f"--fix {item}: {str(exc).partition(': ')[2]}") from None
    return fixed


def identify_cmd(
    data: Annotated[Path, typer.Argument(help="Recorded run (CSV written by sea-fmu run).")],
    scenario: Annotated[Path | None, typer.Option(
        "--scenario", help="The scenario that recorded DATA (plant instance, omega_max, "
        "spring geometry, and the controller's design as the starting point).")] = None,
    fix: Annotated[list[str] | None, typer.Option(
        "--fix", metavar="NAME=VALUE",
        help="Hold J_A, b_f, K_pv, K_iv, K_s or T_d at a value (SI). Default: K_s at "
             "its datasheet (Table 1) value.")] = None,
    free: Annotated[list[str] | None, typer.Option(
        "--free", metavar="NAME",
        help="Estimate a parameter fixed by default (K_s: needs the torque and phi_A or "
             "omega_A recorded).")] = None,
    output: Annotated[list[str] | None, typer.Option(
        "--output", metavar="VARIABLE",
        help="Plant output to fit (tau_L_meas, tau_L, phi_A, omega_A; repeatable). "
             "Default: the torque and phi_A (else omega_A), those recorded.")] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", help="Folder for params.json, the report and the plots (default: "
        "<DATA folder>/<DATA stem>_ident/).")] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Do not write PNG plots.")]
    = False,
) -> None:
    """Identify the plant (J_A, b_f, K_pv, K_iv, K_s, delay T_d) from a recorded run."""
    from sea_fmu import progress
    from sea_fmu.core.errors import SeaFmuError
    from sea_fmu.ident import identified_here, identify

    try:
        fixed = parse_fixed(fix or [], free or [])
    except ValueError as exc:
        fail(str(exc))
    try:
        with progress.phase(f"identify: fitting {data.name}"):
            ident = identify(data, fixed=fixed, scenario=scenario,
                             outputs=tuple(output) if output else None)
    except SeaFmuError as exc:
        fail_lines([f"{data}: {exc}", "nothing was identified"], EXIT_INPUT)
    from sea_fmu.cosim.results_folder import OutputError, Staging

    target = out if out is not None else data.parent / f"{data.stem}_ident"
    try:  # written beside --out, then put in its place whole (cosim.results_folder)
        with Staging(target) as staging:
            paths = [target / p.name for p in ident.write(staging.path, plots=not no_plots)]
            staging.commit()
    except OutputError as exc:
        fail(f"--out: {exc}; nothing was written")
    except (OSError, ValueError) as exc:
        fail(f"--out {target}: cannot write the results: {exc}")
    for line in ident.summary_lines():
        typer.echo(line)
    for line in identified_here(set(ident.fit["outputs"]), ident.fixed, ident.undetermined):
        typer.echo(line)
    typer.echo(f"parameter file: {paths[0]}")
    typer.echo(f"report: {target / 'identify.md'} (with what a fixed-load record can "
               f"identify, and why)")
