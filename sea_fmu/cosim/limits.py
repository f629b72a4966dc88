"""What any input may cost: the limits of scenario files, tables, grids and results.

A scenario, a table file or a command-line argument can ask for unbounded work
(a YAML alias bomb, ``file: /dev/zero``, ``stop: 1e9`` with ``step: 1e-6``). Every
such input is refused *before any work* (``sea-fmu`` exit 2, the message naming
the limit and the culprit) by the checks that read it, against the limits below.
They are far above what the paper's scenarios need (the longest, chirp_wide,
runs 21 000 steps and records 1e5 values) and far below what exhausts a machine.

=============================  ===============  ==============================================
limit                          value            reason
=============================  ===============  ==============================================
MAX_SCENARIO_BYTES             1 MiB            a scenario is read whole and parsed
                                                (measured: 1.5 s per MiB with libyaml, 7 s
                                                with PyYAML's pure-Python parser)
MAX_YAML_NODES                 100 000          nodes *after* alias expansion: validation
                                                walks the expanded tree, so a 500-byte alias
                                                bomb would cost billions of nodes
MAX_YAML_DEPTH                 50               nesting after alias expansion (scenarios nest
                                                6 deep); recursive aliases are refused
MAX_PARAM_FILE_BYTES           1 MiB            a parameter file (JSON) is read whole; it
                                                must be a regular file; like every JSON file,
                                                within MAX_YAML_NODES and MAX_YAML_DEPTH
MAX_INT_DIGITS                 400              digits of an integer in a JSON file (a float
                                                holds 309; Python refuses 4300 with an error)
MAX_TABLE_BYTES                16 MiB           a table file is read whole; it must be a
                                                regular file (not a FIFO or a device)
MAX_TABLE_ROWS                 1 000 000        rows of a table file (measured: 1.2 s and
                                                100 MB to read 1e6 rows)
MAX_FMU_BYTES                  1 GiB            an FMU archive, and the sum of its members'
                                                declared sizes, extracted into a temp folder
MAX_MODEL_DESCRIPTION_BYTES    64 MiB           modelDescription.xml, parsed whole
MAX_STEPS                      100 000 000      communication steps of one run (27.8 h at
                                                1 kHz; records and sources are streamed in
                                                chunks, so memory does not grow with it:
                                                a bound on time, about 1 min native and
                                                1.4 h with the Python FMUs)
MAX_RUNS                       1 000            runs of a scenario (variants x sweep values):
                                                each writes its own result files
MAX_SWEEP_RUNS                 100 000          runs of ``sea-fmu sweep`` (samples x variants;
                                                the robustness sweeps make 1 024): a run is
                                                no result files but one journal line and one
                                                table row, all kept in memory (measured 4 KB
                                                a row parsed, as much again in the table:
                                                0.8 GB); MAX_TOTAL_STEPS bounds their time
MAX_TOTAL_STEPS                200 000 000      steps of all runs together (a sweep's too:
                                                samples x variants x steps)
MAX_JOURNAL_BYTES              256 MiB          a sweep journal (``rows.jsonl``) is read whole
                                                on ``--resume``, each line at most 1 MiB; the
                                                robustness sweep's lines are 1.0 KB (measured),
                                                so MAX_SWEEP_RUNS rows fit 2.5 times over
MAX_RECORDED_VALUES            20 000 000       values a run keeps in memory when its whole
                                                record is returned (``write=False`` without
                                                ``memmap``), per row times its rows, and for
                                                all runs together (160 MB of doubles each)
GRID_TOLERANCE                 1e-6             ``stop - start`` and ``output_interval`` must
                                                be whole numbers of steps to this fraction of
                                                a step (absolute, not relative to ``stop``)
TIME_RESOLUTION_ULPS           1 000            a step must span this many units in the last
                                                place of the largest time, so that the grid
                                                times ``start + n step`` are distinct and
                                                accurate to 0.1 % of a step
me.MAX_SUBSTEPS                10 000           ``solver: substeps`` of a Model Exchange
                                                instance: a step of at most ~2 s (0.22 ms per
                                                RK4 substep measured), inside the 30 s a step
                                                may take
me.RTOL_MIN                    1e-14            ``solver: rtol`` (and < 1): tighter cannot be
                                                met in double precision
bridge.MAX_TIMEOUT             30 s             SeaPlantBridge ``timeout``: the longest one
                                                step waits for the rig's reply (and the HELLO
                                                handshake, ``bridge.MAX_HELLO_WAIT``, in all)
bridge.MAX_MISSED              1 000            SeaPlantBridge ``max_missed``: steps in a row
                                                with held outputs (1 s at 1 kHz)
waiting.WAIT_SLICE             0.1 s            longest single blocking call of any wait
                                                (bridge, rig, pacer, a sweep's workers, a
                                                compiler run): a deferred SIGINT or SIGTERM
                                                ends the wait within it
rig.MAX_RIG_TIMEOUT            600 s            ``sea-fmu rig --timeout`` (watchdog): the
                                                longest a silent controller leaves the plant
                                                running; above any host's pause before its
                                                first step (> 5 s busy; tests use 300 s)
rig.MAX_RIG_WAIT               1 day            ``sea-fmu rig --wait`` for a HELLO; longer is
                                                "until stopped": give no --wait
rig.MAX_REPLY_DELAY            60 s             ``sea-fmu rig --reply-delay``: twice
                                                bridge.MAX_TIMEOUT; a later reply is missed
                                                by every bridge, as a dropped one, while it
                                                holds the rig (1e9 held it for good)
sweep.run.MAX_WORKERS          256              ``sea-fmu sweep --workers``: a worker is a
                                                Python process of 60-100 MB (256: ~20 GB)
=============================  ===============  ==============================================

:func:`time_grid` is the one check of a time grid (the scenario's ``time`` and the
master's arguments both use it). The last six limits are defined beside what they
bound (:mod:`sea_fmu.cosim.me`, :mod:`sea_fmu.hil.bridge`, :mod:`sea_fmu.core.waiting`,
:mod:`sea_fmu.sweep.run`)
and checked where the value enters by one function each, which the scenario's checks
call too (:class:`sea_fmu.cosim.me.MeSettings`, :func:`sea_fmu.hil.bridge.check_settings`).
"""

