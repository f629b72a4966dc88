"""Metric ``noise``: the standard deviation of a residual (output noise)."""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from sea_fmu.analysis.metrics.base import (
    Context,
    Finite,
    Grid,
    MetricError,
    MetricSpec,
    SequentialLstsq,
    VarRef,
    WindowedStream,
    _arrays,
    unit_of,
    with_unit,
)

__all__ = ["Spec", "noise", "compute", "summary", "Stream"]

KIND = "noise"
#: The unit of each figure (:func:`.base.unit_of`).
UNITS = {"std": "signal"}


class Spec(MetricSpec):
    """Std of the residual of ``signal``.

    The residual is ``signal - reference`` if a reference is given, minus the
    least-squares sinusoid at ``frequency`` [Hz] (with offset) if one is given,
    else minus the least-squares line.
    """

    kind: Literal["noise"]
    signal: VarRef
    reference: VarRef | None = None
    frequency: Annotated[Finite, Field(gt=0)] | None = None
    SIGNALS = ("signal", "reference")


def noise(signal: np.ndarray, reference: np.ndarray | None = None, t: np.ndarray | None = None,
          frequency: float | None = None) -> float:
    """Standard deviation of the residual of ``signal``.

    Parameters
    ----------
    signal : array_like
        The noisy signal.
    reference : array_like, optional
        Subtracted first.
    t : array_like, optional
        Times [s] (needed with ``frequency``).
    frequency : float, optional
        If given, the least-squares fit ``c + a sin(2 pi f t) + b cos(2 pi f t)``
        is removed (the deterministic response to a sinusoidal reference);
        otherwise the least-squares line (mean and drift).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(1000) * 1e-3
    >>> x = 0.5 * np.sin(2 * np.pi * 2 * t) + 0.01 * np.where(np.arange(1000) % 2, 1.0, -1.0)
    >>> round(noise(x, t=t, frequency=2.0), 6)
    0.01
    """
    (x,) = _arrays(signal)
    if x.size < 4:
        raise MetricError("need at least four samples")
    if reference is not None:
        x, r = _arrays(x, reference)
        x = x - r
    if frequency is not None:
        if t is None:
            raise MetricError("removing a sinusoid needs the times t")
        x, tt = _arrays(x, t)
        A, pinv = _sinusoid_basis(tt, float(frequency))
    else:
        k = np.arange(x.size, dtype=float)
        A = np.column_stack([np.ones_like(k), k])
        pinv = _pinv(A)
    return float(np.std(x - A @ (pinv @ x)))


def _pinv(A: np.ndarray) -> np.ndarray:
    """The least-squares solver of ``A`` as a matrix: ``pinv(A) @ x`` is the minimum-norm
    solution that ``np.linalg.lstsq(A, x, rcond=None)`` gives (singular values below
    ``eps * max(A.shape)`` times the largest count as zero)."""
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    keep = s > np.finfo(float).eps * max(A.shape) * (s[0] if s.size else 0.0)
    inv = np.zeros_like(s)
    inv[keep] = 1.0 / s[keep]
    return (Vt.T * inv) @ U.T


#: (frequency, times) -> (A, pinv(A)): a sweep's runs share one time grid, so the
#: basis and its solver are made once; a few grids of at most _CACHED_SAMPLES samples
#: are kept (7 doubles a sample: ~0.5 MiB each at the limit), longer ones made afresh.
_BASES: dict[tuple[float, bytes], tuple[np.ndarray, np.ndarray]] = {}
_MAX_BASES = 8
_CACHED_SAMPLES = 10_000
_BASES_LOCK = threading.Lock()


def _sinusoid_basis(t: np.ndarray, frequency: float) -> tuple[np.ndarray, np.ndarray]:
    key = (frequency, t.tobytes()) if t.size <= _CACHED_SAMPLES else None
    hit = _BASES.get(key) if key is not None else None
    if hit is None:
        w = 2.0 * np.pi * frequency * t
        A = np.column_stack([np.ones_like(t), np.sin(w), np.cos(w)])
        hit = (A, _pinv(A))
        if key is not None:
            with _BASES_LOCK:  # a Dask worker may run metrics in several threads
                while len(_BASES) >= _MAX_BASES:
                    _BASES.pop(next(iter(_BASES)))
                _BASES[key] = hit
    return hit


def compute(spec: Spec, data: np.ndarray, w: np.ndarray, context: Context
            ) -> tuple[dict[str, Any], Any]:
    """Figures of ``spec`` on the window ``w`` of a run's ``data``."""
    t = data["time"][w]
    ref = data[spec.reference][w] if spec.reference else None
    return {"kind": "noise", "signal": spec.signal, "reference": spec.reference,
            "frequency_removed_hz": spec.frequency,
            "std": noise(data[spec.signal][w], ref, t, spec.frequency)}, None


def summary(f: dict[str, Any], units: Mapping[str, str] | None = None) -> str:
    """The line ``sea-fmu run`` prints (``units``: column -> unit)."""
    return f"std {with_unit(f['std'], unit_of(UNITS, 'std', f, units or {}))}"


class Stream(WindowedStream):
    """:func:`noise` from a streaming pass: the fit by sequential QR
    (:class:`~.base.SequentialLstsq`); the residual has zero mean (the fit has an
    offset), so its standard deviation is ``sqrt(rss / n)``."""

    def __init__(self, spec: Spec, grid: Grid, context: Context | None = None):
        super().__init__(spec, grid, context)
        self.ls = SequentialLstsq(3 if spec.frequency is not None else 2)

    def take(self, block: np.ndarray) -> None:
        s = self.spec
        x = np.asarray(block[s.signal], dtype=float)
        if s.reference:
            x = x - np.asarray(block[s.reference], dtype=float)
        if s.frequency is not None:
            w = 2.0 * np.pi * s.frequency * np.asarray(block["time"], dtype=float)
            A = np.column_stack([np.ones_like(w), np.sin(w), np.cos(w)])
        else:
            k = np.arange(self.n, self.n + x.size, dtype=float)
            A = np.column_stack([np.ones_like(k), k])
        self.ls.add(A, x)

    def figures(self, context: Context, decimated) -> tuple[dict[str, Any], Any]:
        s = self.spec
        if self.n < 4:
            raise MetricError("need at least four samples")
        return {"kind": "noise", "signal": s.signal, "reference": s.reference,
                "frequency_removed_hz": s.frequency,
                "std": math.sqrt(self.ls.rss / self.n)}, None
