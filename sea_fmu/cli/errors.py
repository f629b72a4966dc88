"""Exit codes and error messages of every sea-fmu command: one mapping for the CLI.

0 ok, 1 a run failed (:data:`EXIT_SIMULATION`), 2 bad input (:data:`EXIT_INPUT`);
130 and 143 for Ctrl-C and SIGTERM (:mod:`sea_fmu.cli.app`). Messages go to stderr
prefixed ``sea-fmu:``; nothing below the CLI prints.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable

import typer

from sea_fmu.core.errors import SeaFmuError

__all__ = ["EXIT_OK", "EXIT_SIMULATION", "EXIT_INPUT", "fail", "fail_lines", "run_errors"]

EXIT_OK, EXIT_SIMULATION, EXIT_INPUT = 0, 1, 2


def fail(message: str, code: int = EXIT_INPUT) -> None:
    """Print ``message`` to stderr and exit with ``code``."""
    typer.echo(f"sea-fmu: {message}", err=True)
    raise typer.Exit(code)


def fail_lines(lines: Iterable[object], code: int = EXIT_INPUT) -> None:
    """Print each of ``lines`` as one ``sea-fmu:`` line (whitespace folded) and exit."""
    for line in lines:
        typer.echo(f"sea-fmu: {' '.join(str(line).split())}", err=True)
    raise typer.Exit(code)


@contextlib.contextmanager
def run_errors(source: str, product: str):
    """Exit codes of the commands that co-simulate: bad input 2, failed run 1.

    Parameters
    ----------
    source : str
        What was read (named with the scenario problems).
    product : str
        What would have been written (``"result"``, ``"report"``).
    """
    from sea_fmu.core.inputfile import InputFileError
    from sea_fmu.cosim.plan import SimulationError
    from sea_fmu.cosim.runner import OutputError
    from sea_fmu.cosim.scenario.schema import ScenarioError

    try:
        yield
    except ScenarioError as exc:
        for line in exc.problems:
            typer.echo(line, err=True)
        fail(f"{len(exc.problems)} problem(s) in {source}; nothing was run")
    except OutputError as exc:
        fail(f"--out: {exc}; nothing was run")
    except InputFileError as exc:  # a file read on the way (core.inputfile): bad input
        fail(f"{exc}; no {product} was written")
    except SimulationError as exc:
        fail(f"simulation failed: {exc}; no {product} was written", EXIT_SIMULATION)
    except (SeaFmuError, OSError) as exc:
        fail(f"run failed: {exc}; no {product} was written", EXIT_SIMULATION)
