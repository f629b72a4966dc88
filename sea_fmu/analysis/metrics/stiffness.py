"""Metric ``stiffness``: the rendered stiffness ``-d torque/d angle`` beside its target."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from sea_fmu.analysis.metrics.base import (
    Context,
    Finite,
    Grid,
    MetricError,
    MetricSpec,
    Moments,
    SequentialLstsq,
    VarRef,
    WindowedStream,
    _arrays,
    fmt,
    unit_of,
    with_unit,
)
from sea_fmu.analysis.metrics.frf import theory_design

__all__ = ["Spec", "Stiffness", "rendered_stiffness", "compute", "summary", "Stream"]

KIND = "stiffness"
#: The unit of each figure (:func:`.base.unit_of`): ``K`` in torque per angle.
UNITS = {"K": "torque/angle", "target": "torque/angle", "intercept": "torque", "r2": "1",
         "ratio": "1"}


class Spec(MetricSpec):
    """Rendered stiffness ``-d torque/d angle`` by least squares, beside ``target``.

    ``target`` is a number [N.m/rad] or ``"instance.parameter"`` (read from the
    variant's parameters or the FMU's start value).
    """

    kind: Literal["stiffness"]
    torque: VarRef
    angle: VarRef
    target: Finite | VarRef | None = None
    theory: str | None = None
    SIGNALS = ("torque", "angle")

    def parameter_refs(self) -> dict[str, str]:
        return {"target": self.target} if isinstance(self.target, str) else {}

    def instance_refs(self) -> dict[str, str]:
        return {"theory": self.theory} if self.theory is not None else {}


@dataclass(frozen=True)
class Stiffness:
    """Least-squares fit ``tau = -K phi + c``.

    Attributes
    ----------
    K : float
        Rendered stiffness, minus the slope [N.m/rad].
    intercept : float
        ``c`` [N.m].
    r2 : float
        Coefficient of determination of the line [1].
    """

    K: float
    intercept: float
    r2: float

    def as_dict(self) -> dict:
        return asdict(self)


def rendered_stiffness(angle: np.ndarray, torque: np.ndarray) -> Stiffness:
    """Rendered stiffness ``K = -d tau / d phi`` by least squares.

    Examples
    --------
    >>> import numpy as np
    >>> phi = np.linspace(-1, 1, 11)
    >>> round(rendered_stiffness(phi, 0.5 - 0.03 * phi).K, 12)
    0.03
    """
    x, y = _arrays(angle, torque)
    if x.size < 2 or np.ptp(x) == 0:
        raise MetricError("the angle does not vary: no stiffness can be fitted")
    A = np.column_stack([x, np.ones_like(x)])
    (slope, c), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - (slope * x + c)
    ss = float(np.sum((y - np.mean(y)) ** 2))
    r2 = 1.0 - float(np.sum(res * res)) / ss if ss > 0 else math.nan
    return Stiffness(float(-slope), float(c), r2)


def compute(spec: Spec, data: np.ndarray, w: np.ndarray, context: Context
            ) -> tuple[dict[str, Any], Any]:
    """Figures of ``spec`` on the window ``w`` of a run's ``data``."""
    t = data["time"][w]
    phi, tau = data[spec.angle][w], data[spec.torque][w]
    fit = rendered_stiffness(phi, tau)
    out = {"kind": "stiffness", "torque": spec.torque, "angle": spec.angle, **fit.as_dict()}
    target = spec.target
    if isinstance(target, str):
        inst, _, par = target.partition(".")
        target = context.parameters(inst)[par]
    if target is not None:
        out["target"] = float(target)
        out["ratio"] = fit.K / float(target) if target else math.nan
    if spec.theory:
        out["theory"] = _theory(context.parameters(spec.theory), phi, t)
    return out, {"phi": phi, "tau": tau, "fit": fit, "target": out.get("target")}


def _theory(params: dict[str, Any], phi: np.ndarray, t: np.ndarray) -> dict[str, Any]:
    """``Re Z(jw)`` at the dominant frequency of the angle (sea_fmu.core.impedance)."""
    from sea_fmu.core import impedance

    des = theory_design(params)
    h = float(np.median(np.diff(t)))
    spec = np.abs(np.fft.rfft(phi - np.mean(phi)))
    f = np.fft.rfftfreq(phi.size, h)
    f_motion = float(f[1 + int(np.argmax(spec[1:]))]) if phi.size > 2 else math.nan
    C_L = None
    if params.get("compensator", True):
        C_L = impedance.compensator(des, params.get("compensator_kind", 0), params["I_d"],
                                    params.get("compensator_cutoff_hz", 50.0))
    K = impedance.rendered_stiffness(des, params["I_d"], C_L, f_motion, params.get("B_d", 0.0))
    return {"K": K, "frequency_hz": f_motion, "formula": "Re Z(j 2 pi f), sea_fmu.core.impedance"}


def summary(f: dict[str, Any], units: Mapping[str, str] | None = None) -> str:
    """The line ``sea-fmu run`` prints (``units``: column -> unit)."""
    unit = unit_of(UNITS, "K", f, units or {})
    text = f"K = {with_unit(f['K'], unit)}"
    if "target" in f:
        text += f", target {with_unit(f['target'], unit)} (ratio {fmt(f['ratio'], '.3f')})"
    if isinstance(f.get("theory"), dict):
        text += f", theory {with_unit(f['theory']['K'], unit)}"
    return text


class Stream(WindowedStream):
    """:func:`compute`'s figures from a streaming pass: the line by sequential QR, ``r2``
    from merged moments of the torque; the theory's dominant frequency of the angle from
    the decimated copy of the record (its spectrum has the same bins below the copy's
    Nyquist frequency)."""

    def __init__(self, spec: Spec, grid: Grid, context: Context | None = None):
        super().__init__(spec, grid, context)
        self.ls = SequentialLstsq(2)
        self.tau = Moments()
        self.lo, self.hi = math.inf, -math.inf

    def take(self, block: np.ndarray) -> None:
        x = np.asarray(block[self.spec.angle], dtype=float)
        y = np.asarray(block[self.spec.torque], dtype=float)
        self.ls.add(np.column_stack([x, np.ones_like(x)]), y)
        self.tau.add(y)
        self.lo, self.hi = min(self.lo, float(np.min(x))), max(self.hi, float(np.max(x)))

    def figures(self, context: Context, decimated) -> tuple[dict[str, Any], Any]:
        spec = self.spec
        if self.n < 2 or self.hi - self.lo == 0:
            raise MetricError("the angle does not vary: no stiffness can be fitted")
        slope, c = (float(v) for v in self.ls.solve())
        ss = self.tau.m2
        fit = Stiffness(-slope, c, 1.0 - self.ls.rss / ss if ss > 0 else math.nan)
        out = {"kind": "stiffness", "torque": spec.torque, "angle": spec.angle,
               **fit.as_dict()}
        target = spec.target
        if isinstance(target, str):
            inst, _, par = target.partition(".")
            target = context.parameters(inst)[par]
        if target is not None:
            out["target"] = float(target)
            out["ratio"] = fit.K / float(target) if target else math.nan
        part = self.decimated_window(decimated) if decimated is not None else None
        if spec.theory and part is not None:
            out["theory"] = _theory(context.parameters(spec.theory), part[spec.angle],
                                    part["time"])
        phi = part[spec.angle] if part is not None else np.zeros(0)
        tau = part[spec.torque] if part is not None else np.zeros(0)
        return out, {"phi": phi, "tau": tau, "fit": fit, "target": out.get("target")}
