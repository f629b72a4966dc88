"""A recorded experiment, checked for what identification needs.

A record is a CSV written by ``sea-fmu run`` (first column ``time``, then
``<instance>.<variable>``) or a mapping of those names to arrays. From it
:func:`load_record` takes:

* the **input**: ``<plant>.omega_d``, the plant's (or the bridge's) input. The master
  records an input with the value applied over ``[t_n, t_n + h)``, which is what the
  sampled model needs. The controller's output ``controller.omega_d`` is *not* used: in
  the row of ``t_n`` it holds the command of the step before or of this one depending on
  the coupling, a sample of ambiguity that is a 1 ms error on the delay;
* the **outputs** present among ``tau_L_meas`` (the torque sensor; ``tau_L``, the
  model's true torque, only if no sensor reading is recorded), ``phi_A`` and ``omega_A``;
* optionally ``omega_cmd`` (the command after the saturation) and a reference
  ``*.tau_ref`` (used by the nonparametric estimate as an instrument).

Refused, with :class:`IdentificationError` naming the column or the row: a missing
column, a non-finite value, a time that is not uniform, a record too short, an input
without excitation, a record that does not start at rest, a saturated command, a
deflection outside the springs' linear range, and a record that is not one row per
co-simulation step (:data:`MODEL_ASSUMES`): the ``metrics.json`` beside it (or the
scenario) says another output interval or step, ``omega_cmd`` is not the previous row's
command, or an output repeats its previous row (held samples). After the fit,
:func:`~.fit.check_residuals` tests the winch angle's residual against the command.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.inputfile import InputFileError, read_json
from sea_fmu.core.params import MechanismParams, SeaParams

from .model import state_space

__all__ = ["IdentificationError", "Record", "load_record", "read_columns", "TORQUE_OUTPUTS",
           "MOTOR_OUTPUTS", "MAX_RECORD_BYTES", "min_duration", "MIN_SAMPLES", "MODEL_ASSUMES",
           "recorded_sampling"]

#: Torque outputs, in order of preference (the sensor first; the true torque of a model).
TORQUE_OUTPUTS = ("tau_L_meas", "tau_L")
#: Motor-side outputs: winch angle [rad] and speed [rad/s].
MOTOR_OUTPUTS = ("phi_A", "omega_A")
#: Largest record file read [bytes] (read line by line into one float64 array per column,
#: about a third of the text's size: 18 characters a cell against 8 bytes).
MAX_RECORD_BYTES = 256 << 20
#: Longest line of a record [bytes]: a row of sea-fmu's CSV is about 25 bytes a column.
MAX_LINE_BYTES = 1 << 20
#: Largest ``metrics.json`` beside a record that is read [bytes].
MAX_METRICS_BYTES = 16 << 20
#: Fewest samples a record may have.
MIN_SAMPLES = 100
#: A recorded winch speed at the first sample above this fraction of its peak: not at rest.
REST_TOLERANCE = 0.01
#: Relative tolerance on the spacing of the time column.
TIME_TOLERANCE = 1e-6
#: What the sampled model (:mod:`.model`) assumes of a record; every refusal of the
#: record's sampling says it.
MODEL_ASSUMES = ("the model (sea_fmu.ident.model) assumes one row per co-simulation step "
                 "h, the spacing of the time column: the command omega_d of row n held "
                 "over [t_n, t_n + h) and the outputs sampled at t_n")
#: Largest share of the rows, after a change of the command, in which a fitted output may
#: repeat its previous row exactly. A quantised sensor repeats in a slow part of the
#: excitation (measured: 8 % for the noise-free torque reading of identify_chirp.yaml,
#: encoder 5 um); an output held over two rows repeats in all of them.
HELD_SHARE = 0.25


class IdentificationError(SeaFmuError, ValueError):
    """The data cannot identify the plant (names the column, row or parameter at fault).

    Attributes
    ----------
    field : str
        The culprit: a column name, ``time``, or a parameter name.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


@dataclass(frozen=True)
class Record:
    """A checked record on a uniform grid.

    Attributes
    ----------
    time : numpy.ndarray
        ``t_n`` [s].
    h : float
        Sample time [s].
    u : numpy.ndarray
        Command held over ``[t_n, t_n + h)`` [rad/s].
    outputs : dict of str to numpy.ndarray
        Measured outputs by model name (``tau_L``, ``phi_A``, ``omega_A``); the torque
        sensor's ``tau_L_meas`` is stored as ``tau_L``.
    columns : dict of str to str
        Model name (``u``, ``tau_L``, ...) -> the column it came from.
    reference : numpy.ndarray or None
        A torque reference recorded with the run [N.m], if any.
    source : str
        Where the record came from (a path, or ``"arrays"``).
    """

    time: np.ndarray
    h: float
    u: np.ndarray
    outputs: dict[str, np.ndarray]
    columns: dict[str, str]
    reference: np.ndarray | None = None
    source: str = "arrays"

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.time.size)


