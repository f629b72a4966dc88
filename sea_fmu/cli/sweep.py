"""``sea-fmu sweep``: run a scenario's ``sweep:`` section (robustness, Monte Carlo).

A typer command function; :mod:`sea_fmu.cli.app` registers it
(``app.command("sweep")(sweep_cmd)``). Like the rest of the CLI it only prints
and picks exit codes: 0 every row written (failed runs are rows, and do not
change the exit code), 1 a worker could not run the sweep, 2 bad input (the
scenario, a file it names or its ``sweep:`` section, one ``file:line: path:
message`` line per problem, a swept value of the wrong type or range naming the
sample; a sweep past ``MAX_SWEEP_RUNS`` or ``MAX_TOTAL_STEPS``; a journal that is
not this sweep's, saying what changed or naming its ``file:line``; an output
folder that cannot be written), always before any run.
Ctrl-C keeps the finished rows in ``rows.jsonl`` (``--resume`` continues).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sea_fmu.cli.errors import EXIT_INPUT, EXIT_SIMULATION, fail_lines
from sea_fmu.cli.options import DEFAULT_PLOT_FORMAT, PlotFormat

__all__ = ["sweep_cmd"]


def _variance_note(variance: dict, variant: str, metric: str, family: float) -> str:
    """``; most variance: P (eta^2 0.84)`` if a parameter explains a significant share (at
    the ``family`` level, like the Spearman note)."""
    from sea_fmu.sweep.results import share_level

    v = variance.get(variant, {})
    shares = {p: x for p, x in v.get("shares", {}).get(metric, {}).items() if x == x}
    if not shares or v.get("bins") is None:
        return ""
    p = max(shares, key=shares.get)
    if not shares[p] >= share_level(v.get("n", 0), v["bins"], family):
        return ""
    return f"; most variance: {p} (eta^2 {shares[p]:.2f})"


def _fmt(x) -> str:
    return f"{x:.6g}" if isinstance(x, float) else str(x)


def sweep_cmd(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file with a sweep: section.")],
    out: Annotated[Path | None, typer.Option(
        "--out", help="Output folder (default results/<scenario name>/sweep/).")] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", min=1, help="Worker processes (default: every core); with --dask local, "
        "the cluster's workers.")] = None,
    dask: Annotated[str | None, typer.Option(
        "--dask", metavar="ADDRESS|local", help="Run on a Dask cluster: a scheduler address "
        "(tcp://host:8786) or 'local' (start a LocalCluster).")] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the sweep in --out: run only the missing rows.")] = False,
    native: Annotated[bool, typer.Option(
        "--native", help="Use the native C builds of the built-in FMUs.")] = False,
    only: Annotated[int | None, typer.Option(
        "--only", metavar="INDEX", min=0, help="Run sample INDEX alone (every variant) and "
        "print its rows; writes nothing.")] = None,
    stop_time: Annotated[float | None, typer.Option(
        "--stop-time", help="Override the scenario's stop time, in seconds.")] = None,
    samples: Annotated[int | None, typer.Option(
        "--samples", min=1, help="Override the sweep's sample count (not for method grid): "
        "a shorter or longer study, its samples drawn afresh.")] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Do not write the figures.")]
    = False,
    plot_format: PlotFormat = DEFAULT_PLOT_FORMAT,
):
    """Run every sample of a scenario's sweep: section in every variant; write the table."""
    from sea_fmu.sweep.threads import one_thread

    one_thread()  # before numpy loads: the checks and statistics on one thread, as the workers
    from sea_fmu.core.errors import SeaFmuError
    from sea_fmu.sweep.adapter import ScenarioError
    from sea_fmu.sweep.results import JournalError
    from sea_fmu.sweep.run import (
        DaskExecutor,
        LocalExecutor,
        WorkerError,
        run_only,
        run_sweep,
    )
    from sea_fmu.sweep.spec import SweepError, load_sweep

    try:
        sweep = load_sweep(scenario, native=native, stop_time=stop_time, samples=samples)
        for note in sweep.prepared.scenario.notes:  # an old key name, once per sweep
            typer.echo(f"warning: {note}", err=True)
        executor = DaskExecutor(dask, workers) if dask else LocalExecutor(workers)
        if only is not None:
            rows = run_only(sweep, only, executor if dask else None)
            for r in rows:
                values = ", ".join(f"{k}={_fmt(v)}" for k, v in
                                   {**r["parameters"], **r["seeds"]}.items())
                typer.echo(f"sample {r['sample']} {r['variant']}: {r['status']}"
                           + (f" ({r['error']})" if r["error"] else "") + f"; {values}")
                for k, v in r["metrics"].items():
                    typer.echo(f"  {k} = {v!r}")
            return
        target = out if out is not None else Path("results") / sweep.prepared.scenario.name \
            / "sweep"
        typer.echo(f"{sweep.n_samples} samples x {len(sweep.variants)} variants "
                   f"({', '.join(sweep.variants)}) = {sweep.n_runs} runs on "
                   f"{'Dask ' + dask if dask else f'{executor.workers} local processes'}", err=True)
        try:
            res = run_sweep(sweep, target, executor, resume=resume, plots=not no_plots,
                            plot_format=plot_format.value)
        except KeyboardInterrupt:
            from sea_fmu.cosim.results_folder import incomplete_path

            inc = incomplete_path(target)  # a sweep into a folder that held results
            where = inc if (inc / "rows.jsonl").is_file() else target
            typer.echo(f"sea-fmu: the finished rows are in {where}/rows.jsonl; --resume "
                       f"continues", err=True)
            raise
    except (SweepError, ScenarioError) as exc:
        fail_lines(exc.problems, EXIT_INPUT)
    except JournalError as exc:
        fail_lines([exc], EXIT_INPUT)
    except WorkerError as exc:
        fail_lines([exc], EXIT_SIMULATION)
    except (SeaFmuError, OSError) as exc:
        fail_lines([exc], EXIT_INPUT)
    counts = ", ".join(f"{n} {s}" for s, n in sorted(res.counts.items()))
    rate = f" ({res.ran / res.seconds:.1f} runs/s)" if res.ran and res.seconds else ""
    typer.echo(f"{len(res.table.rows)} rows: {counts}; {res.ran} run now in "
               f"{res.seconds:.1f} s{rate}")
    for r in res.pass_rates:
        unit = sweep.column_unit(r["metric"])
        limit = r["limit"] + (f" {unit}" if unit not in ("", "1") else "")
        typer.echo(f"pass: {r['variant']}: {limit}: {r['passed']}/{r['runs']} "
                   f"({100 * r['rate']:.1f} %)" if r["runs"] else
                   f"pass: {r['variant']}: {limit}: no runs")
    from sea_fmu.sweep.results import significance_level

    family = 0.05 / max(1, len(res.table.parameters))  # the largest of them is tested
    for v, per_metric in res.sensitivity.items():
        level = significance_level(sum(1 for r in res.table.rows
                                       if r["variant"] == v and r["status"] == "ok"), family)
        for m, rho in per_metric.items():
            finite = {p: r for p, r in rho.items() if r == r}
            if finite:
                p = max(finite, key=lambda k: abs(finite[k]))
                note = "" if abs(finite[p]) >= level else \
                    f", not significant: |rho| < {level:.2f}"
                typer.echo(f"sensitivity: {v}: {m}: most to {p} (Spearman "
                           f"{finite[p]:+.2f}{note}){_variance_note(res.variance, v, m, family)}")
    typer.echo(f"wrote {target}/sweep.csv, sweep.parquet, sweep.json"
               + (f" and {len(res.files) - 3} plots" if len(res.files) > 3 else ""))
