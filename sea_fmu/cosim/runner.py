"""Run a scenario: every variant through the master, metrics, CSV/JSON/PNG results.

:func:`run` is the Python API behind ``sea-fmu run``::

    >>> from sea_fmu.cosim.runner import run                          # doctest: +SKIP
    >>> res = run("scenarios/load_fixed_sine.yaml", stop_time=2.0)  # doctest: +SKIP
    >>> res["two_dof"].metrics["tracking"]["rms_error"]         # doctest: +SKIP
    >>> res["two_dof"].data["plant.tau_L"]                      # doctest: +SKIP

Results, in ``out_dir`` (default ``results/<name>/``):

* ``<variant>.csv`` — first column ``time`` [s], then ``<instance>.<variable>``;
  numbers, time included, are written as the shortest text that reads back to
  the same float (Python ``repr``), so the times are those of the Parquet record
  exactly; the same scenario and seeds give byte-identical files;
* ``units.json`` — column name -> unit (from the FMUs' model descriptions);
* ``metrics.json`` — per variant: its parameter overrides and every metric;
* ``<metric>.png`` (or ``.svg``, ``.pdf``): one figure per metric that draws, over
  every variant (:mod:`sea_fmu.plots`): reference, outputs, commands on one scale and
  errors for ``tracking``, a Bode plot of the estimates against the theoretical ``G1``
  for ``frf``, torque against handle angle for ``stiffness`` and the signal with its
  extrema for ``damping``; written with the last variant.

The results replace ``out_dir`` whole (:mod:`sea_fmu.cosim.results_folder`): they
are written into a new folder beside it (``.<out>.new-<pid>-*``), which takes the old
folder's place only when every variant is written, so ``out_dir`` never mixes two
runs (no Parquet of an earlier run beside a new CSV, no CSV of a variant this run did
not run). Each CSV grows chunk by chunk in a temporary folder (``.<out>.tmp-<pid>-*``,
:mod:`sea_fmu.cosim.record`) while its variant runs, and the variant's files are
moved into the new folder as soon as it has finished, all or none (:func:`_commit`): its
CSV (and Parquet), with the last one the figures over every variant,
``units.json``, and last ``metrics.json``, rewritten each time with every variant
written so far. A variant that fails does not discard the ones before it
(:class:`VariantFailedError` names it and lists those written; ``metrics.json`` then
says which were not, under ``"incomplete"``, a key that only a run that did not write
every variant has): the new folder, with them, goes to ``out_dir`` if that held no
results, else to ``<out>.incomplete``, and ``out_dir`` is left exactly as it was; so
it is after Ctrl-C or SIGTERM. Before a run, ``out_dir`` is checked (exit 2 if it is a
file, not writable, or holds what sea-fmu did not write) and the temporary folders
that killed runs left beside it are cleaned up.

Every run is bounded before it starts (:mod:`sea_fmu.cosim.limits`): steps per
run and in total, and the values it keeps (:func:`~.scenario.check_costs`).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
import stat
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu import __version__
from sea_fmu import progress as _progress
from sea_fmu.analysis import metrics
from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.inputfile import InputFileError
from sea_fmu.cosim.compiled import CompiledLoopUnsupported, run_as_master
from sea_fmu.cosim.fmi import ModelInfo
from sea_fmu.cosim.forked import ForkedCall
from sea_fmu.cosim.interrupt import deferred
from sea_fmu.cosim.jsonsafe import jsonable
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.plan import SimulationError
from sea_fmu.cosim.realtime import (
    DEFAULT_BUDGET,
    DEFAULT_WINDOW,
    Pacer,
    Pacing,
    paced_gc,
    realtime_summary,
)
from sea_fmu.cosim.record import (
    ArraySink,
    CsvSink,
    DecimatedSink,
    NpySink,
    ParquetSink,
    Tee,
    record_dtype,
)
from sea_fmu.cosim.results_folder import (
    OutputError,
    Staging,
    WriteError,
    check_out,
    temp_prefix,
)
from sea_fmu.cosim.scenario.checks import check_costs, scenario_warnings, validate_against_fmus
from sea_fmu.cosim.scenario.fmus import effective_parameters, run_plan
from sea_fmu.cosim.scenario.load import load_scenario
from sea_fmu.cosim.scenario.schema import Scenario, ScenarioError, Variant, split_ref
from sea_fmu.cosim.tempdirs import make_temp_dir
from sea_fmu.plots import check_format, warm_up

__all__ = ["RunResult", "VariantResult", "Prepared", "prepare", "run", "effective_parameters",
           "compute_metrics", "write_csv", "write_plots", "build_master",
           "VariantFailedError"]


@dataclass
class VariantResult:
    """One variant's run.

    Attributes
    ----------
    name : str
        Variant name (the CSV's stem).
    overrides : dict
        ``"inst.param" -> value`` applied in this run.
    data : numpy.ndarray
        Structured array, ``time`` first, then ``"inst.var"``.
    metrics : dict
        Metric name -> figures (JSON-ready; a metric that could not be computed
        holds ``{"error": reason}``).
    extras : dict
        Metric name -> arrays for plots (FRF estimates, theory curves, fits).
    messages : list of tuple
        ``(instance, status, message)`` of every non-OK message the FMUs logged.
    decimation : int
        ``1``: ``data`` is the whole record (or its map); ``d > 1``: a streamed run's
        copy of every ``d``-th row and the last (the CSV holds every row).
    engine : str
        What stepped the run: ``"compiled"`` (:mod:`sea_fmu.cosim.compiled`, every
        instance a native FMU) or ``"python"`` (:class:`~sea_fmu.cosim.master.Master`).
    """

    name: str
    overrides: dict[str, Any]
    data: np.ndarray
    metrics: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)
    messages: list[tuple[str, str, str]] = field(default_factory=list)
    engine: str = "python"
    decimation: int = 1


@dataclass
class RunResult:
    """All variants of a scenario run.

    Attributes
    ----------
    scenario : Scenario
        The scenario as run (``stop_time`` applied).
    variants : dict
        Variant name -> :class:`VariantResult`, in run order.
    out_dir : Path or None
        Where the files went (``None`` if not written).
    files : list of Path
        The files written.
    units : dict
        Column -> unit.
    """

    scenario: Scenario
    variants: dict[str, VariantResult]
    out_dir: Path | None = None
    files: list[Path] = field(default_factory=list)
    units: dict[str, str] = field(default_factory=dict)
    #: What is valid but probably not meant (:func:`~.scenario.scenario_warnings`).
    warnings: list[str] = field(default_factory=list)
    #: Metrics the run skipped, and why (:meth:`~.scenario.Scenario.skipped_metrics`).
    skipped: list[str] = field(default_factory=list)

    def __getitem__(self, name: str) -> VariantResult:
        return self.variants[name]

    @property
    def metrics(self) -> dict[str, dict[str, Any]]:
        """Variant name -> metrics."""
        return {n: v.metrics for n, v in self.variants.items()}

    def metrics_document(self, incomplete: dict[str, Any] | None = None) -> dict[str, Any]:
        """The content of ``metrics.json`` (``incomplete``: the run did not write every
        variant, yet or at all: ``written``, ``not_written`` and ``failed``)."""
        sc = self.scenario
        extra = {} if incomplete is None else {"incomplete": incomplete}
        return _jsonable({
            "scenario": sc.name,
            "description": sc.description.strip(),
            "sea_fmu_version": __version__,
            "time": {"start": sc.time.start, "stop": sc.time.stop, "step": sc.time.step,
                     "output_interval": sc.time.output_interval or sc.time.step},
            "coupling": sc.coupling.method,
            "variants": {n: {"overrides": v.overrides, "metrics": v.metrics}
                         for n, v in self.variants.items()},
            **extra,
        })


# ----------------------------------------------------------------------------- helpers


def _jsonable(x: Any) -> Any:
    """metrics.json convention: non-finite figures become ``null``."""
    return jsonable(x, nonfinite=lambda v: None)


def build_master(sc: Scenario, infos: dict[str, ModelInfo], variant: Variant) -> Master:
    """The :class:`~sea_fmu.cosim.master.Master` for one variant of a checked scenario
    (on its :func:`~.scenario.run_plan`)."""
    return Master(run_plan(sc, infos, variant))


# ----------------------------------------------------------------------------- metrics


def compute_metrics(sc: Scenario, infos: dict[str, ModelInfo], variant: Variant,
                    data: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
    """Compute the scenario's metrics (all but the skipped) on one variant's recorded data.

    Returns
    -------
    figures : dict
        Metric name -> JSON-ready figures (``{"error": ...}`` if not computable).
    extras : dict
        Metric name -> arrays for the plots.
    """
    context = metrics.Context(lambda inst: effective_parameters(sc, infos, variant, inst))
    figures: dict[str, Any] = {}
    extras: dict[str, Any] = {}
    for name, m in sc.active_metrics():
        try:
            figures[name], extras[name] = metrics.compute(m, data, context)
        except (metrics.MetricError, SeaFmuError, ValueError, KeyError) as exc:
            figures[name] = {"kind": m.kind, "error": str(exc)}
            extras[name] = None
    return figures, extras


# ----------------------------------------------------------------------------- files


#: Rows converted to text at a time by :func:`write_csv` (bounds its memory).
CSV_CHUNK_ROWS = 1 << 14


def write_csv(path: Path, data: np.ndarray) -> None:
    """Write a structured array as CSV (header line, ``repr`` numbers, the time's too);
    the bytes a run's streamed :class:`~sea_fmu.cosim.record.CsvSink` writes."""
    sink = CsvSink(path, data.dtype.names)
    try:
        for i in range(0, data.shape[0], CSV_CHUNK_ROWS):
            sink.write(data[i:i + CSV_CHUNK_ROWS])
    finally:
        sink.close()


def _write_json(path: Path, doc: Any) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        json.dump(doc, fh, indent=2, allow_nan=False)
        fh.write("\n")


def check_writable(out_dir: Path) -> Path:
    """Raise :class:`OutputError` unless the results can replace what is at ``out_dir``
    (:func:`~sea_fmu.cosim.results_folder.check_out`: a folder or nothing, writable,
    holding sea-fmu results only); return its real path. Temporary folders that killed
    runs left beside it are cleaned up first."""
    return check_out(out_dir)


def check_targets(out_dir: Path, names: list[str], error: type = OutputError) -> None:
    """Raise ``error`` if a result file cannot replace what is at its place.

    Every target must be absent or a regular file (a folder or a FIFO named
    ``metrics.json`` cannot be replaced by a file).
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise error(f"cannot write results to {out_dir}: not a folder")
    for name in names:
        target = out_dir / name
        try:
            mode = os.lstat(target).st_mode
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise error(f"cannot write {target}: {exc.strerror or exc}") from None
        if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode)):  # a link itself is replaced
            raise error(f"cannot write {target}: a folder or another non-file is there")


class VariantFailedError(SimulationError):
    """A variant failed (or its results could not be written); those before it are written.

    The message is ``variant '<name>': <the failure>`` (instance, variable and time
    where the failure names them).

    Attributes
    ----------
    variant : str
        The variant that failed.
    written : list of str
        The variants whose results are in :attr:`out_dir`, whole, in run order.
    not_written : list of str
        The failed variant and those after it.
    out_dir : Path or None
        Where the written variants are: the results folder if it held no results before,
        else ``<results folder>.incomplete`` (:mod:`sea_fmu.cosim.results_folder`: the
        results folder itself is then as it was); None if none was written.
    target : Path or None
        The results folder (None: nothing was to be written).
    cause : BaseException
        The failure.
    """

    def __init__(self, variant: str, cause: BaseException, written: list[str],
                 not_written: list[str], out_dir: Path | None, target: Path | None = None):
        self.variant, self.cause = variant, cause
        if out_dir is None:
            written, not_written = [], [*written, *not_written]
        self.written, self.not_written, self.out_dir = list(written), list(not_written), out_dir
        self.target = target if target is not None else out_dir
        super().__init__(f"variant {variant!r}: {cause}")
        if isinstance(cause, SimulationError):
            self.instance, self.variable, self.time = cause.instance, cause.variable, cause.time


def _commit(tmp: Path, out_dir: Path, names: list[str]) -> list[Path]:
    """Move the files ``names`` from ``tmp`` into ``out_dir`` (the new results folder
    being written, :class:`~sea_fmu.cosim.results_folder.Staging`): all or none.

    Every target is checked first; the files they replace are kept in ``tmp`` until
    all are in place and put back if a move fails. SIGINT and SIGTERM are deferred
    meanwhile (:mod:`sea_fmu.cosim.interrupt`), so a run never leaves half of a
    variant's results. Each move is an :func:`os.replace`.

    Raises
    ------
    WriteError
        If a target cannot be replaced; ``out_dir`` is then as it was.
    """
    check_targets(out_dir, names, WriteError)
    out_dir.mkdir(parents=True, exist_ok=True)
    old = make_temp_dir(".replaced-", tmp)
    placed: list[str] = []  # new file in out_dir
    saved: list[str] = []   # previous file moved to old/
    with deferred():
        name = ""
        try:
            for name in names:
                target = out_dir / name
                if os.path.lexists(target):
                    os.replace(target, old / name)
                    saved.append(name)
                os.replace(tmp / name, target)
                placed.append(name)
        except OSError as exc:
            failed = out_dir / name
            for done in placed:
                (out_dir / done).unlink(missing_ok=True)
            for kept in saved:
                os.replace(old / kept, out_dir / kept)
            raise WriteError(f"cannot write {failed}: {exc.strerror or exc}; the results "
                             f"folder is as it was") from None
    return [out_dir / name for name in names]


# ----------------------------------------------------------------------------- run


@dataclass
class Prepared:
    """A scenario checked once, completely, with every command-line change applied.

    Attributes
    ----------
    scenario : Scenario
        The scenario as it will run (``stop_time`` and ``native`` applied).
    infos : dict
        Instance name -> :class:`~sea_fmu.cosim.fmi.ModelInfo`.
    runs : list of Variant
        The variants that will run (``variants`` applied).
    target : Path
        The results folder.
    write : bool
        Whether the files will be written.
    skipped : list of str
        Metrics the run will skip, and why (say so before running).
    """

    scenario: Scenario
    infos: dict[str, ModelInfo]
    runs: list[Variant]
    target: Path
    write: bool = True
    skipped: list[str] = field(default_factory=list)


def prepare(scenario_or_path: Scenario | str | Path, out_dir: str | Path | None = None,
            stop_time: float | None = None, variants: list[str] | None = None,
            write: bool = True, native: bool = False,
            keep_records: bool | None = None) -> Prepared:
    """Check a scenario with the command line's changes, before anything runs.

    Every change (``stop_time``, ``native``, ``variants``) is applied first and the
    result checked as a file that says the same would be (a ``stop_time`` that
    leaves a metric without samples skips the metric:
    :attr:`Prepared.skipped`); then the FMUs, the built-in parameters of every
    run, the costs and the results folder.

    ``keep_records`` says whether the runs' whole records will be kept in memory,
    which bounds their size (``MAX_RECORDED_VALUES``); default ``not write``
    (:func:`run` passes ``False`` with ``memmap``).

    Raises
    ------
    ScenarioError
        Listing every problem.
    OutputError
        If the results cannot be written to ``out_dir``.
    """
    sc = scenario_or_path if isinstance(scenario_or_path, Scenario) \
        else load_scenario(scenario_or_path)
    if stop_time is not None:
        sc = sc.with_stop(float(stop_time))
    if native:
        sc = sc.with_native()
    target = Path(out_dir) if out_dir is not None else Path("results") / sc.name
    if write:
        check_writable(target)
    infos = validate_against_fmus(sc)
    runs = sc.expand_variants()
    if variants:
        known = [v.name for v in runs]
        unknown = [v for v in variants if v not in known]
        if unknown:
            raise ScenarioError([f"{sc.where(('variants',))}: --variant: unknown variant "
                                 f"{', '.join(map(repr, unknown))}; known: {', '.join(known)}"])
        runs = [v for v in runs if v.name in variants]
    check_costs(sc, infos, len(runs), records_kept=not write if keep_records is None
                else keep_records)
    return Prepared(sc, infos, runs, target, write, sc.skipped_metrics())


def run(scenario_or_path: Prepared | Scenario | str | Path, out_dir: str | Path | None = None,
        stop_time: float | None = None, plots: bool = True,
        progress: bool | _progress.Progress | None = None,
        variants: list[str] | None = None, write: bool = True,
        native: bool = False, realtime: bool = False, overrun_budget: int = DEFAULT_BUDGET,
        memmap: str | Path | None = None,
        status: Callable[[str], None] | None = None, parquet: bool = False,
        overrun_window: int = DEFAULT_WINDOW, rt_priority: int = 0,
        plot_format: str = "png") -> RunResult:
    """Run every variant of a scenario and write its results.

    The record is streamed (:mod:`sea_fmu.cosim.record`): each variant's CSV grows in
    the temporary results folder while it runs. A record of at most
    :data:`IN_MEMORY_BYTES` is also kept whole (:attr:`VariantResult.data`), and its
    metrics and plots are computed from it; a longer one, when written or mapped, is
    not: its metrics come from streaming passes (each kind's ``Stream``) and its plots
    and :attr:`VariantResult.data` from a copy of every ``d``-th row
    (:attr:`VariantResult.decimation`, at most :data:`PLOT_ROWS` rows), so the run's
    memory does not grow with its length.

    Parameters
    ----------
    scenario_or_path : Prepared, Scenario or path
        From :func:`prepare` (then ``out_dir``, ``stop_time``, ``variants``,
        ``write`` and ``native`` were given there), a scenario from
        :func:`~sea_fmu.cosim.scenario.load.load_scenario`, or its file.
    out_dir : path, optional
        Results folder (default ``results/<scenario name>/``).
    stop_time : float, optional
        Override the scenario's stop time [s]; metrics it leaves without samples are
        skipped (:attr:`RunResult.skipped`).
    plots : bool
        Write the figures (:mod:`sea_fmu.plots`: one per metric that draws, over every
        variant, written with the last variant).
    plot_format : {"png", "svg", "pdf"}
        Their file format.
    progress : bool or sea_fmu.progress.Progress, optional
        Who hears of each step (building FMUs, each variant's steps, plots, the results
        put in place): default the current reporter (:func:`sea_fmu.progress.current`,
        silent unless a caller installed one, as ``sea-fmu`` does); ``True``: a status
        line on stderr when it is a terminal; ``False``: nobody.
    variants : list of str, optional
        Run only these variants (by name).
    write : bool
        Write the files (``False``: return the results only).
    native : bool
        Use the native C builds of the built-in FMUs (as ``native: true`` on
        every built-in instance).
    realtime : bool
        Pace the steps to the wall clock: in C when the compiled loop runs the variant
        (every FMU native), else :class:`sea_fmu.cosim.realtime.Pacer`; the lateness
        figures go into each variant's metrics as ``realtime`` (a failed variant's into
        metrics.json's ``incomplete.failed.realtime``).
    overrun_budget, overrun_window : int
        With ``realtime``: more than ``overrun_budget`` overruns in any
        ``overrun_window`` consecutive steps fail the run with
        :class:`~sea_fmu.cosim.realtime.RealtimeError`.
    rt_priority : int
        With ``realtime``, C pacer: 1..99 asks for SCHED_FIFO at that priority and
        locked memory (0: the scheduling as it is).
    memmap : path, optional
        A folder: each variant's whole record is streamed into
        ``<memmap>/<variant>.npy`` and :attr:`VariantResult.data` is a read-only
        :class:`numpy.memmap` of it, whatever its length (use it with ``write=False``
        for runs too long to keep in memory; the files stay, the caller removes them).
    parquet : bool
        With ``write``: also ``<variant>.parquet`` (the CSV's columns as float64,
        pyarrow), streamed likewise and moved in with the other files.
    status : callable, optional
        With ``realtime``: receives a status line every 10 s of wall time
        (:meth:`~sea_fmu.cosim.realtime.Pacer.status_line`), for long paced runs.

    A run whose every instance is a native FMU is stepped by
    the compiled loop (:func:`sea_fmu.cosim.compiled.run_as_master`: the same
    record bit for bit), any other by the Python master
    (:attr:`VariantResult.engine` says which).

    Returns
    -------
    RunResult

    Raises
    ------
    ScenarioError
        If the scenario is invalid (every problem listed).
    VariantFailedError
        If a variant fails (a :class:`~sea_fmu.cosim.plan.SimulationError`, naming the
        variant, and instance, variable and time where known): the variants before it
        are written whole, it and those after it are not (its ``written`` and
        ``not_written``).
    KeyboardInterrupt
        On Ctrl-C: the variants finished before it are written whole, no other file.
    """
    check_format(plot_format)  # before anything runs
    with _progress.reporting(_reporter(progress)):
        prep = scenario_or_path if isinstance(scenario_or_path, Prepared) else prepare(
            scenario_or_path, out_dir, stop_time, variants, write, native,
            keep_records=not write and memmap is None)
        pace = {"budget": overrun_budget, "window": overrun_window,
                "rt_priority": rt_priority, "status": status} if realtime else None
        return _run_prepared(prep, plots, plot_format, pace, memmap, parquet)


def _reporter(progress: bool | _progress.Progress | None) -> _progress.Progress | None:
    """``run(progress=...)``: a reporter, ``True`` (stderr if a terminal), ``False``
    (silent) or ``None`` (the current one, :func:`sea_fmu.progress.current`)."""
    if progress is None or isinstance(progress, _progress.Progress):
        return progress
    return _progress.terminal() if progress else _progress.SILENT


def _run_prepared(prep: Prepared, plots: bool, plot_format: str, pace: dict | None,
                  memmap, parquet: bool) -> RunResult:
    """The body of :func:`run`."""
    sc, infos, runs = prep.scenario, prep.infos, prep.runs
    results: dict[str, VariantResult] = {}
    tmp = staging = None
    if prep.write:
        staging = Staging(prep.target)
        tmp = make_temp_dir(temp_prefix(staging.out, "tmp"), staging.out.parent)
    if memmap is not None:
        Path(memmap).mkdir(parents=True, exist_ok=True)
    res = RunResult(sc, results, None, [], {}, scenario_warnings(sc, infos), prep.skipped)
    # the figures are drawn in a child forked now, which imports matplotlib meanwhile (not
    # beside a paced run: it would take the other core from it)
    figures = ForkedCall.start(functools.partial(warm_up, plot_format),
                               write_plots) \
        if tmp is not None and plots and pace is None else None
    writer = _Writer(res, prep.target, plots, tmp, [v.name for v in runs], plot_format,
                     figures) if tmp is not None else None
    if writer is not None:  # the variants' files go into the new folder, put in place whole
        writer.out_dir = staging.path
    try:
        for variant in runs:
            try:
                with _progress.bar(f"running {sc.name}: {variant.name}", sc.time.n_steps,
                                   "step") as update:
                    results[variant.name] = _run_variant(sc, infos, variant, pace, update,
                                                         tmp, memmap, parquet)
                res.units = _units(results, infos)
                if writer is not None:
                    writer.commit(variant.name)
            except BaseException as exc:  # Ctrl-C, MemoryError...: metrics.json says so too
                written = list(writer.written) if writer is not None else []
                kept = None
                if writer is not None:
                    writer.failed(variant.name, exc)
                    kept = _keep(staging, res)
                if isinstance(exc, ScenarioError | OutputError | InputFileError) \
                        or not isinstance(exc, SeaFmuError | OSError):
                    raise  # bad input (exit 2) or an interruption, not a failed variant
                results.pop(variant.name, None)
                raise VariantFailedError(
                    variant.name, exc, written, [v.name for v in runs][len(written):],
                    kept, staging.given if staging is not None else None) from exc
        if staging is not None:
            with _progress.phase(f"{sc.name}: results into {prep.target}"):
                _place(staging, res)
    finally:
        if figures is not None:
            figures.close()
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if staging is not None:
            staging.discard()
    return res


def _place(staging: Staging, res: RunResult) -> None:
    """Put the complete new results folder in place of the old (the run succeeded)."""
    out = staging.commit()
    res.out_dir = out
    res.files = sorted(out / p.name for p in res.files)


def _keep(staging: Staging, res: RunResult) -> Path | None:
    """The run failed: keep its variants written whole (``out`` or ``<out>.incomplete``,
    :meth:`~sea_fmu.cosim.results_folder.Staging.keep`); return where, or ``None``."""
    try:
        kept = staging.keep()
    except (OSError, SeaFmuError):
        return None
    if kept is not None:
        res.out_dir = kept
        res.files = sorted(kept / p.name for p in res.files)
    return kept


def _run_variant(sc: Scenario, infos, variant: Variant, pace: dict | None, update,
                 tmp: Path | None, memmap, parquet: bool) -> VariantResult:
    """Run one variant: its record streamed into ``tmp``, its metrics computed."""
    master = build_master(sc, infos, variant)
    pacing = Pacing(**pace) if pace is not None else None
    rec = _Recording(sc, infos, variant, master, tmp, memmap, parquet)
    try:
        data, engine = _step(master, pacing, update, rec.sink)
    except BaseException as exc:  # a paced run's figures, failed or not (metrics.json)
        if pacing is not None and pacing.figures is not None:
            exc.realtime = pacing.figures
        raise
    finally:
        rec.close()
    with _progress.phase(f"{sc.name}: {variant.name}: metrics"):
        figures, extras = rec.metrics(data)
    if pacing is not None:
        figures["realtime"] = pacing.figures
    overrides = {f"{i}.{p}": v for (i, p), v in variant.overrides.items()}
    messages = [(i, lab, msg) for (i, lab, _, msg) in master.log if lab != "OK"]
    return VariantResult(variant.name, overrides, rec.data(data), figures, extras, messages,
                         engine, rec.decimation)


def _units(results: dict[str, VariantResult], infos) -> dict[str, str]:
    """Column -> unit of the variants run so far (their columns are the same)."""
    units = {"time": "s"}
    for result in results.values():
        for n in result.data.dtype.names[1:]:
            inst, var = split_ref(n)
            units[n] = infos[inst].unit(var)
    return units


#: A record of at most this many bytes (rows x (1 + columns) x 8) is kept whole in
#: memory by :func:`run`; a longer one that is written or mapped is streamed only.
IN_MEMORY_BYTES = 8 << 20
#: Rows of the decimated copy of a streamed record (plots, :attr:`VariantResult.data`).
PLOT_ROWS = 1 << 15


class _Recording:
    """Where one variant's record goes: the CSV (streamed), the whole array, a ``.npy``
    map, or (a long run) a decimated copy and the metrics' streaming passes."""

    def __init__(self, sc: Scenario, infos, variant: Variant, master: Master,
                 tmp: Path | None, memmap: str | Path | None, parquet: bool = False):
        self.sc, self.infos, self.variant = sc, infos, variant
        dtype = record_dtype(master.record)
        n_rows = master.plan.n_rows
        self.whole = (memmap is None
                      and (tmp is None or n_rows * len(dtype.names) * 8 <= IN_MEMORY_BYTES))
        self.decimation = 1
        self.mapped = memmap is not None
        sinks: list[Any] = []
        self.streams: dict[str, Any] = {}
        self.decimated = None
        if memmap is not None:
            sinks.append(NpySink(Path(memmap) / f"{variant.name}.npy", dtype, n_rows))
        elif self.whole:
            sinks.append(ArraySink(dtype, n_rows))
        if not self.whole:
            self.decimated = DecimatedSink(dtype, n_rows, PLOT_ROWS)
            self.decimation = self.decimated.every
            sinks.append(self.decimated)
            grid = metrics.Grid(sc.time.start, sc.time.step, master.record_every, n_rows)
            context = metrics.Context(
                lambda inst: effective_parameters(sc, infos, variant, inst))
            for name, m in sc.active_metrics():
                self.streams[name] = metrics.stream(m, grid, context)
            sinks += list(self.streams.values())
        self.files: list[Any] = []
        if tmp is not None:
            self.files.append(CsvSink(tmp / f"{variant.name}.csv", dtype.names))
            if parquet:
                self.files.append(ParquetSink(tmp / f"{variant.name}.parquet", dtype))
            sinks += self.files
        self.sink = Tee(sinks)

    def close(self) -> None:
        for f in self.files:
            f.close()

    def data(self, result: Any) -> np.ndarray:
        """What :attr:`VariantResult.data` holds: the record, its map, or the copy."""
        if self.whole or self.mapped:
            return result
        return self.decimated.result()

    def metrics(self, result: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """The figures and plot data: from the whole record, or the streaming passes."""
        if self.whole:
            return compute_metrics(self.sc, self.infos, self.variant, result)
        context = metrics.Context(
            lambda inst: effective_parameters(self.sc, self.infos, self.variant, inst))
        figures: dict[str, Any] = {}
        extras: dict[str, Any] = {}
        copy = self.decimated.result()
        for name, m in self.sc.active_metrics():
            try:
                figures[name], extras[name] = self.streams[name].finish(context, copy)
            except (metrics.MetricError, SeaFmuError, ValueError, KeyError) as exc:
                figures[name] = {"kind": m.kind, "error": str(exc)}
                extras[name] = None
        return figures, extras


def _step(master: Master, pacing: Pacing | None, update, sink: Any = None
          ) -> tuple[Any, str]:
    """Run ``master``: compiled where it can (paced in C), else in Python (paced there)."""
    try:
        with paced_gc() if pacing is not None else contextlib.nullcontext():
            return run_as_master(master, progress=update, sink=sink, pacing=pacing), "compiled"
    except CompiledLoopUnsupported:
        if pacing is None:
            return master.run(progress=update, sink=sink), "python"
    pacer = Pacer(master.h, master.n_steps, pacing.budget, status=pacing.status,
                  status_every=pacing.status_every, window=pacing.window)

    def tick(n):
        pacer(n)
        if update is not None:
            update(n)
    if pacing.status is not None:
        pacing.status("realtime: Python pacer (not every FMU native), SCHED_OTHER"
                      + (" (a real-time priority is the C pacer's only)"
                         if pacing.rt_priority else ""))
    try:
        with paced_gc():
            return master.run(progress=tick, progress_every=1, sink=sink), "python"
    finally:
        pacing.figures = pacer.stats()


class _Writer:
    """Moves each variant's results into ``out_dir`` when it has finished (module doc)."""

    def __init__(self, res: RunResult, out_dir: Path, plots: bool, tmp: Path,
                 planned: list[str], plot_format: str = "png",
                 figures: ForkedCall | None = None):
        self.res, self.out_dir, self.plots, self.tmp = res, out_dir, plots, tmp
        self.planned, self.plot_format, self.figures = planned, plot_format, figures
        self.written: list[str] = []

    def commit(self, name: str) -> None:
        """Write variant ``name``'s files beside its CSV in ``tmp`` and move them in."""
        res, tmp = self.res, self.tmp
        names = [f"{name}{ext}" for ext in (".csv", ".parquet") if (tmp / f"{name}{ext}").is_file()]
        if self.plots:
            with _progress.phase(f"{res.scenario.name}: plots"):
                names += self._plots(name)
        _write_json(tmp / "units.json", res.units)
        names.append("units.json")
        done = self.written + [name]
        _write_json(tmp / "metrics.json", res.metrics_document(self._incomplete(done)))
        names.append("metrics.json")  # last: the index lists only files in place
        res.files = sorted(set(res.files) | set(_commit(tmp, self.out_dir, names)))
        res.out_dir = self.out_dir
        self.written.append(name)

    def failed(self, name: str, exc: BaseException) -> None:
        """After variant ``name`` failed: metrics.json says so (if any variant is written,
        or the variant was paced: then with its ``realtime`` figures)."""
        paced = getattr(exc, "realtime", None)
        if not self.written and paced is None:
            return  # out_dir is as it was
        info = self._incomplete(self.written)
        info["failed"] = {"variant": name, "error": str(exc) or type(exc).__name__}
        if paced is not None:
            info["failed"]["realtime"] = paced
        try:
            _write_json(self.tmp / "metrics.json", self.res.metrics_document(info))
            _commit(self.tmp, self.out_dir, ["metrics.json"])
        except (OSError, SeaFmuError):
            pass  # the previous metrics.json (written variants, "incomplete") stays

    def _incomplete(self, done: list[str]) -> dict[str, Any] | None:
        rest = [n for n in self.planned if n not in done]
        return {"written": list(done), "not_written": rest, "failed": None} if rest else None

    def _plots(self, name: str) -> list[str]:
        """The figures, each over every variant: drawn once, with the last variant."""
        if len(self.written) + 1 < len(self.planned):
            return []
        if self.figures is not None:  # drawn in the child forked before the runs
            return self.figures.call(self.res, self.tmp, fmt=self.plot_format)
        return write_plots(self.res, self.tmp, fmt=self.plot_format)


# ----------------------------------------------------------------------------- plots


def write_plots(res: RunResult, folder: Path, only: list[str] | None = None,
                fmt: str = "png") -> list[str]:
    """Write the figures the scenario's metrics call for; return the file names.

    One figure per metric that draws, ``<metric>.<fmt>``, overlays every variant of
    ``res`` (:mod:`sea_fmu.plots`; matplotlib is imported on the first figure).
    ``only``: the metrics (by name) to draw; default all.
    """
    from sea_fmu import plots
    from sea_fmu.plots.style import save

    plots.check_format(fmt)
    names: list[str] = []
    runs = list(res.variants.values())
    for name, m in res.scenario.active_metrics():
        if only is not None and name not in only:
            continue
        fig = plots.metric_figure(m.kind, m, name, runs, res.units, res.scenario.name)
        if fig is not None:
            fname = f"{name}.{fmt}"
            save(fig, folder / fname, fmt)
            names.append(fname)
    return names


# ----------------------------------------------------------------------------- CLI bodies


def summary_lines(res: RunResult) -> list[str]:
    """One line per variant and metric: the figures ``sea-fmu run`` prints, each with its
    unit (the FMUs' interface, :attr:`RunResult.units`)."""
    out = []
    for v in res.variants.values():
        for name, f in v.metrics.items():
            kind = f.get("kind")
            if "error" in f:
                text = f"not computed: {f['error']}"
            elif kind == "realtime":
                text = realtime_summary(f)
            else:
                text = metrics.KINDS[kind].summary(f, res.units)
            out.append(f"{v.name}: {name}: {text}")
    return out


def warning_lines(res: RunResult) -> list[str]:
    """The scenario's warnings and the FMUs' warnings of a run, each once."""
    seen: list[str] = [f"warning: {w}" for w in res.warnings]
    for v in res.variants.values():
        for inst, label, msg in v.messages:
            line = f"{label.lower()}: {inst}: {msg}"
            if line not in seen:
                seen.append(line)
    return seen


def validate_files(paths: list[str | Path], sweep_check: Callable[[Path], Any] | None = None
                   ) -> tuple[list[str], list[str], list[str]]:
    """Validate scenario files against their FMUs (the body of ``sea-fmu validate``).

    Everything ``run`` checks before it starts is checked: the file, the
    variables against the FMUs, the built-in FMUs' parameters in every run
    (:func:`~sea_fmu.cosim.scenario.checks.builtin_problems`) and the costs
    (:func:`~sea_fmu.cosim.scenario.checks.check_costs`).

    Parameters
    ----------
    paths : list of path
        The scenario files.
    sweep_check : callable, optional
        ``sweep_check(path)`` checks a file's ``sweep:`` section and returns the checked
        sweep (its ``n_samples``, ``variants`` and ``n_runs``), or raises a
        :class:`ScenarioError` listing its problems; given by the caller, since
        :mod:`sea_fmu.sweep` sits above this layer
        (:func:`sea_fmu.sweep.spec.load_sweep`). Without it the section is not checked.

    Returns
    -------
    ok : list of str
        One ``ok`` line per valid file: its instances, its runs (variants times the
        ``grid:`` values), its steps, and the runs of its sweep.
    problems : list of str
        Every problem of every invalid file.
    warnings : list of str
        What is valid but probably not meant
        (:func:`~sea_fmu.cosim.scenario.checks.scenario_warnings`).
    """
    ok, problems, warnings = [], [], []
    for p in paths:
        try:
            sc = load_scenario(p)
            infos = validate_against_fmus(sc)
            check_costs(sc, infos)
            sweep = sweep_check(Path(p)) if sweep_check and sc.sweep is not None else None
        except ScenarioError as exc:
            problems += exc.problems
            continue
        warnings += scenario_warnings(sc, infos)
        line = (f"ok: {p}: {_count(len(infos), 'instance')}, {_runs_text(sc)}, "
                f"{sc.time.n_steps:,} steps of {sc.time.step:g} s")
        if sweep is not None:
            line += (f"; sweep: {_count(sweep.n_samples, 'sample')} x "
                     f"{_count(len(sweep.variants), 'variant')} = "
                     f"{_count(sweep.n_runs, 'run')}")
        ok.append(line)
    return ok, problems, warnings


def _count(n: int, noun: str) -> str:
    """``1 run``, ``1,024 runs``."""
    return f"{n:,} {noun}{'' if n == 1 else 's'}"


def _runs_text(sc: Scenario) -> str:
    """``1 run``, ``2 runs (2 variants)``, ``12 runs (3 variants x 4 grid values)``."""
    named = len(sc.variants)
    if not sc.grid:
        return f"{_count(sc.n_runs, 'run')} ({_count(named, 'variant')})" if named else "1 run"
    values = " x ".join(str(len(g.values)) for g in sc.grid)
    base = f"{_count(named, 'variant')} x " if named else ""
    return f"{_count(sc.n_runs, 'run')} ({base}{values} grid values)"
