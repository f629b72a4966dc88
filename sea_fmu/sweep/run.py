"""Run a sweep: every (sample, variant) on local worker processes or a Dask cluster.

:func:`run_sweep` is the API behind ``sea-fmu sweep``::

    >>> from sea_fmu.sweep.spec import load_sweep                  # doctest: +SKIP
    >>> from sea_fmu.sweep.run import run_sweep, LocalExecutor     # doctest: +SKIP
    >>> sweep = load_sweep("scenarios/robustness.yaml", native=True)  # doctest: +SKIP
    >>> res = run_sweep(sweep, "results/robustness/sweep", LocalExecutor(2))  # doctest: +SKIP

Executors
---------
:class:`LocalExecutor` (the default): a ``ProcessPoolExecutor`` of ``workers``
processes. On Linux they are started with ``fork`` from the sweep's process,
which has already imported sea-fmu and checked the scenario: a worker starts in
milliseconds with the checked scenario in its memory (``spawn`` costs each
worker a fresh interpreter, about 1.5 s of imports, and a check of its own).
The forked worker first sets the numerical libraries it inherited to one thread
(OpenBLAS, through its ``*_set_num_threads``; see below); where that cannot be
done, and on other platforms, the workers are started with ``spawn`` and are
sent the caller's checked scenario (:func:`context`), prepare it once and load
the built-in FMUs through the normal per-version cache (the caller has filled it
first), an FMU given by path from the caller's private copy (:mod:`.inputs`).
No worker reads a file the scenario names: a parameter file or a table changed
after the check changes no row of this sweep.
``start_method`` chooses explicitly. The jobs go to the workers in batches of
up to :data:`MAX_BATCH` (sample, variant) runs, at most ``2 x workers`` batches
at a time, so the cost of a task (pickling, the pipe, a wake-up of the pool's
threads) is paid once per batch and not once per run; each batch's rows go into
the journal when it comes back. If a worker dies (killed, out of memory, a crash
inside an FMU), the pool is started again and the jobs that were in flight are
run again, each alone in its task from then on (so the one that kills its worker
is found and the others finish); a job in flight at :data:`MAX_ATTEMPTS` deaths
is a ``crashed`` row. A worker ends itself when the sweep's process is gone (a
killed sweep leaves no idle workers behind). With ``spawn``, a script that calls
:func:`run_sweep` must do so under ``if __name__ == "__main__":`` (the workers
import the script's module).

:class:`DaskExecutor`: ``"local"`` starts a ``distributed.LocalCluster`` of
``workers`` worker processes (one thread each); any other address
(``tcp://host:8786``) connects to a running scheduler. Workers need sea-fmu
installed, the same version as the client (checked before any job is sent), and
a C compiler for native FMUs. They share no file system with the client: the
checked scenario travels with the jobs (its parameter files and tables read
into it), with the bytes of each FMU given by path (a worker writes them into a
private folder of its own, checked against their SHA-256), and each worker
builds the built-in FMUs from its installed sea-fmu into its own cache
(``$SEA_FMU_CACHE`` or its default), the first time it needs them. The
scheduler reruns the jobs of a worker that dies; a batch that has killed
``distributed.scheduler.allowed-failures`` workers is sent again one job per
task, and a job that kills that many workers alone is a ``crashed`` row.

Every worker runs its numerical libraries on one thread (``OMP_NUM_THREADS``,
``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` = 1, as Dask's nanny sets them, and
in a forked worker OpenBLAS's own setter), so
a sum is split the same way everywhere: the same sweep gives the same table,
figure for figure, on every executor. The metrics are computed in the worker
processes only, never in the caller (``--only`` too runs in one worker).

The rows go into the journal as they come back (:mod:`.results`; the current
reporter of :mod:`sea_fmu.progress` hears of each), and at the end the table, the
plots and ``sweep.json`` are written into a new folder that replaces the output
folder whole, the journal with them (:func:`journal_folder`).
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shutil
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sea_fmu import __version__
from sea_fmu import progress as _progress
from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.params import check_integer
from sea_fmu.core.waiting import WAIT_SLICE, ignored_from_start, join_thread, wait_for
from sea_fmu.cosim.results_folder import Staging, check_out, holds_results, incomplete_path
from sea_fmu.sweep import adapter, inputs
from sea_fmu.sweep.results import (
    JOURNAL,
    Journal,
    JournalError,
    Table,
    build_table,
    pass_rates,
    release_inherited,
    sensitivities,
    variance_shares,
    write_atomic,
)
from sea_fmu.sweep.spec import Sweep, SweepError
from sea_fmu.sweep.threads import THREAD_ENV
from sea_fmu.sweep.threads import blas_thread_setters as _blas_thread_setters

__all__ = ["Job", "LocalExecutor", "DaskExecutor", "SweepResult", "run_sweep", "run_only",
           "execute", "execute_batch", "batch_size", "default_start_method", "WorkerError",
           "MAX_ATTEMPTS", "MAX_BATCH", "THREAD_ENV"]

#: Worker deaths a job may be in flight for before it is a ``crashed`` row.
MAX_ATTEMPTS = 3
#: Most (sample, variant) runs sent to a worker in one task.
MAX_BATCH = 16
#: Most worker processes of a sweep (``--workers``): each is a Python process with numpy,
#: scipy and fmpy loaded (60-100 MB), so 256 take some 20 GB; more only exhaust the
#: machine (``--workers 99999999999`` failed with an OverflowError, 100000 would start a
#: process per run).
MAX_WORKERS = 256
#: Seconds between two checks of a local worker that the sweep's process still lives
#: (a worker outlives a killed sweep by at most this).
PARENT_POLL = WAIT_SLICE
#: Longest wait for a killed pool's workers to be reaped, all of them together [s]
#: (SIGKILL is not refused: they are gone within milliseconds unless the machine stalls).
KILL_JOIN = 5.0


class WorkerError(SeaFmuError, RuntimeError):
    """A worker cannot run the sweep (another sea-fmu version, the scenario unreadable)."""


@dataclass(frozen=True)
class Job:
    """One run: sample ``index`` (its ``overrides``: values and noise seeds) in ``variant``."""

    index: int
    variant: str
    overrides: dict[str, Any]


def context(sweep: Sweep) -> dict[str, Any]:
    """What a worker needs to run the sweep: the checked inputs, never their files.

    ``scenario`` is the caller's checked scenario (``--native`` and ``--stop-time``
    applied; its parameter files merged and its table sources read, once, from the
    copies of :mod:`.inputs`), ``fmus`` the copies of the FMUs given by path (a
    Dask executor adds their bytes). A worker prepares that scenario for itself
    (its FMUs loaded from those copies, the built-in ones from its installed
    sea-fmu) and reads no file the scenario names.
    """
    return {"scenario": sweep.prepared.scenario, "file": str(sweep.file),
            "fmus": sweep.inputs.fmus() if sweep.inputs is not None else {},
            "fingerprint": sweep.fingerprint, "version": __version__}


# ----------------------------------------------------------------------------- worker side

_PREPARED: dict[str, Any] = {}


def _prepared(ctx: dict[str, Any]):
    prep = _PREPARED.get(ctx["fingerprint"])
    if prep is None:
        if ctx["version"] != __version__:
            raise WorkerError(f"worker {socket.gethostname()}:{os.getpid()} has sea-fmu "
                              f"{__version__}, the sweep was made with {ctx['version']}")
        try:
            prep = adapter.prepare(inputs.materialise(ctx["scenario"], ctx.get("fmus", {})))
        except (adapter.ScenarioError, OSError) as exc:
            why = "; ".join(exc.problems) if isinstance(exc, adapter.ScenarioError) else str(exc)
            raise WorkerError(f"worker {socket.gethostname()}:{os.getpid()} cannot prepare "
                              f"the scenario: {why}") from None
        _PREPARED.clear()
        _PREPARED[ctx["fingerprint"]] = prep
    return prep


def execute(ctx: dict[str, Any], job: Job) -> dict[str, Any]:
    """Run one job in this process; return its journal row."""
    prep = _prepared(ctx)
    t0 = time.perf_counter()
    out = adapter.run_sample(prep, job.overrides, job.variant)
    seeds = {k: v for k, v in job.overrides.items() if k in _seed_refs(ctx)}
    return {"sample": job.index, "variant": job.variant, "status": out["status"],
            "error": out["error"],
            "parameters": {k: v for k, v in job.overrides.items() if k not in seeds},
            "seeds": seeds, "metrics": out["metrics"], "engine": out["engine"],
            "seconds": time.perf_counter() - t0,
            "worker": f"{socket.gethostname()}:{os.getpid()}"}


def execute_batch(ctx: dict[str, Any], jobs: list[Job]) -> list[dict[str, Any]]:
    """Run ``jobs`` one after the other in this process; return their journal rows."""
    return [execute(ctx, job) for job in jobs]


def batch_size(n_jobs: int, workers: int) -> int:
    """Runs per task: at least eight tasks per worker, 1 to :data:`MAX_BATCH` runs each."""
    return max(1, min(MAX_BATCH, n_jobs // (8 * max(1, workers))))


def _seed_refs(ctx: dict[str, Any]) -> tuple[str, ...]:
    return tuple(ctx.get("seed_refs", ()))


_CTX: dict[str, Any] = {}


def _init_local(ctx: dict[str, Any], forked: bool = False) -> None:
    # Ctrl-C reaches the whole process group: an idle worker ignores it (the caller
    # stops the pool); a run in progress still defers it (sea_fmu.cosim.interrupt),
    # unless the caller was started with it ignored (noted here, before SIG_IGN)
    ignored_from_start(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if forked:  # the libraries the caller loaded run on its thread counts: one thread here
        release_inherited()  # and the journal's lock is the caller's alone
        os.environ.update(THREAD_ENV)
        for set_threads in _blas_thread_setters() or ():
            set_threads(1)
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True,
                     name="sea-fmu-sweep-parent-watch").start()
    _CTX.clear()
    _CTX.update(ctx)
    _prepared(ctx)  # forked: the caller's, already in _PREPARED


def default_start_method() -> str:
    """``fork`` on Linux when a forked worker can be set to one thread, else ``spawn``."""
    import multiprocessing

    if (sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
            and _blas_thread_setters() is not None):
        return "fork"
    return "spawn"


def _seed_prepared(sweep: Sweep) -> None:
    """Put the caller's checked scenario where :func:`_prepared` looks (forked workers
    inherit it: the same :func:`adapter.prepare` of the same text a worker would make)."""
    _PREPARED.clear()
    _PREPARED[sweep.fingerprint] = sweep.prepared


def _exit_with_parent(parent: int) -> None:
    """End this worker when the sweep that started it is gone (killed: its queues live on)."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL)
    os._exit(1)


