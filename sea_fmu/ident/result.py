"""The result of an identification, the parameter file and the report it writes.

Parameter file (``params.json``; read back by ``sea_fmu.core.params.load_param_file``)::

    {"format": "sea-fmu-params", "version": 1,
     "parameters": {"J_A": ..., "b_f": ..., "K_pv": ..., "K_iv": ..., "K_s": ..., "T_d": ...},
     "intervals": {"J_A": [lo, hi], ...},
     "source": {... provenance ...}}

Names are the SeaPlant/SeaController FMU parameter names, values SI (``T_d`` the pure
input delay [s]); a fixed parameter's interval is ``[value, value]``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_fmu.core.params import SeaParams

from .data import Record
from .fit import CONFIDENCE, SEARCH_SPAN, Fit, max_delay_samples
from .frf import FrfEstimate
from .ranges import check_plant

__all__ = ["Identification", "Coefficient", "write_param_file", "PARAM_FORMAT",
           "PARAM_VERSION", "PARAMETERS", "COEFFICIENT_TEXT", "UNITS"]

PARAM_FORMAT = "sea-fmu-params"
PARAM_VERSION = 1
#: The parameters a parameter file holds, in order.
PARAMETERS = ("J_A", "b_f", "K_pv", "K_iv", "K_s", "T_d")
UNITS = {"J_A": "kg.m2", "b_f": "N.m.s/rad", "K_pv": "N.m.s/rad", "K_iv": "N.m/rad",
         "K_s": "N.m/rad", "T_d": "s"}
#: Units of the coefficients of ``P(s) = (b1 s + b0) / (s^3 + a2 s^2 + a1 s)`` (``P`` is
#: the torque [N.m] per command [rad/s]).
COEFFICIENT_UNITS = {"b1": "N.m/(rad.s)", "b0": "N.m/(rad.s2)", "a2": "1/s", "a1": "1/s2"}
#: What each coefficient of ``P(s) = (b1 s + b0) / (s^3 + a2 s^2 + a1 s)`` is made of.
COEFFICIENT_TEXT = {"b1": "K_s K_pv / J_A", "b0": "K_s K_iv / J_A",
                    "a2": "(b_f + K_pv) / J_A", "a1": "(K_s + K_iv) / J_A"}
#: An estimate whose interval spans more than this factor either way is "not determined".
UNDETERMINED_FACTOR = 2.0


@dataclass(frozen=True)
class Coefficient:
    """One coefficient of the monic ``P(s)``: value, 95 % interval, what it is made of."""

    value: float
    interval: tuple[float, float]
    expression: str


def write_param_file(path: str | Path, parameters: dict[str, float],
                     intervals: dict[str, tuple[float, float]] | None = None,
                     source: dict[str, Any] | None = None) -> Path:
    """Write a parameter file (atomically: a temporary file renamed over ``path``).

    Parameters
    ----------
    path : path
        Target file.
    parameters : dict
        At least the names of :data:`PARAMETERS`, SI values, all finite.
    intervals : dict, optional
        Name -> (lo, hi).
    source : dict, optional
        Free-form provenance (JSON-serialisable).

    Raises
    ------
    ValueError
        If a parameter is missing or not finite; :class:`~.data.IdentificationError`
        (a ValueError) if the values are out of the ranges that ``sea-fmu design``,
        ``rig`` and ``build`` accept (:func:`~.ranges.check_plant`): nothing is written.
    """
    params = {}
    for name in PARAMETERS:
        if name not in parameters:
            raise ValueError(f"{name}: missing from the parameters")
        v = float(parameters[name])
        if not math.isfinite(v):
            raise ValueError(f"{name}: not finite ({v!r})")
        params[name] = v
    check_plant(params, "written")
    doc = {"format": PARAM_FORMAT, "version": PARAM_VERSION, "parameters": params,
           "intervals": {n: [float(a), float(b)] for n, (a, b) in (intervals or {}).items()
                         if n in PARAMETERS and math.isfinite(a) and math.isfinite(b)},
           "source": source or {}}
    return _write_text(Path(path), json.dumps(doc, indent=2, allow_nan=False) + "\n")


def _write_text(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


@dataclass(frozen=True)
class Identification:
    """The plant identified from a record (returned by :func:`sea_fmu.ident.identify`).

    Attributes
    ----------
    parameters : dict of str to float
        ``J_A``, ``b_f``, ``K_pv``, ``K_iv``, ``K_s`` and ``T_d`` (SI; fixed ones at their
        given value).
    intervals : dict of str to (float, float)
        95 % confidence intervals (``(v, v)`` for a fixed parameter).
    coefficients : dict of str to Coefficient
        ``b1``, ``b0``, ``a2``, ``a1`` of the monic ``P(s)``, with intervals.
    identifiable : str
        Which combinations the fitted outputs identify, what was fixed, and any estimate
        the data leave undetermined.
    fit : dict
        Quality: per output the normalised RMS error ``nrmse`` (residual RMS over the
        output's RMS about its mean) and noise level ``sigma``; the FRF comparison
        (``frf``: RMS dB and degree differences against the nonparametric estimate where
        it is coherent); samples, step, degrees of freedom.
    fixed : dict of str to float
        The parameters held fixed.
    undetermined : tuple of str
        Free parameters whose interval spans more than a factor 2 either way, or that
        ended at the edge of the search range.
    """

    parameters: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    coefficients: dict[str, Coefficient]
    identifiable: str
    fit: dict[str, Any]
    fixed: dict[str, float]
    undetermined: tuple[str, ...]
    source: dict[str, Any] = field(default_factory=dict)
    record: Record | None = field(default=None, repr=False)
    detail: Fit | None = field(default=None, repr=False)
    frf: dict[str, FrfEstimate] = field(default_factory=dict, repr=False)

    def sea_params(self, base: SeaParams = SeaParams()) -> SeaParams:
        """``base`` with the identified J_A, b_f, K_pv, K_iv, K_s and T_d (for a redesign)."""
        return base.with_(**{n: self.parameters[n] for n in PARAMETERS})

    def as_dict(self) -> dict[str, Any]:
        """Everything but the arrays, JSON-ready."""
        return {"parameters": dict(self.parameters),
                "intervals": {k: list(v) for k, v in self.intervals.items()},
                "confidence": CONFIDENCE,
                "fixed": dict(self.fixed), "undetermined": list(self.undetermined),
                "coefficients": {k: {"value": c.value, "interval": list(c.interval),
                                     "expression": c.expression}
                                 for k, c in self.coefficients.items()},
                "identifiable": self.identifiable, "fit": _jsonable(self.fit),
                "source": self.source}

    def summary_lines(self) -> list[str]:
        """The estimates with their intervals and the fit quality, one line each."""
        lines = []
        for n in PARAMETERS:
            v, (lo, hi) = self.parameters[n], self.intervals[n]
            if n in self.fixed:
                tag = "fixed"
            else:
                tag = f"95 % CI [{lo:.5g}, {hi:.5g}]"
                if n in self.undetermined:
                    tag += "  NOT DETERMINED by these data"
            lines.append(f"{n:5s} = {v:.6g} {UNITS[n]}  ({tag})")
        for k, c in self.coefficients.items():
            lines.append(f"{k:5s} = {c.value:.6g} {COEFFICIENT_UNITS.get(k, '')}  = "
                         f"{c.expression}  (95 % CI [{c.interval[0]:.5g}, "
                         f"{c.interval[1]:.5g}])")
        for name, q in self.fit["outputs"].items():
            lines.append(f"fit {name}: normalised RMS error {q['nrmse']:.3g} "
                         f"({100 * (1 - q['nrmse']):.2f} % fit), noise {q['sigma']:.3g} "
                         f"{_output_unit(name)}")
        for name, q in self.fit.get("frf", {}).items():
            if q["points"]:
                lines.append(f"FRF {name} against the {q['method']} estimate: RMS "
                             f"{q['rms_db']:.3g} dB, {q['rms_deg']:.3g} deg over "
                             f"{q['band_hz'][0]:.3g}-{q['band_hz'][1]:.3g} Hz "
                             f"(coherence >= {q['coherence_min']:g})")
            else:
                lines.append(f"FRF {name}: no frequency with coherence >= "
                             f"{q['coherence_min']:g}")
        return lines

    def write(self, out_dir: str | Path, plots: bool = True) -> list[Path]:
        """Write ``params.json``, ``identify.json``, ``identify.md`` and (with ``plots``)
        ``identify_time.png`` and ``identify_frf.png`` into ``out_dir``.

        Returns
        -------
        list of Path
            The files written.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        src = dict(self.source, confidence=CONFIDENCE, fixed=dict(self.fixed))
        paths = [write_param_file(out / "params.json", self.parameters, self.intervals, src),
                 _write_text(out / "identify.json",
                             json.dumps(_jsonable(self.as_dict()), indent=2,
                                        allow_nan=False) + "\n")]
        figs = []
        if plots and self.record is not None and self.detail is not None:
            figs = [self._plot_time(out / "identify_time.png")]
            if self.frf:
                figs.append(self._plot_frf(out / "identify_frf.png"))
        paths.append(_write_text(out / "identify.md", self._markdown(figs)))
        return paths + figs

    # ------------------------------------------------------------------ report
    def _markdown(self, figs: list[Path]) -> str:
        L = ["# Identification", "", f"Data: `{self.source.get('data', '?')}`; "
             f"{self.fit['samples']} samples at h = {self.fit['h']:g} s.", "",
             "| parameter | estimate | 95 % interval | unit |", "|---|---|---|---|"]
        for n in PARAMETERS:
            lo, hi = self.intervals[n]
            ci = "fixed" if n in self.fixed else f"[{lo:.5g}, {hi:.5g}]"
            if n in self.undetermined:
                ci += " (not determined)"
            L.append(f"| {n} | {self.parameters[n]:.6g} | {ci} | {UNITS[n]} |")
        L += ["", "P(s) = (b1 s + b0) / (s^3 + a2 s^2 + a1 s), delay e^(-s T_d):", "",
              "| coefficient | estimate | 95 % interval | made of |", "|---|---|---|---|"]
        for k, c in self.coefficients.items():
            L.append(f"| {k} | {c.value:.6g} | [{c.interval[0]:.5g}, {c.interval[1]:.5g}] | "
                     f"{c.expression} |")
        L += ["", "## What the data identify", "", self.identifiable, "", "## Fit", ""]
        L += [f"- {line}" for line in self.summary_lines() if line.startswith(("fit", "FRF"))]
        L += [""] + [f"![{p.stem}]({p.name})" for p in figs]
        return "\n".join(L) + "\n"

    def _plot_time(self, path: Path) -> Path:
        from sea_fmu.plots.style import figure

        rec, fit = self.record, self.detail
        chans = list(fit.simulated)
        fig, ax = figure(len(chans) + 1, height=2.2)
        ax[0, 0].plot(rec.time, rec.u, lw=0.6)
        ax[0, 0].set_ylabel("omega_d [rad/s]")
        ax[0, 0].set_title(f"{Path(str(self.source.get('data', ''))).name}: recorded "
                           "outputs and the identified model", fontsize=10)
        for i, c in enumerate(chans, start=1):
            ax[i, 0].plot(rec.time, rec.outputs[c], lw=0.5, color="0.6",
                          label=f"recorded {rec.columns[c]}")
            ax[i, 0].plot(rec.time, fit.simulated[c], lw=0.9, color="tab:red",
                          label=f"model (NRMSE {fit.nrmse[c]:.3g})")
            ax[i, 0].set_ylabel(f"{c} [{ {'tau_L': 'N.m', 'phi_A': 'rad'}.get(c, 'rad/s')}]")
            ax[i, 0].legend(loc="upper left", fontsize=7)
        ax[-1, 0].set_xlabel("time [s]")
        fig.savefig(path, dpi=110)
        return path

    def _plot_frf(self, path: Path) -> Path:
        from sea_fmu.plots.style import figure

        from .frf import model_response

        fig, ax = figure(2, len(self.frf), height=3.0, width=5.0 * len(self.frf))
        for j, (c, est) in enumerate(self.frf.items()):
            Hm = model_response(self.parameters, self.parameters["T_d"], self.record.h, c,
                                est.f)
            good = est.coherence >= 0.9
            for mask, style, lab in ((good, ".", "estimate (coherence >= 0.9)"),
                                     (~good, "x", "estimate (low coherence)")):
                ax[0, j].semilogx(est.f[mask], 20 * np.log10(np.abs(est.H[mask])), style,
                                  ms=3, label=lab)
                ax[1, j].semilogx(est.f[mask], np.degrees(np.angle(est.H[mask])), style, ms=3)
            ax[0, j].semilogx(est.f, 20 * np.log10(np.abs(Hm)), "-", color="tab:red",
                              label="identified model")
            ax[1, j].semilogx(est.f, np.degrees(np.angle(Hm)), "-", color="tab:red")
            ax[0, j].set_title(f"{c} / omega_d ({est.method} estimate)", fontsize=10)
            ax[0, j].set_ylabel("magnitude [dB]")
            ax[1, j].set_ylabel("phase [deg]")
            ax[1, j].set_xlabel("frequency [Hz]")
            ax[0, j].legend(loc="lower left", fontsize=7)
        fig.savefig(path, dpi=110)
        return path


def _output_unit(name: str) -> str:
    """The unit of a fitted plant output, from the FMU interface (``tau_L`` -> ``N.m``)."""
    from sea_fmu.core.interface import variable

    try:
        return variable("SeaPlant", name)[1].unit or ""
    except KeyError:
        return ""


def undetermined(fit: Fit) -> tuple[str, ...]:
    """Free parameters the data leave undetermined (wide interval, or at a search edge)."""
    out = []
    for n in fit.free:
        lo, hi = fit.intervals[n]
        v = fit.parameters[n]
        if n == "T_d":
            wide = hi - lo > 10 * fit.h or v >= (max_delay_samples(fit.h) - 1e-6) * fit.h
        else:
            wide = not (lo > 0 and hi / v < UNDETERMINED_FACTOR and v / lo < UNDETERMINED_FACTOR)
            wide |= abs(abs(math.log(v / fit.start[n])) - SEARCH_SPAN) < 1e-6
        if wide:
            out.append(n)
    return tuple(out)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    return x