def read_columns(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of a CSV record by header name, one float64 array each.

    The file is read twice, line by line, never whole: a first pass counts the rows so
    that each column is allocated once at its final size (the record's own size in
    memory, nothing more), the second parses them. Lines starting with ``#`` and blank
    lines are skipped; the first other line is the header.

    Raises
    ------
    IdentificationError
        If the file is not a regular file, is larger than :data:`MAX_RECORD_BYTES`, has
        a line longer than :data:`MAX_LINE_BYTES`, is not UTF-8, has no header or no data
        row, a row with another number of cells than the header, a cell that is not a
        number, a column named twice, or changed while it was read (the file and the line
        or the column are named).
    """
    path = Path(path)
    with _open_record(path) as fh:
        rows = sum(1 for _ in _lines(fh, path, parse=False)) - 1
        if rows < 0:
            raise IdentificationError(str(path), "empty file (no header line)")
        fh.seek(0)
        lines = _lines(fh, path)
        number, header = next(lines)
        if len(set(header)) != len(header):
            dup = next(c for c in header if header.count(c) > 1)
            raise IdentificationError(dup, f"column named twice in {path}")
        if not rows:
            raise IdentificationError(str(path), f"no data rows below the header "
                                      f"(line {number})")
        cols = [np.empty(rows) for _ in header]
        done, block = 0, []
        for number, row in lines:
            if len(row) != len(header):
                raise IdentificationError(str(path), f"line {number} has {len(row)} "
                                          f"cell(s), the header {len(header)}")
            try:
                block.append([float(c) for c in row])
            except ValueError:
                j = next(j for j, c in enumerate(row) if not _isnum(c))
                raise IdentificationError(header[j], f"line {number} of {path}: "
                                          f"{row[j][:40]!r} is not a number") from None
            if len(block) == _BLOCK_ROWS:
                done = _store(cols, block, done, rows, path)
        done = _store(cols, block, done, rows, path)
        if done != rows:
            raise IdentificationError(str(path), "changed while it was read")
    return dict(zip(header, cols, strict=True))


#: Rows parsed before they are stored into the columns (a small buffer: 4096 x columns).
_BLOCK_ROWS = 4096


def _store(cols: list[np.ndarray], block: list[list[float]], done: int, rows: int,
           path: Path) -> int:
    """Copy the parsed ``block`` into the columns from row ``done``; empty it."""
    if not block:
        return done
    if done + len(block) > rows:
        raise IdentificationError(str(path), "changed while it was read")
    values = np.array(block, dtype=float)
    for j, col in enumerate(cols):
        col[done:done + len(block)] = values[:, j]
    block.clear()
    return done + len(values)


@contextlib.contextmanager
def _open_record(path: Path):
    """The record file opened for reading in binary, if it is a regular file within
    :data:`MAX_RECORD_BYTES` (a FIFO, a device or a folder is refused unopened)."""
    import os
    import stat

    why = None
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            why = "not a regular file (a folder, FIFO or device)"
        elif st.st_size > MAX_RECORD_BYTES:
            why = f"larger than MAX_RECORD_BYTES = {MAX_RECORD_BYTES} bytes"
        else:
            fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
                         | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        why = exc.strerror or str(exc)
    if why is not None:
        raise IdentificationError(str(path), f"cannot read: {why}")
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):    # replaced since the stat
            raise IdentificationError(str(path), "cannot read: not a regular file")
        yield fh


def _lines(fh, path: Path, parse: bool = True):
    """``(line number, cells)`` of each line that is not blank or a ``#`` comment
    (``cells`` None without ``parse``)."""
    total = 0
    for number in itertools.count(1):
        try:
            raw = fh.readline(MAX_LINE_BYTES + 1)
        except OSError as exc:
            raise IdentificationError(str(path), f"cannot read: {exc.strerror or exc}") \
                from None
        if not raw:
            return
        total += len(raw)
        if len(raw) > MAX_LINE_BYTES or total > MAX_RECORD_BYTES:
            what = (f"line {number} is longer than MAX_LINE_BYTES = {MAX_LINE_BYTES} bytes"
                    if len(raw) > MAX_LINE_BYTES else
                    f"larger than MAX_RECORD_BYTES = {MAX_RECORD_BYTES} bytes")
            raise IdentificationError(str(path), what)
        try:
            text = raw.decode("utf-8-sig" if number == 1 else "utf-8")
        except UnicodeDecodeError as exc:
            raise IdentificationError(str(path), f"line {number}: not UTF-8 text "
                                      f"({exc.reason})") from None
        text = text.strip()
        if not text or text.startswith("#"):
            continue
        if not parse:
            yield number, None
            continue
        try:
            cells = next(csv.reader([text], strict=True))
        except csv.Error as exc:
            raise IdentificationError(str(path), f"line {number}: not a CSV row "
                                      f"({exc})") from None
        yield number, [c.strip() for c in cells]


def _isnum(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _col(plant: str, variable: str) -> str:
    return f"{plant}.{variable}" if plant else variable


def min_duration(sea: SeaParams) -> float:
    """Shortest record [s]: ten times the slowest time constant of the nominal servo.

    The poles of ``P(s)`` besides the integrator are the roots of
    ``J_A s^2 + (b_f + K_pv) s + K_s + K_iv``; a record shorter than ten of their
    time constants holds less than one settled response.
    """
    A, _, _ = state_space(sea.as_dict())
    eig = np.linalg.eigvals(A)
    slow = min(-e.real for e in eig if abs(e) > 1e-9)
    return 10.0 / slow


def _check_finite(name: str, x: np.ndarray, t: np.ndarray) -> None:
    bad = np.nonzero(~np.isfinite(x))[0]
    if bad.size:
        i = int(bad[0])
        raise IdentificationError(name, f"{bad.size} value(s) are not finite (NaN or "
                                  f"infinite), the first at row {i + 1}, t = {t[i]:g} s; "
                                  "nothing can be identified from them")


def _check_time(t: np.ndarray) -> float:
    _check_finite("time", t, np.arange(t.size, dtype=float))
    if t.size < 2:
        raise IdentificationError("time", f"{t.size} sample(s); at least {MIN_SAMPLES} needed")
    dt = np.diff(t)
    h = float((t[-1] - t[0]) / (t.size - 1))
    if not h > 0:
        raise IdentificationError("time", "does not increase")
    off = np.abs(dt - h) > TIME_TOLERANCE * h
    if np.any(off):
        i = int(np.nonzero(off)[0][0])
        raise IdentificationError("time", f"not uniform: step {dt[i]:.9g} s at row {i + 2} "
                                  f"(t = {t[i + 1]:g} s) where the mean step is {h:.9g} s; "
                                  "identification needs a fixed-step record (resample it, or "
                                  "record every step)")
    return h


def load_record(data: str | Path | Mapping[str, Any], *, plant: str | None = None,
                outputs: tuple[str, ...] | None = None, sea: SeaParams = SeaParams(),
                mech: MechanismParams = MechanismParams(),
                sampling: Mapping[str, Any] | None = None) -> Record:
    """Read and check a record.

    Parameters
    ----------
    data : path or mapping
        A CSV written by ``sea-fmu run``, or column name -> array.
    plant : str, optional
        Name of the plant (or bridge) instance; by default the one instance that
        recorded ``omega_d`` as its input among the outputs' instances.
    outputs : tuple of str, optional
        Plant variables to fit (``tau_L_meas``, ``tau_L``, ``phi_A``, ``omega_A``);
        default: the torque (sensor first) and every motor-side output recorded.
    sea : SeaParams
        Nominal plant: its ``omega_max`` is the saturation checked, its servo sets
        :func:`min_duration`.
    mech : MechanismParams
        Spring geometry: the linear range of the deflection.
    sampling : mapping, optional
        ``step``, ``output_interval`` and ``source`` of the run that recorded ``data``
        (from its scenario); the ``metrics.json`` beside a CSV is read as well
        (:func:`recorded_sampling`). Each must say one row per step at the record's
        spacing (:data:`MODEL_ASSUMES`).

    Raises
    ------
    IdentificationError
        For each reason the data cannot be used (see the module notes).
    """
    source = str(data) if isinstance(data, (str, Path)) else "arrays"
    columns = read_columns(data) if isinstance(data, (str, Path)) else {
        str(k): np.asarray(v, dtype=float).ravel() for k, v in data.items()}
    if "time" not in columns:
        raise IdentificationError("time", f"no time column in {source}; columns: "
                                  f"{', '.join(columns) or 'none'}")
    t = columns["time"]
    lengths = {k: v.size for k, v in columns.items()}
    if len(set(lengths.values())) != 1:
        raise IdentificationError(source, f"columns of different lengths: {lengths}")
    plant = _plant_name(columns, plant)
    used = _resolve(columns, plant, outputs)
    h = _check_time(t)
    for name in used.values():
        _check_finite(name, columns[name], t)
    _check_length(t, h, sea)
    for given in (sampling, recorded_sampling(data) if isinstance(data, (str, Path))
                  else None):
        if given is not None:
            _check_sampling(h, given)
    u = columns[used["u"]]
    outs = {model: columns[col] for model, col in used.items() if model not in ("u", "cmd")}
    _check_excitation(used, u, outs, sea)
    _check_rest(columns, plant, t)
    _check_hold(used, columns, u, t, sea)
    _check_held(used, u, outs, t)
    _check_saturation(used, u, t, sea)
    _check_linear_range(used, outs, t, sea, mech)
    ref_col = _find_reference(columns)
    ref = columns[ref_col] if ref_col else None
    if ref is not None and not np.all(np.isfinite(ref)):
        ref = None
    cols = {k: v for k, v in used.items() if k != "cmd"}
    if ref_col:
        cols["reference"] = ref_col
    # only the columns used are kept (the others are freed with ``columns``)
    return Record(t if t[0] == 0.0 else t - t[0], h, u, outs, cols, ref, source)


def recorded_sampling(path: str | Path) -> dict[str, Any] | None:
    """The step and output interval of the run that wrote the CSV ``path``.

    ``sea-fmu run`` writes ``metrics.json`` beside each ``<variant>.csv``; its ``time``
    holds the scenario's ``step`` and ``output_interval`` (``null``: every step).

    Returns
    -------
    dict or None
        ``step``, ``output_interval`` [s] and ``source`` (the file); None if there is no
        ``metrics.json`` beside the record or it names variants of which the record's
        stem is not one (it describes other records).

    Raises
    ------
    IdentificationError
        If the ``metrics.json`` beside the record cannot be read, is not JSON or holds no
        valid ``time.step`` (a positive number) and ``time.output_interval``.
    """
    meta = Path(path).parent / "metrics.json"
    if not (meta.exists() or meta.is_symlink()):
        return None
    try:
        doc = read_json(meta, MAX_METRICS_BYTES, "MAX_METRICS_BYTES")
    except InputFileError as exc:
        where = f"{meta}:{exc.line}" if exc.line else str(meta)
        raise IdentificationError(where, f"beside the record: {exc.reason}; it tells how "
                                  "the record was sampled: repair it or move it "
                                  "away") from None
    variants = doc.get("variants") if isinstance(doc, dict) else None
    if isinstance(variants, dict) and Path(path).stem not in variants:
        return None
    tm = doc.get("time") if isinstance(doc, dict) else None
    step = tm.get("step") if isinstance(tm, dict) else None
    every = tm.get("output_interval", None) if isinstance(tm, dict) else None
    if not (_positive(step) and (every is None or _positive(every))):
        raise IdentificationError(str(meta), f"time: expected a positive step and "
                                  f"output_interval [s], got {tm!r:.120}; not a metrics.json "
                                  "of sea-fmu run")
    return {"step": float(step), "output_interval": None if every is None else float(every),
            "source": str(meta)}


def _positive(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and 0 < x < float("inf")


def _check_sampling(h: float, sampling: Mapping[str, Any]) -> None:
    """The run recorded every step (``output_interval`` = ``step``), at the record's
    spacing ``h``: else the command changed between rows, against the model."""
    step, where = sampling.get("step"), sampling.get("source", "the scenario")
    every = sampling.get("output_interval")
    every = step if every is None else every
    if step is None:
        return
    if abs(every - step) > 1e-9 * step:
        raise IdentificationError("time", f"{where} says the run recorded every {every:g} s "
                                  f"with steps of {step:g} s: the command changes between "
                                  f"recorded rows, so the record does not give the held "
                                  f"input; {MODEL_ASSUMES}; record every step (no "
                                  "output_interval)")
    if abs(h - step) > TIME_TOLERANCE * step:
        raise IdentificationError("time", f"the record's step {h:.9g} s is not the step "
                                  f"{step:g} s of the run ({where}): resampled, or not that "
                                  f"run's record; {MODEL_ASSUMES}; record every step")


def _plant_name(columns: Mapping[str, Any], plant: str | None) -> str:
    """The plant instance: given, or the one instance that recorded a plant output."""
    if plant is not None:
        if not any(c.startswith(f"{plant}.") for c in columns):
            raise IdentificationError(plant, "no column of this instance; columns: "
                                      + ", ".join(columns))
        return plant
    owners = sorted({c.rpartition(".")[0] for c in columns
                     if c.rpartition(".")[2] in (*TORQUE_OUTPUTS, *MOTOR_OUTPUTS)})
    if not owners:
        raise IdentificationError("<plant>.tau_L_meas", "missing: no plant output to fit; "
                                  "record tau_L_meas (or tau_L), phi_A or omega_A; columns: "
                                  + ", ".join(columns))
    if len(owners) > 1:
        raise IdentificationError("plant", f"several instances recorded plant outputs "
                                  f"({', '.join(owners)}); name the plant instance "
                                  "(--scenario or plant=)")
    return owners[0]


def _resolve(columns, plant: str, outputs) -> dict[str, str]:
    """Model name -> column: ``u`` (input), ``cmd`` (omega_cmd), the outputs."""
    used = {}
    u = _col(plant, "omega_d")
    if u not in columns:
        raise IdentificationError(u, "missing: record the plant's input omega_d (the "
                                  "command it held over each step; the controller's output "
                                  "is not the same sample); columns: " + ", ".join(columns))
    used["u"] = u
    if _col(plant, "omega_cmd") in columns:
        used["cmd"] = _col(plant, "omega_cmd")
    if outputs is None:
        torque = next((c for c in (_col(plant, v) for v in TORQUE_OUTPUTS) if c in columns),
                      None)
        if torque is not None:
            used["tau_L"] = torque
        for v in MOTOR_OUTPUTS:
            if _col(plant, v) in columns:
                used[v] = _col(plant, v)
        return used
    for v in outputs:
        if v not in (*TORQUE_OUTPUTS, *MOTOR_OUTPUTS):
            raise IdentificationError(v, "not an output the model predicts; use "
                                      + ", ".join((*TORQUE_OUTPUTS, *MOTOR_OUTPUTS)))
        model = "tau_L" if v in TORQUE_OUTPUTS else v
        if model in used:
            raise IdentificationError(v, "asked for twice (tau_L and tau_L_meas are both the "
                                      "torque); give one")
        if _col(plant, v) not in columns:
            raise IdentificationError(_col(plant, v), "asked for but not recorded; columns: "
                                      + ", ".join(columns))
        used[model] = _col(plant, v)
    if len(used) == 1 + ("cmd" in used):
        raise IdentificationError("outputs", "empty: name at least one output to fit")
    return used


def _find_reference(columns) -> str | None:
    hits = [c for c in columns if c.endswith(".tau_ref")]
    return hits[0] if len(hits) == 1 else None


def _check_length(t: np.ndarray, h: float, sea: SeaParams) -> None:
    need = min_duration(sea)
    span = float(t[-1] - t[0])
    if t.size < MIN_SAMPLES or span < need:
        raise IdentificationError("time", f"too short: {t.size} samples over {span:g} s; at "
                                  f"least {MIN_SAMPLES} samples and {need:.3g} s (ten times "
                                  "the slowest time constant of the nominal servo) are needed")


def _check_excitation(used, u, outs, sea: SeaParams) -> None:
    spread = float(np.ptp(u))
    if not spread > 1e-9 * sea.omega_max:
        raise IdentificationError(used["u"], f"constant ({u[0]:g} rad/s over the whole "
                                  "record): no excitation, nothing to identify")
    for model, y in outs.items():
        if not np.ptp(y) > 0.0:
            raise IdentificationError(used[model], f"constant ({y[0]:g}) although the command "
                                      "varies: the output does not respond (not connected, or "
                                      "not the plant's)")


def _check_rest(columns, plant: str, t: np.ndarray) -> None:
    """The model starts from rest: a recorded winch speed must start at (about) zero."""
    name = _col(plant, "omega_A")
    if name not in columns:
        return
    w = columns[name]
    top = float(np.max(np.abs(w)))
    if top > 0 and abs(w[0]) > REST_TOLERANCE * top:
        raise IdentificationError(name, f"{w[0]:g} rad/s at t = {t[0]:g} s: the record does "
                                  "not start at rest (the model starts from rest, with any "
                                  "constant offset); start recording before the excitation")


def _check_hold(used, columns, u, t, sea: SeaParams) -> None:
    """``omega_cmd`` of row n is the command of row n - 1, saturated: one row per step.

    The plant's ``omega_cmd`` at ``t_n`` is the command it applied over the step before
    (after the saturation); a record that skips steps (an output interval of several
    steps, a decimated file) shows another command there.
    """
    if "cmd" not in used:
        return
    wmax = sea.omega_max
    cmd = columns[used["cmd"]]
    bad = np.abs(cmd[1:] - np.clip(u[:-1], -wmax, wmax)) > 1e-9 * max(wmax, 1.0)
    if np.any(bad):
        i = int(np.nonzero(bad)[0][0])
        prev, got = u[:-1][bad], cmd[1:][bad]
        if np.all((np.sign(got) == np.sign(prev)) & (np.abs(got) < np.abs(prev))):
            # every difference is a smaller command of the same sign: a saturation
            raise IdentificationError(used["u"], f"saturated in {int(bad.sum())} "
                                      f"sample(s), the first at t = {t[i]:g} s "
                                      f"({used['cmd']} differs from {used['u']}: the "
                                      "command was clipped below omega_max): the linear "
                                      "model does not hold there; lower the excitation")
        raise IdentificationError(used["cmd"], f"in {int(bad.sum())} row(s) not the "
                                  f"previous row's {used['u']} (clipped to +-{wmax:g} "
                                  f"rad/s), the first at t = {t[i + 1]:g} s ({cmd[i + 1]:.6g} "
                                  f"against {u[i]:.6g}): the rows are not the plant's steps "
                                  f"(steps skipped: recorded every few steps, or decimated; "
                                  f"or rows added: resampled); {MODEL_ASSUMES}")


def _check_held(used, u, outs, t) -> None:
    """An output that repeats its previous row after the command changed is held: the
    record has more rows than the plant has samples (resampled, or a slower sensor)."""
    changed = u[1:-1] != u[:-2]
    if not np.any(changed):
        return
    for model, y in outs.items():
        share = float(np.mean((y[2:] == y[1:-1])[changed]))
        if share > HELD_SHARE:
            raise IdentificationError(used[model], f"repeats its previous row in "
                                      f"{100 * share:.0f} % of the rows after a change of the "
                                      f"command (at most {100 * HELD_SHARE:.0f} % allowed, "
                                      "for a quantised sensor): held or upsampled samples, "
                                      f"not one sample per step; {MODEL_ASSUMES}")


def _check_saturation(used, u, t, sea: SeaParams) -> None:
    wmax = sea.omega_max
    sat = np.abs(u) >= wmax
    if np.any(sat):
        i = int(np.nonzero(sat)[0][0])
        raise IdentificationError(used["u"], f"saturated in {int(sat.sum())} sample(s), the "
                                  f"first at t = {t[i]:g} s (|omega_d| >= omega_max = "
                                  f"{wmax:g} rad/s): the linear model does not hold there; "
                                  "lower the excitation")


def _check_linear_range(used, outs, t, sea: SeaParams, mech: MechanismParams) -> None:
    """The deflection (from phi_A, else from the torque) inside the springs' linear range.

    With the load fixed the deflection is ``phi_A - phi_L0``. A torque reading carries the
    sensor noise, so from the torque alone a record is refused only if more than 1 % of
    its samples lie beyond the range.
    """
    d_lin = min(mech.spring_pretension, mech.spring_travel - mech.spring_pretension) \
        / sea.r_winch
    if "phi_A" in outs:
        d = np.abs(outs["phi_A"] - outs["phi_A"][0])
        out, limit, unit, share = d >= d_lin, d_lin, "rad", 0.0
    elif "tau_L" in outs:
        d = np.abs(outs["tau_L"] - outs["tau_L"][0])
        out, limit, unit, share = d >= sea.K_s * d_lin, sea.K_s * d_lin, "N.m", 0.01
    else:
        return
    if np.mean(out) > share:
        i = int(np.nonzero(out)[0][0])
        name = used["phi_A"] if "phi_A" in outs else used["tau_L"]
        raise IdentificationError(name, f"the spring deflection leaves its linear range "
                                  f"(+-{limit:.4g} {unit}: a cable slack, a spring at its end "
                                  f"stop) in {int(out.sum())} sample(s), the first at "
                                  f"t = {t[i]:g} s; lower the excitation")