def _execute_local(jobs: list[Job]) -> list[dict[str, Any]]:
    return execute_batch(_CTX, jobs)


def _worker_version() -> str:
    return __version__


def _crashed(job: Job, seed_refs: tuple[str, ...], why: str) -> dict[str, Any]:
    seeds = {k: v for k, v in job.overrides.items() if k in seed_refs}
    return {"sample": job.index, "variant": job.variant, "status": "crashed", "error": why,
            "parameters": {k: v for k, v in job.overrides.items() if k not in seeds},
            "seeds": seeds, "metrics": {}, "engine": "", "seconds": 0.0, "worker": ""}


# ----------------------------------------------------------------------------- executors


@contextlib.contextmanager
def _thread_env() -> Iterator[None]:
    """:data:`THREAD_ENV` in ``os.environ`` while worker processes are started."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _workers(workers: int | None) -> int:
    """``workers`` checked (an integer, 1 to :data:`MAX_WORKERS`), default every core."""
    if workers is None:
        return max(1, min(MAX_WORKERS, os.cpu_count() or 1))
    return check_integer("workers", workers, minimum=1, maximum=MAX_WORKERS)


class LocalExecutor:
    """Worker processes on this machine (see the module docstring).

    Parameters
    ----------
    workers : int, optional
        Processes (default: every core, ``os.cpu_count()``).
    start_method : {"fork", "spawn", "forkserver"}, optional
        How the workers are started (default :func:`default_start_method`).
    batch : int, optional
        Runs per task (default :func:`batch_size` of the jobs and workers).
    """

    def __init__(self, workers: int | None = None, start_method: str | None = None,
                 batch: int | None = None):
        self.workers = _workers(workers)
        self.start_method = start_method or default_start_method()
        self.batch = batch
        #: The pids of the current pool's workers (tests kill one of them).
        self.pids: list[int] = []
        #: Pools started by :meth:`run` (one more after each worker death).
        self.pools_started = 0

    def describe(self) -> dict[str, Any]:
        return {"kind": "local", "workers": self.workers, "start_method": self.start_method}

    def run(self, ctx: dict[str, Any], jobs: list[Job],
            on_row: Callable[[dict[str, Any]], None]) -> None:
        import multiprocessing

        seed_refs = _seed_refs(ctx)
        todo = list(jobs)
        size = self.batch or batch_size(len(jobs), self.workers)
        alone: set[tuple[int, str]] = set()  # in flight at a worker death: one per task
        attempts: dict[tuple[int, str], int] = {}
        mp = multiprocessing.get_context(self.start_method)
        forked = self.start_method == "fork"
        while todo:
            pool = ProcessPoolExecutor(self.workers, mp_context=mp, initializer=_init_local,
                                       initargs=(ctx, forked))
            self.pools_started += 1
            in_flight: dict[Any, list[Job]] = {}
            lost: list[Job] = []  # in flight when the pool broke
            broken = False

            def fill(pool=pool, in_flight=in_flight):
                nonlocal broken
                while not broken and todo and len(in_flight) < 2 * self.workers:
                    batch = _take(todo, size, alone)
                    try:
                        in_flight[pool.submit(_execute_local, batch)] = batch
                    except BrokenProcessPool:
                        todo.extend(reversed(batch))
                        broken = True

            try:
                with _thread_env():  # the workers are started by the first submissions
                    fill()
                self.pids = list(getattr(pool, "_processes", None) or {})
                while in_flight and not broken:
                    # in slices (core.waiting): a signal is acted on while a batch runs
                    done = wait_for(lambda s, fs=in_flight: wait(fs, s, FIRST_COMPLETED).done)
                    for fut in done:
                        batch = in_flight.pop(fut)
                        try:
                            rows = fut.result()
                        except BrokenProcessPool:
                            lost += batch
                            broken = True
                            continue
                        for row in rows:
                            on_row(row)
                    fill()
            except BaseException:
                _kill(pool)
                raise
            if not broken:
                pool.shutdown(wait=True)
                continue
            # a worker died: the pool is gone; what was in flight is run again in a new
            # one, each job alone in its task (the one that kills its worker is found)
            _kill(pool)
            todo.extend(_again(lost + [j for b in in_flight.values() for j in b], attempts, alone,
                           lambda job, n: on_row(_crashed(
                               job, seed_refs, f"the worker process died while running it, "
                                               f"{n} times"))))
        self.pids = []


def _take(todo: list[Job], size: int, alone: set[tuple[int, str]]) -> list[Job]:
    """The next batch from the end of ``todo``: up to ``size`` jobs, a job of ``alone`` by
    itself."""
    batch = [todo.pop()]
    if (batch[0].index, batch[0].variant) in alone:
        return batch
    while todo and len(batch) < size and (todo[-1].index, todo[-1].variant) not in alone:
        batch.append(todo.pop())
    return batch


def _again(lost: list[Job], attempts: dict[tuple[int, str], int],
           alone: set[tuple[int, str]], crashed: Callable[[Job, int], None]) -> list[Job]:
    """Jobs in flight at a worker death: counted, marked to run alone, given up on
    (``crashed(job, attempts)``) at :data:`MAX_ATTEMPTS`; the rest to run again, first
    sample last (``todo`` is popped from the end)."""
    again = []
    for job in lost:
        key = (job.index, job.variant)
        attempts[key] = attempts.get(key, 0) + 1
        alone.add(key)
        if attempts[key] >= MAX_ATTEMPTS:
            crashed(job, attempts[key])
        else:
            again.append(job)
    return sorted(again, key=lambda j: (j.index, j.variant), reverse=True)


def _kill(pool: ProcessPoolExecutor) -> None:
    """Stop a pool's worker processes now (they are ours: started by this pool)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    end = time.monotonic() + KILL_JOIN
    for p in procs:
        with contextlib.suppress(Exception):
            join_thread(p, max(0.0, end - time.monotonic()))


