"""The ``sea-fmu`` command line: a thin layer over the library.

Only this module prints and chooses exit codes: 0 ok, 1 simulation failed,
2 bad input (one line per problem, no traceback), 130 interrupted by Ctrl-C
(SIGINT) and 143 by SIGTERM (``128 +`` the signal, the shell's convention),
after ``sea-fmu: interrupted``. Every command runs inside :class:`_Guarded`:
SIGTERM is handled like Ctrl-C (a run stops at the end of its current step,
nothing is half written), and a ``MemoryError``, ``OverflowError`` or
``RecursionError`` that a limit of :mod:`sea_fmu.cosim.limits` did not prevent
is one line and exit 1, never a traceback.
"""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading
import warnings
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperGroup

from sea_fmu import __version__, progress
from sea_fmu.cli.errors import EXIT_SIMULATION, fail, run_errors
from sea_fmu.cli.options import DEFAULT_PLOT_FORMAT, PlotFormat
from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.waiting import ignored_from_start


def _raise_interrupted(signum, frame):
    from sea_fmu.cosim.interrupt import Interrupted

    raise Interrupted(signum)


class _Guarded(TyperGroup):
    """The command group: interrupts and resource errors become a line and an exit code.

    Typer itself turns a ``KeyboardInterrupt`` into a silent exit 130; here it
    prints ``sea-fmu: interrupted`` first, and SIGTERM (by default an immediate
    death that leaves temporary folders behind) raises the same interrupt, so
    cleanup runs and the exit code is 143.
    """

    def invoke(self, ctx):
        previous = None
        if (threading.current_thread() is threading.main_thread()
                and not ignored_from_start(signal.SIGTERM)):  # started ignoring it: still
            previous = signal.signal(signal.SIGTERM, _raise_interrupted)
        try:
            with progress.reporting(progress.terminal()):  # stderr, when a terminal
                return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            signum = getattr(exc, "signum", signal.SIGINT)
            how = "" if signum == signal.SIGINT else f" ({signal.Signals(signum).name})"
            typer.echo(f"sea-fmu: interrupted{how}", err=True)
            raise typer.Exit(128 + signum) from None
        except MemoryError:
            fail("out of memory; no result was written (an input asks for more than this "
                 "machine has: please report it, a limit should have refused it)",
                 EXIT_SIMULATION)
        except (OverflowError, RecursionError) as exc:
            fail(f"a number or a structure is out of range ({type(exc).__name__}: {exc}); "
                 f"no result was written", EXIT_SIMULATION)
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)


app = typer.Typer(cls=_Guarded, add_completion=False, no_args_is_help=True,
                  help="Design, co-simulate and test the torque and impedance control of a "
                       "cable-driven series elastic actuator: FMUs (FMI 2.0 and 3.0, "
                       "co-simulation and Model Exchange, native C or pythonfmu), scenario "
                       "runs and sweeps, identification, a rig for hardware in the loop, and "
                       "the paper's report.")


def _version(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", callback=_version,
                                                is_eager=True, help="Print the version.")] = False):
    pass


_PARAMS_HELP = ("Parameter file (sea-fmu-params JSON, e.g. from sea-fmu identify): design "
                "for the plant it describes (its J_A, b_f, K_s, K_pv, K_iv, T_d become the "
                "design's plant parameters); --set overrides it.")


def _file_settings(params: Path | None, accepted) -> dict[str, float]:
    """A parameter file's values as design settings (the same names: design for this plant).

    ``T_d = 0`` is the designs' default and is dropped where ``accepted`` lacks ``T_d``;
    any other value the command cannot take is refused by the caller's own check.
    """
    if params is None:
        return {}
    from sea_fmu.core.params import load_param_file

    values = load_param_file(params)
    return {k: v for k, v in values.items() if k in accepted or not (k == "T_d" and v == 0.0)}


def _delay_lines(settings: dict[str, float]) -> tuple[list[str], dict | None]:
    """What the delay costs (core.synthesis.delay_cost), for a design with ``T_d > 0``."""
    if not settings.get("T_d"):
        return [], None
    from dataclasses import asdict

    from sea_fmu.core.params import DesignWeights, SeaParams
    from sea_fmu.core.synthesis import PADE_ORDER, delay_cost

    sea = SeaParams(**{k: v for k, v in settings.items()
                       if k in ("J_A", "b_f", "K_s", "K_pv", "K_iv", "T_d")})
    weights = DesignWeights(**{k: v for k, v in settings.items() if k in ("rho", "lam", "k")})
    cost = delay_cost(sea, weights, pade_order=int(settings.get("pade_order", PADE_ORDER)))
    return cost.describe(), asdict(cost)