from __future__ import annotations

import math
import numbers
import zipfile
from pathlib import Path

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.inputfile import MAX_DEPTH, MAX_INT_DIGITS, MAX_NODES, MAX_PARAM_FILE_BYTES
from sea_fmu.core.sources import MAX_TABLE_BYTES, MAX_TABLE_ROWS

__all__ = ["LimitError", "MAX_SCENARIO_BYTES", "MAX_YAML_NODES", "MAX_YAML_DEPTH",
           "MAX_PARAM_FILE_BYTES", "MAX_INT_DIGITS",
           "MAX_TABLE_BYTES", "MAX_TABLE_ROWS", "MAX_FMU_BYTES", "MAX_MODEL_DESCRIPTION_BYTES",
           "MAX_STEPS", "MAX_RUNS", "MAX_SWEEP_RUNS", "MAX_TOTAL_STEPS", "MAX_JOURNAL_BYTES",
           "MAX_RECORDED_VALUES", "GRID_TOLERANCE",
           "TIME_RESOLUTION_ULPS", "LIMITS", "time_grid", "check_fmu_file"]

MAX_SCENARIO_BYTES = 1 << 20
MAX_YAML_NODES = MAX_NODES  # the bounds of every structured file (core.inputfile)
MAX_YAML_DEPTH = MAX_DEPTH
MAX_FMU_BYTES = 1 << 30
MAX_MODEL_DESCRIPTION_BYTES = 64 << 20
MAX_STEPS = 100_000_000
MAX_RUNS = 1_000
MAX_SWEEP_RUNS = 100_000
MAX_TOTAL_STEPS = 200_000_000
MAX_JOURNAL_BYTES = 256 << 20
MAX_RECORDED_VALUES = 20_000_000
GRID_TOLERANCE = 1e-6
TIME_RESOLUTION_ULPS = 1_000

#: Name -> value of every limit (for docs and messages).
LIMITS = {name: globals()[name] for name in __all__[1:] if name.isupper() and name != "LIMITS"}


class LimitError(SeaFmuError, ValueError):
    """An input asks for more than a limit of this module allows (names the limit)."""


