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
deflection outside the springs' linear range.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.params import MechanismParams, SeaParams
from sea_fmu.core.sources import read_regular_file

from .model import state_space

__all__ = ["IdentificationError", "Record", "load_record", "read_columns", "TORQUE_OUTPUTS",
           "MOTOR_OUTPUTS", "MAX_RECORD_BYTES", "min_duration", "MIN_SAMPLES"]

#: Torque outputs, in order of preference (the sensor first; the true torque of a model).
TORQUE_OUTPUTS = ("tau_L_meas", "tau_L")
#: Motor-side outputs: winch angle [rad] and speed [rad/s].
MOTOR_OUTPUTS = ("phi_A", "omega_A")
#: Largest record file read [bytes] (read whole).
MAX_RECORD_BYTES = 256 << 20
#: Fewest samples a record may have.
MIN_SAMPLES = 100
#: A recorded winch speed at the first sample above this fraction of its peak: not at rest.
REST_TOLERANCE = 0.01
#: Relative tolerance on the spacing of the time column.
TIME_TOLERANCE = 1e-6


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
    """The columns of a CSV record by header name.

    Raises
    ------
    IdentificationError
        If the file cannot be read, has no header or a cell that is not a number.
    """
    path = Path(path)
    try:
        text = read_regular_file(path, MAX_RECORD_BYTES).decode("utf-8-sig")
    except OSError as exc:
        raise IdentificationError(str(path), f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise IdentificationError(str(path), f"not UTF-8 text ({exc.reason})") from None
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].startswith("#")]
    if not rows:
        raise IdentificationError(str(path), "empty file (no header line)")
    header = [c.strip() for c in rows[0]]
    if len(set(header)) != len(header):
        dup = next(c for c in header if header.count(c) > 1)
        raise IdentificationError(dup, f"column named twice in {path}")
    values = np.full((len(rows) - 1, len(header)), np.nan)
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise IdentificationError(str(path), f"line {i + 2} has {len(row)} cells, the "
                                      f"header {len(header)}")
        try:
            values[i] = [float(c) for c in row]
        except ValueError:
            bad = next(j for j, c in enumerate(row) if not _isnum(c))
            raise IdentificationError(header[bad], f"line {i + 2} of {path}: {row[bad]!r} is "
                                      "not a number") from None
    return {name: values[:, j] for j, name in enumerate(header)}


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
                mech: MechanismParams = MechanismParams()) -> Record:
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
    u = columns[used["u"]]
    outs = {model: columns[col] for model, col in used.items() if model not in ("u", "cmd")}
    _check_excitation(used, u, outs, sea)
    _check_rest(columns, plant, t)
    _check_saturation(used, columns, u, t, sea)
    _check_linear_range(used, outs, t, sea, mech)
    ref_col = _find_reference(columns)
    ref = columns[ref_col] if ref_col else None
    if ref is not None and not np.all(np.isfinite(ref)):
        ref = None
    cols = {k: v for k, v in used.items() if k != "cmd"}
    if ref_col:
        cols["reference"] = ref_col
    return Record(t - t[0], h, u, outs, cols, ref, source)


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


def _check_saturation(used, columns, u, t, sea: SeaParams) -> None:
    wmax = sea.omega_max
    sat = np.abs(u) >= wmax
    why = f"|omega_d| >= omega_max = {wmax:g} rad/s"
    if "cmd" in used:
        # omega_cmd in row n is the saturated command held over [t_{n-1}, t_n)
        clipped = np.abs(columns[used["cmd"]][1:] - u[:-1]) > 1e-9 * max(wmax, 1.0)
        if np.any(clipped):
            why = f"{used['cmd']} differs from {used['u']}: the command was clipped"
        sat[:-1] |= clipped
    if np.any(sat):
        i = int(np.nonzero(sat)[0][0])
        raise IdentificationError(used["u"], f"saturated in {int(sat.sum())} sample(s), the "
                                  f"first at t = {t[i]:g} s ({why}): the linear model does "
                                  "not hold there; lower the excitation")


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