@app.command()
def design(
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="NAME=VALUE",
        help="Override J_A, b_f, K_s, K_pv, K_iv, T_d, rho, lam, k, Kp, Ki, Ts or "
             "pade_order (SI units).")] = None,
    params: Annotated[Path | None, typer.Option("--params", metavar="FILE",
                                                help=_PARAMS_HELP)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Synthesise the 2-DOF H2 and PI torque controllers and print their figures."""
    from sea_fmu.analysis.design_report import (
        SETTABLE,
        design_figures,
        format_table,
        parse_settings,
    )
    from sea_fmu.cosim.jsonsafe import jsonable

    try:
        settings = {**_file_settings(params, SETTABLE), **parse_settings(set_ or [])}
        unknown = [k for k in settings if k not in SETTABLE]
        if unknown:
            fail(f"{params}: parameters.{unknown[0]} = {settings[unknown[0]]:g}: sea-fmu design "
                 f"cannot design for it yet (it takes {', '.join(SETTABLE)})")
        fig = design_figures(settings)
        lines, cost = _delay_lines(settings)
    except SeaFmuError as exc:
        fail(str(exc))
    if as_json:
        if cost is not None:
            fig["delay_cost"] = cost
        typer.echo(json.dumps(jsonable(fig), indent=2, allow_nan=False))
    else:
        typer.echo(format_table(fig), nl=False)
        if lines:
            typer.echo("== what the input delay costs ==")
            for line in lines:
                typer.echo(f"  {line}")


@app.command()
def build(
    names: Annotated[list[str] | None, typer.Argument(
        help="FMUs to build (default: SeaPlant SeaController HumanArm; also "
             "SeaPlantBridge, SignalSource; with --native SeaPlantME, the Model Exchange "
             "plant).", show_default=False)] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Folder for the FMUs "
                                             "(default: the per-version cache).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Rebuild even if up to date.")] = False,
    native: Annotated[bool, typer.Option(
        "--native", help="Build native C FMUs (no Python needed in the host).")] = False,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="NAME=VALUE",
        help="With --native: the default of a design parameter (J_A, b_f, K_s, K_pv, K_iv, "
             "T_d, pade_order, rho, lam, k, Kp, Ki, Ts, T_f, method, "
             "compensator_cutoff_hz); the FMU's parameter can still be changed by the "
             "host.")] = None,
    params: Annotated[Path | None, typer.Option(
        "--params", metavar="FILE", help="With --native: " + _PARAMS_HELP)] = None,
    fmi: Annotated[str, typer.Option(
        "--fmi", metavar="2|3|both",
        help="With --native: the FMI version. 2: the FMI 2.0 co-simulation FMUs; 3: the "
             "FMI 3.0 co-simulation FMUs (in <out>/fmi3) and SeaPlantME, the plant as FMI "
             "3.0 Model Exchange (in <out>/me/fmi3); both: all of these and SeaPlantME as "
             "FMI 2.0 Model Exchange (<out>/me/fmi2). Name SeaPlantME to build it with "
             "--fmi 2. FMI 3.0 and ME FMUs are rebuilt when their inputs change "
             "(--force does not apply to them).")] = "2",
):
    """Build the FMUs (default: SeaPlant, SeaController and HumanArm)."""
    if (set_ or params) and not native:
        fail(f"{'--set' if set_ else '--params'}: only native FMUs (--native) take design "
             "defaults at build time; the Python FMUs take them as parameters")
    if not native and "SeaPlantME" in (names or []):
        fail("SeaPlantME: the Model Exchange plant is a native C FMU only; build it with "
             "--native")
    if fmi not in ("2", "3", "both"):
        fail(f"--fmi {fmi}: expected 2, 3 or both")
    if fmi != "2" and not native:
        fail(f"--fmi {fmi}: only the native FMUs (--native) are built as FMI 3.0 and Model "
             "Exchange; the Python (pythonfmu) FMUs are FMI 2.0 co-simulation")
    try:
        if native:
            from sea_fmu.fmu import native as native_mod

            accepted = native_mod.DESIGN_PARAMETERS
            settings = {**_file_settings(params, accepted),
                        **dict(item.partition("=")[::2] for item in set_ or [])}
            bad = [item for item in set_ or [] if "=" not in item]
            if bad:
                fail(f"--set {bad[0]}: expected NAME=VALUE")
            paths = _build_native(names, out, force, settings or None, fmi)
        else:
            from sea_fmu.fmu.build import GuardUnavailableWarning, build_fmus

            with warnings.catch_warnings():  # said once below, from paths.notes
                warnings.simplefilter("ignore", GuardUnavailableWarning)
                paths = build_fmus(out, names=names or None, force=force)
    except (SeaFmuError, ValueError, OSError) as exc:
        fail(str(exc))
    for name, path in paths.items():
        typer.echo(f"{name}: {path}")
    for note in getattr(paths, "notes", ()):
        typer.echo(f"sea-fmu: note: {note}", err=True)


class _Built(dict):
    """Label -> path of what a build made, with the notes of the FMI 2.0 build."""

    notes: tuple = ()


def _build_native(names, out, force, settings, fmi) -> _Built:
    """The native FMUs of ``sea-fmu build --native --fmi``: label -> path.

    FMI 2.0 co-simulation FMUs are labelled by name (as before), the others
    ``<name> (FMI 3.0)``, ``SeaPlantME (FMI 2.0 ME)`` and ``SeaPlantME (FMI 3.0 ME)``.
    """
    from sea_fmu.fmu.native import build_native_fmus
    from sea_fmu.fmu.native3 import build_fmi3_fmus, build_me_fmus

    fmi2, fmi3 = fmi in ("2", "both"), fmi in ("3", "both")
    cs_names = None if not names else [n for n in names if n != "SeaPlantME"]
    want_me = ("SeaPlantME" in names) if names else fmi3
    out = Path(out) if out is not None else None
    built = _Built()
    if fmi2 and cs_names != []:
        paths = build_native_fmus(out, names=cs_names, force=force, settings=settings)
        built.update(paths)
        built.notes = tuple(getattr(paths, "notes", ()))
    if fmi3 and cs_names != []:
        paths3 = build_fmi3_fmus(None if out is None else out / "fmi3",
                                 names=cs_names, settings=settings)
        built.update({f"{n} (FMI 3.0)": p for n, p in paths3.items()})
    if want_me:
        versions = (["2.0"] if fmi2 else []) + (["3.0"] if fmi3 else [])
        me = build_me_fmus(None if out is None else out / "me", versions=versions)
        built.update({f"SeaPlantME (FMI {v} ME)": p for v, p in me.items()})
    return built


# -- commands registered by other modules go below this line --


@contextlib.contextmanager
def _fmu_log_to_stderr():
    """Print the FMU messages that no run claims (logged outside a run) to stderr."""
    from sea_fmu.cosim import fmi

    def show(instance, status, category, message):
        progress.echo(f"[{status}] {instance}: {message}")

    previous = fmi.set_unclaimed_handler(show)
    try:
        yield
    finally:
        fmi.set_unclaimed_handler(previous)


@app.command("run")
def run_command(
    scenario: Annotated[Path, typer.Argument(help="Scenario file (YAML).")],
    out: Annotated[Path | None, typer.Option(
        "--out", help="Results folder (default results/<scenario name>/).")] = None,
    stop_time: Annotated[float | None, typer.Option(
        "--stop-time", help="Override the scenario's stop time, in seconds.")] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Do not write the figures.")] = False,
    variant: Annotated[list[str] | None, typer.Option(
        "--variant", metavar="NAME", help="Run only this variant (repeatable).")] = None,
    native: Annotated[bool, typer.Option(
        "--native", help="Use the native C builds of the built-in FMUs.")] = False,
    realtime: Annotated[bool, typer.Option(
        "--realtime", help="Pace the steps to the wall clock; report lateness.")] = False,
    overrun_budget: Annotated[int, typer.Option(
        "--overrun-budget", min=0,
        help="With --realtime: overruns allowed in any --overrun-window steps; one more "
             "fails the run.")] = 50,
    overrun_window: Annotated[int, typer.Option(
        "--overrun-window", min=1,
        help="With --realtime: the window of the overrun budget, in steps.")] = 1000,
    rt_priority: Annotated[int, typer.Option(
        "--rt-priority", min=0, max=99,
        help="With --realtime, native FMUs (paced in C): ask for SCHED_FIFO at this "
             "priority and locked memory (0: no; the run says what it got).")] = 0,
    parquet: Annotated[bool, typer.Option(
        "--parquet", help="Also write <variant>.parquet beside each CSV.")] = False,
    plot_format: PlotFormat = DEFAULT_PLOT_FORMAT,
):
    """Co-simulate every variant of a scenario; write CSV, metrics.json and plots."""
    from sea_fmu.core.params import check_integer
    from sea_fmu.cosim.limits import MAX_STEPS
    from sea_fmu.cosim.realtime import MAX_BUDGET, MAX_RT_PRIORITY, realtime_summary
    from sea_fmu.cosim.runner import (
        VariantFailedError,
        prepare,
        run,
        summary_lines,
        warning_lines,
    )

    try:  # at most one overrun per step: a budget above the window is a typo, not a setting
        check_integer("--overrun-window", overrun_window, minimum=1, maximum=MAX_STEPS)
        check_integer("--overrun-budget", overrun_budget, minimum=0,
                      maximum=min(overrun_window, MAX_BUDGET))
        check_integer("--rt-priority", rt_priority, minimum=0, maximum=MAX_RT_PRIORITY)
    except SeaFmuError as exc:
        fail(str(exc))
    with run_errors(str(scenario), "result"), _fmu_log_to_stderr():
        prepared = prepare(scenario, out_dir=out, stop_time=stop_time,
                           variants=variant or None, native=native)
        for line in prepared.skipped:  # before simulating: a short run is a quick look
            typer.echo(f"note: {line}", err=True)
        try:
            res = run(prepared, plots=not no_plots, plot_format=plot_format.value,
                      realtime=realtime, overrun_budget=overrun_budget,
                      overrun_window=overrun_window, rt_priority=rt_priority, parquet=parquet,
                      status=progress.echo if realtime else None)  # beside the status line
        except VariantFailedError as exc:
            paced = getattr(exc.cause, "realtime", None)
            if paced is not None:  # a failed paced run's figures too
                typer.echo(f"{exc.variant}: realtime: {realtime_summary(paced)}", err=True)
            fail(_variant_failed(exc), EXIT_SIMULATION)
    for line in warning_lines(res):
        typer.echo(line, err=True)
    for line in summary_lines(res):
        typer.echo(line)
    typer.echo(f"results: {res.out_dir}")


def _variant_failed(exc) -> str:
    """``sea-fmu run``'s line for a failed variant: what failed, what was written."""
    if exc.written:
        n = len(exc.written) + len(exc.not_written)
        kept = (f"results of {len(exc.written)} of {n} variants written: "
                f"{', '.join(exc.written)} (in {exc.out_dir}); not written: "
                f"{', '.join(exc.not_written)}")
    else:
        kept = "no result was written"
    if exc.target is not None and exc.out_dir != exc.target and exc.target.exists():
        kept += f"; {exc.target} is as it was"
    return f"simulation failed: {exc}; {kept}"


@app.command("validate")
def validate_command(
    scenarios: Annotated[list[Path], typer.Argument(help="Scenario files (YAML).")],
):
    """Check scenario files as run does, without running.

    The file, its variables against the FMUs, the built-in FMUs' parameters in
    every run, the controller's step rule and the limits, and a sweep: section as
    sea-fmu sweep reads it; counts the runs (variants x grid values, and the
    sweep's samples x variants); warns of sources above the Nyquist frequency of
    the step.
    """
    from sea_fmu.cosim.runner import validate_files
    from sea_fmu.sweep.spec import load_sweep

    ok, problems, warnings = validate_files(scenarios, sweep_check=load_sweep)
    for line in ok:
        typer.echo(line)
    for line in warnings:
        typer.echo(f"warning: {line}", err=True)
    for line in problems:
        typer.echo(line, err=True)
    if problems:
        fail(f"{len(problems)} problem(s)")


@app.command("report")
def report_command(
    out: Annotated[Path, typer.Option("--out", help="Report folder.")] = Path("results/report"),
    quick: Annotated[bool, typer.Option("--quick", help="Shortened runs (a smoke test).")] = False,
    native: Annotated[bool, typer.Option("--native", help="Use the native C FMUs.")] = False,
    plot_format: PlotFormat = DEFAULT_PLOT_FORMAT,
):
    """Run the paper's scenarios and write a Markdown report with figures."""
    from sea_fmu.report.paper import build_report

    with run_errors("the paper's scenarios", "report"):
        build_report(out, quick=quick, progress=True, native=native,
                     plot_format=plot_format.value)
    typer.echo(f"report: {out / 'report.md'}")


from sea_fmu.cli.identify import identify_cmd  # noqa: E402
from sea_fmu.cli.rig import rig  # noqa: E402
from sea_fmu.cli.ssp import export_ssp_cmd  # noqa: E402
from sea_fmu.cli.sweep import sweep_cmd  # noqa: E402

app.command()(rig)
app.command("export-ssp")(export_ssp_cmd)
app.command("sweep")(sweep_cmd)
app.command("identify")(identify_cmd)


def main() -> None:
    """Entry point of the ``sea-fmu`` console script."""
    try:
        app()
    except KeyboardInterrupt:  # outside a command (while typer parses the arguments)
        typer.echo("sea-fmu: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