def time_grid(start: float, stop: float, step: float,
              output_interval: float | None = None) -> tuple[int, int]:
    """Check the grid ``t_n = start + n step`` and return ``(n_steps, record_every)``.

    Parameters
    ----------
    start, stop : float
        Start and stop time [s]; ``stop - start`` must be a whole number (at least
        one, at most :data:`MAX_STEPS`) of steps, to :data:`GRID_TOLERANCE` of a step.
    step : float
        Communication step [s], at least :data:`TIME_RESOLUTION_ULPS` units in the
        last place of ``max(|start|, |stop|)``.
    output_interval : float, optional
        Time between recorded rows [s]: a whole multiple of ``step`` (to the same
        tolerance) no longer than ``stop - start``.

    Returns
    -------
    n_steps : int
        Number of communication steps.
    record_every : int
        Steps between two recorded rows.

    Raises
    ------
    LimitError
        Naming the problem (a ``ValueError``).

    Examples
    --------
    >>> time_grid(0.0, 5.0, 0.001, 0.01)
    (5000, 10)
    """
    for name, v in (("start", start), ("stop", stop), ("step", step)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise LimitError(f"{name} must be a finite number, got {v!r}")
    if not step > 0:
        raise LimitError(f"step must be > 0, got {step:g}")
    if not stop > start:
        raise LimitError(f"stop ({stop:g}) must be greater than start ({start:g})")
    span = stop - start
    n = span / step
    if not n <= MAX_STEPS + 0.5:
        raise LimitError(f"stop - start ({span:g} s) is {n:.4g} steps of {step:g} s; a run "
                         f"is limited to MAX_STEPS = {MAX_STEPS} steps")
    ulp = math.ulp(max(abs(start), abs(stop)))
    if step < TIME_RESOLUTION_ULPS * ulp:
        raise LimitError(f"step ({step:g} s) is too small for times up to "
                         f"{max(abs(start), abs(stop)):g} s: it must be at least "
                         f"{TIME_RESOLUTION_ULPS} units in the last place ({ulp:g} s) so that "
                         f"the grid times are distinct")
    steps = round(n)
    if abs(n - steps) > GRID_TOLERANCE:
        raise LimitError(f"stop - start ({span:.12g} s) is {n:.12g} steps of {step:g} s; it "
                         f"must be a whole number of steps (to {GRID_TOLERANCE:g} of a step)")
    if steps < 1:
        raise LimitError(f"stop - start ({span:g} s) is shorter than one step of {step:g} s; "
                         f"a run needs at least one step")
    every = 1
    if output_interval is not None:
        oi = output_interval
        if isinstance(oi, bool) or not isinstance(oi, numbers.Real) or not math.isfinite(oi) \
                or not oi > 0:
            raise LimitError(f"output_interval must be a finite number > 0, got {oi!r}")
        if oi > span * (1.0 + GRID_TOLERANCE):
            raise LimitError(f"output_interval ({oi:g} s) must not exceed stop - start "
                             f"({span:g} s)")
        k = oi / step
        every = round(k)
        if abs(k - every) > GRID_TOLERANCE or every < 1:
            raise LimitError(f"output_interval ({oi:g} s) must be a whole multiple of step "
                             f"({step:g} s)")
    return int(steps), int(every)


def check_fmu_file(path: Path) -> None:
    """Refuse an FMU that is not a regular file or folder, or too large to read or extract.

    Parameters
    ----------
    path : Path
        A ``.fmu`` archive or an extracted FMU folder.

    Raises
    ------
    LimitError
        If ``path`` is a FIFO, a device or the like, if the archive exceeds
        :data:`MAX_FMU_BYTES` (itself or its members' declared sizes together) or
        its ``modelDescription.xml`` exceeds :data:`MAX_MODEL_DESCRIPTION_BYTES`.
    OSError
        If it cannot be read.
    """
    path = Path(path)
    if path.is_dir():
        md = path / "modelDescription.xml"
        if md.exists() and not md.is_file():
            raise LimitError(f"{md} is not a regular file")
        if md.is_file() and md.stat().st_size > MAX_MODEL_DESCRIPTION_BYTES:
            raise LimitError(f"{md} is larger than MAX_MODEL_DESCRIPTION_BYTES = "
                             f"{MAX_MODEL_DESCRIPTION_BYTES} bytes")
        return
    if not path.is_file():
        raise LimitError(f"{path} is neither a regular file nor a folder")
    size = path.stat().st_size
    if size > MAX_FMU_BYTES:
        raise LimitError(f"{path} is {size} bytes; an FMU is limited to MAX_FMU_BYTES = "
                         f"{MAX_FMU_BYTES} bytes")
    try:
        with zipfile.ZipFile(path) as z:
            members = z.infolist()
    except (zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise LimitError(f"{path} is not an FMU (not a zip archive: {exc})") from None
    total = sum(m.file_size for m in members)
    if total > MAX_FMU_BYTES:
        raise LimitError(f"{path} would extract to {total} bytes; an FMU is limited to "
                         f"MAX_FMU_BYTES = {MAX_FMU_BYTES} bytes")
    for m in members:
        if m.filename == "modelDescription.xml" and m.file_size > MAX_MODEL_DESCRIPTION_BYTES:
            raise LimitError(f"{path}: modelDescription.xml is {m.file_size} bytes; the limit "
                             f"is MAX_MODEL_DESCRIPTION_BYTES = {MAX_MODEL_DESCRIPTION_BYTES}")