class DaskExecutor:
    """A Dask distributed cluster (see the module docstring).

    Parameters
    ----------
    address : str
        ``"local"`` (start a ``LocalCluster``) or a scheduler address.
    workers : int, optional
        With ``"local"``: worker processes (default: every core).
    batch : int, optional
        Runs per task (default :func:`batch_size` of the jobs and the cluster's workers).
    """

    def __init__(self, address: str, workers: int | None = None, batch: int | None = None):
        self.address = address
        self.workers = _workers(workers)
        self.batch = batch

    def describe(self) -> dict[str, Any]:
        if self.address == "local":
            return {"kind": "dask", "address": "local", "workers": self.workers}
        return {"kind": "dask", "address": self.address}

    @contextlib.contextmanager
    def _client(self):
        from distributed import Client, LocalCluster

        if self.address == "local":
            with _thread_env(), LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                             processes=True, dashboard_address=None,
                                             silence_logs=40) as cluster, \
                    Client(cluster) as client:
                yield client
        else:
            try:
                client = Client(self.address, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise WorkerError(f"cannot reach the Dask scheduler at {self.address}: "
                                  f"{exc}") from None
            with client:
                yield client

    def run(self, ctx: dict[str, Any], jobs: list[Job],
            on_row: Callable[[dict[str, Any]], None]) -> None:
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        seed_refs = _seed_refs(ctx)
        with self._client() as client:
            versions = client.run(_worker_version)
            wrong = {w: v for w, v in versions.items() if v != __version__}
            if wrong:
                raise WorkerError(f"Dask workers with another sea-fmu version than this "
                                  f"client's {__version__}: " +
                                  ", ".join(f"{w} ({v})" for w, v in wrong.items()))
            if not versions:
                raise WorkerError(f"the Dask cluster at {self.address} has no workers")
            # the FMU copies travel with the context: a worker shares no file with us
            ctx = {**ctx, "fmus": {n: {**e, "data": inputs.payload(e["path"])}
                                   for n, e in ctx.get("fmus", {}).items()}}
            shared = client.scatter(ctx, broadcast=True)
            tag = ctx["fingerprint"][:12]
            size = self.batch or batch_size(len(jobs), len(versions))

            def submit(batch: list[Job]):
                first = batch[0]
                key = f"sea-fmu-sweep-{tag}-{first.index}-{first.variant}-{len(batch)}"
                return client.submit(execute_batch, shared, batch, pure=False, key=key)

            batches = [jobs[i:i + size] for i in range(0, len(jobs), size)]
            futures = {submit(b): b for b in batches}
            pending = as_completed(list(futures))
            try:
                for fut in _completed(pending):
                    batch = futures.pop(fut)
                    try:
                        rows = fut.result()
                    except KilledWorker as exc:
                        if len(batch) > 1:  # again, one job per task: find the one
                            for job in batch:
                                one = submit([job])
                                futures[one] = [job]
                                pending.add(one)
                            continue
                        rows = [_crashed(batch[0], seed_refs, f"the Dask workers running it "
                                                              f"died ({exc})")]
                    for row in rows:
                        on_row(row)
                    fut.release()
            except BaseException:
                client.cancel(list(futures))
                raise


def _completed(pending) -> Iterator[Any]:
    """The futures of a Dask ``as_completed`` as they finish, awaited in slices
    (core.waiting.wait_for: a signal is acted on within one, whatever the Dask version's
    own iteration does); futures added meanwhile are awaited too."""
    while not pending.is_empty():
        yield from wait_for(lambda s: pending.next_batch(block=False) or time.sleep(s))


# ----------------------------------------------------------------------------- the sweep


@dataclass
class SweepResult:
    """A finished sweep.

    Attributes
    ----------
    table : Table
        Every row, sorted.
    out_dir : Path
        Where the files went.
    files : list of Path
        The files written.
    counts : dict
        Status -> rows.
    pass_rates : list of dict
        Per ``spec:`` limit and variant.
    ran : int
        Runs made by this call (the others came from the journal).
    seconds : float
        Wall time of the runs made by this call [s].
    sensitivity : dict
        ``variant -> metric -> parameter ->`` Spearman rank correlation
        (:func:`~.results.sensitivities`).
    variance : dict
        ``variant ->`` the share of each metric's variance each parameter explains
        alone (:func:`~.results.variance_shares`).
    """

    table: Table
    out_dir: Path | None
    files: list[Path] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    pass_rates: list[dict[str, Any]] = field(default_factory=list)
    ran: int = 0
    seconds: float = 0.0
    sensitivity: dict[str, Any] = field(default_factory=dict)
    variance: dict[str, Any] = field(default_factory=dict)


def _jobs(sweep: Sweep, indices) -> list[Job]:
    return [Job(i, v, sweep.overrides(i)) for i in indices for v in sweep.variants]


def _ctx(sweep: Sweep) -> dict[str, Any]:
    return {**context(sweep), "seed_refs": list(sweep.section.noise_seeds)}


def run_only(sweep: Sweep, index: int, executor: LocalExecutor | DaskExecutor | None = None
             ) -> list[dict[str, Any]]:
    """Run sample ``index`` alone (every variant), in one worker; return its rows.

    Raises
    ------
    SweepError
        If ``index`` is not a sample of the sweep.
    """
    if not 0 <= index < sweep.n_samples:
        raise SweepError([f"{sweep.where(('sweep',))}: sweep: --only {index}: the sweep has "
                          f"samples 0 to {sweep.n_samples - 1}"])
    rows: list[dict[str, Any]] = []
    _seed_prepared(sweep)
    (executor or LocalExecutor(1)).run(_ctx(sweep), _jobs(sweep, [index]), rows.append)
    order = {v: i for i, v in enumerate(sweep.variants)}
    return sorted(rows, key=lambda r: order[r["variant"]])


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {"sea_fmu": __version__, "python": platform.python_version(),
           "platform": platform.platform()}
    for dist in ("numpy", "scipy", "fmpy", "pydantic", "pyarrow", "dask", "distributed",
                 "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = ""
    return out


def run_sweep(sweep: Sweep, out_dir: str | Path, executor: LocalExecutor | DaskExecutor
              | None = None, resume: bool = False,
              progress: bool | _progress.Progress | None = None, plots: bool = True,
              on_row: Callable[[dict[str, Any]], None] | None = None,
              plot_format: str = "png") -> SweepResult:
    """Run every (sample, variant) not yet in the journal, then write the results.

    Parameters
    ----------
    sweep : Sweep
        From :func:`sea_fmu.sweep.spec.load_sweep`.
    out_dir : path
        Output folder: ``rows.jsonl``, ``sweep.csv``, ``sweep.parquet``,
        ``sweep.json`` and the figures; replaced whole when the sweep is complete
        (:func:`journal_folder` says where the journal is meanwhile).
    executor : LocalExecutor or DaskExecutor, optional
        Default: :class:`LocalExecutor` on every core.
    resume : bool
        Continue the journal of ``out_dir`` (only the missing runs are made).
    progress : bool or sea_fmu.progress.Progress, optional
        Who hears of the runs, the table and the plots: default the current reporter
        (:func:`sea_fmu.progress.current`, silent unless a caller installed one);
        ``True``: a status line on stderr when it is a terminal; ``False``: nobody.
    plots : bool
        Write the figures (:mod:`.plots`).
    plot_format : {"png", "svg", "pdf"}
        Their file format.
    on_row : callable, optional
        Called with each journal row as it arrives (after it is in the journal).

    Returns
    -------
    SweepResult

    Raises
    ------
    JournalError
        If the journal is another sweep's, damaged, or an unfinished sweep's there
        without ``resume``.
    SweepError
        If a ``spec:`` limit names a figure no run has (after the runs: fix it and
        ``resume``, nothing is run again).
    WorkerError
        If a worker cannot run the sweep.
    KeyboardInterrupt
        On Ctrl-C or SIGTERM; the finished rows are in the journal.
    """
    out_dir = Path(out_dir)
    from sea_fmu.plots import check_format  # before anything runs (no matplotlib here)

    check_format(plot_format)
    executor = executor or LocalExecutor()
    reporter = progress if isinstance(progress, _progress.Progress) else \
        None if progress is None else _progress.terminal() if progress else _progress.SILENT
    with _progress.reporting(reporter):
        return _run_sweep(sweep, out_dir, executor, resume, plots, on_row, plot_format)


def journal_folder(out_dir: Path, resume: bool) -> Path:
    """Where the sweep's journal is (``resume``) or goes: a journal lives where a killed
    sweep leaves it, for ``--resume`` to find.

    ``--resume`` continues the journal in ``<out>.incomplete`` (a sweep into a folder
    that held results: those stay until the new sweep is complete), else the one in
    ``out``. A new sweep writes its journal into ``out`` if it holds no results, else
    into ``<out>.incomplete``; it is refused if either holds an unfinished sweep's
    journal (``--resume`` continues it). When the sweep is complete, its results with
    the journal replace ``out`` whole (:mod:`sea_fmu.cosim.results_folder`).

    Raises
    ------
    OutputError
        If ``out_dir`` cannot take the results (:func:`~.results_folder.check_out`).
    JournalError
        If a new sweep would drop an unfinished one's rows.
    """
    real = check_out(out_dir, own=(JOURNAL,))  # the journal is read as input by Journal
    inc = incomplete_path(real)
    for folder, given in ((inc, incomplete_path(out_dir)), (real, Path(out_dir))):
        if resume and os.path.lexists(folder / JOURNAL):
            return folder
        if os.path.lexists(folder / JOURNAL) and not (folder / "sweep.json").is_file():
            raise JournalError(f"{given / JOURNAL} holds the rows of a sweep: --resume "
                               f"continues it (only the missing runs are made); remove it, "
                               f"or choose another --out, to start again")
    if not holds_results(real):
        return real
    shutil.rmtree(inc, ignore_errors=True)
    return inc


def _run_sweep(sweep: Sweep, out_dir: Path, executor, resume: bool, plots: bool,
               on_row, plot_format: str = "png") -> SweepResult:
    """The body of :func:`run_sweep`."""
    started = time.time()
    t0 = time.perf_counter()
    folder = journal_folder(out_dir, resume)
    folder.mkdir(parents=True, exist_ok=True)
    with Journal(folder / JOURNAL, sweep.fingerprint, resume, sweep) as journal:
        done = set(journal.rows)
        jobs = [j for j in _jobs(sweep, range(sweep.n_samples))
                if (j.index, j.variant) not in done]
        jobs.reverse()  # the executors pop from the end: samples run in order
        name = sweep.prepared.scenario.name
        with _progress.bar(f"sweep {name}: runs", len(jobs), "run") as update:

            def arrived(row):
                journal.append(row)
                update(1)
                if on_row is not None:
                    on_row(row)

            if jobs:
                _seed_prepared(sweep)
                executor.run(_ctx(sweep), jobs, arrived)
        rows = list(journal.rows.values())
    seconds = time.perf_counter() - t0
    table = build_table(rows, sweep.variants, sweep.refs, list(sweep.section.noise_seeds))
    _check_spec_columns(sweep, table)
    counts: dict[str, int] = {}
    for r in table.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    rates = pass_rates(table, sweep.section.spec, sweep.variants)
    from sea_fmu.sweep.plots import varying_metrics

    varying = varying_metrics(table)
    sens = sensitivities(table, sweep.variants, varying)
    shares = variance_shares(table, sweep.variants, varying)
    res = SweepResult(table, out_dir, [], counts, rates, len(jobs), seconds, sens, shares)
    staging = Staging(out_dir)  # the complete results replace out_dir whole
    try:
        new = staging.path
        with _progress.phase(f"sweep {name}: table"):
            table.write_csv(new / "sweep.csv")
            table.write_parquet(new / "sweep.parquet")
        names = ["sweep.csv", "sweep.parquet"]
        if plots:
            from sea_fmu.sweep.plots import write_plots

            with _progress.phase(f"sweep {name}: plots"):
                names += write_plots(table, sweep, rates, new, fmt=plot_format)
        run_seconds = [r.get("seconds", 0.0) for r in rows]
        doc = {"definition": sweep.definition(), "versions": _versions(),
               "executor": executor.describe(),
               "timings": {"started": started, "finished": time.time(),
                           "wall_seconds": seconds, "runs_made": len(jobs),
                           "runs_per_second": len(jobs) / seconds if jobs and seconds
                           else None,
                           "run_seconds_total": sum(run_seconds),
                           "run_seconds_mean": sum(run_seconds) / len(rows) if rows else None,
                           "engines": sorted({r.get("engine", "") for r in rows} - {""})},
               "counts": counts, "pass_rates": rates, "sensitivity": sens,
               "variance_shares": shares, "files": names + ["sweep.json", JOURNAL]}
        text = json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n"
        write_atomic(new / "sweep.json", lambda p: p.write_text(text, encoding="utf-8"))
        names.append("sweep.json")
        _link(folder / JOURNAL, new / JOURNAL)
        res.out_dir = staging.commit()
    finally:
        staging.discard()
    res.files = [res.out_dir / n for n in names]
    return res


def _link(src: Path, dst: Path) -> None:
    """``dst`` the same file as the journal ``src`` (a hard link: the journal stays where
    it was until the new folder is in place; a copy where links are not allowed)."""
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def _json_safe(x: Any) -> Any:
    """Non-finite floats become ``null`` (sweep.json is strict JSON)."""
    if isinstance(x, float):
        return x if x == x and x not in (float("inf"), float("-inf")) else None
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def _check_spec_columns(sweep: Sweep, table: Table) -> None:
    if not any(r["status"] == "ok" for r in table.rows):
        return
    out = []
    for i, lim in enumerate(sweep.section.spec):
        if lim.metric not in table.metrics:
            head = lim.metric.partition(".")[0]
            figs = [m.partition(".")[2] for m in table.metrics if m.partition(".")[0] == head]
            out.append(f"{sweep.where(('sweep', 'spec', i, 'metric'))}: sweep.spec[{i}].metric: "
                       f"no run has the figure {lim.metric!r}; figures of {head!r}: "
                       f"{', '.join(figs) or 'none'} (fix it and --resume: nothing runs again)")
    if out:
        raise SweepError(out)
