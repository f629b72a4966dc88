"""SignalSource FMU: one signal of :mod:`sea_fmu.core.sources` as an output (no maths here).

SSP has no signal sources, so :mod:`sea_fmu.cosim.ssp` exports each scenario source
as an instance of this FMU. Its parameters describe the source (``kind`` picks
the class of :mod:`sea_fmu.core.sources`, the others are that class's arguments;
those a kind does not use are ignored). The output ``y`` is the source at the
FMU's communication point ``t0 + n h`` (an integer step count): ``y(t0)``
after initialisation, ``y(t + h)`` after ``doStep(t, h)``, computed by the very
``Source.values`` the master samples, so the values are the master's. Noise
draws sample ``n`` at step ``n`` from ``PCG64(seed)``, like the master's sampler.
"""

from __future__ import annotations

import numpy as np
from seafmu_slave_base import SeaSlaveBase, check_finite

from sea_fmu.core.interface import Variable
from sea_fmu.core.sources import (
    CHIRP_METHODS,
    SOURCE_KINDS,
    Chirp,
    Constant,
    Noise,
    Ramp,
    Sine,
    SourceError,
    Step,
)

KINDS, METHODS = SOURCE_KINDS, CHIRP_METHODS
_SAME = "same unit as the input it drives"


def _p(name, start, unit, text) -> Variable:
    return Variable(name, "parameter", "fixed", "Real", float(start), unit,
                    f"{text} [{unit or _SAME}]")


#: Variables (value reference = row; append only).
TABLE: tuple[Variable, ...] = (
    Variable("y", "output", "continuous", "Real", 0.0, None,
             f"The source's value at the communication point [{_SAME}]"),
    Variable("kind", "parameter", "fixed", "Integer", 0, None,
             "Source kind: " + ", ".join(f"{i} {k}" for i, k in enumerate(KINDS)) + " [1]"),
    _p("value", 0.0, None, "Value of a constant"),
    _p("height", 0.0, None, "Height of a step or ramp"),
    _p("amplitude", 0.0, None, "Amplitude of a sine or chirp"),
    _p("frequency", 0.0, "Hz", "Frequency of a sine, >= 0"),
    _p("f0", 0.0, "Hz", "Start frequency of a chirp, >= 0 (> 0 logarithmic)"),
    _p("f1", 0.0, "Hz", "End frequency of a chirp, >= 0 (> 0 logarithmic)"),
    _p("duration", 1.0, "s", "Duration of a ramp or chirp, > 0"),
    Variable("method", "parameter", "fixed", "Integer", 0, None,
             "Chirp law: " + ", ".join(f"{i} {m}" for i, m in enumerate(METHODS)) + " [1]"),
    _p("phase", 0.0, "rad", "Phase of a sine or chirp"),
    _p("offset", 0.0, None, "Offset (mean of noise) of every kind but constant"),
    _p("start", 0.0, "s", "Start time of a step, ramp, sine or chirp"),
    _p("std", 0.0, None, "Standard deviation of each noise sample, >= 0"),
    Variable("seed", "parameter", "fixed", "Integer", 0, None,
             "Seed of the noise generator PCG64(seed), >= 0 [1]"),
)
INFO = ("Signal source of sea-fmu (sea_fmu.core.sources) as an FMU, for SSP export",
        (10.0, 1e-3))


class SignalSource(SeaSlaveBase):
    """A signal ``y(t)`` of :mod:`sea_fmu.core.sources` (FMI 2.0 co-simulation)."""

    MODEL = "SignalSource"
    TABLE = TABLE
    INFO = INFO
    FEEDTHROUGH: dict = {}

    def _build(self) -> None:
        v = self._v
        kind = v["kind"]
        if not (isinstance(kind, int) and 0 <= kind < len(KINDS)):
            raise SourceError(f"kind: expected 0..{len(KINDS) - 1}, got {kind!r}")
        name = KINDS[kind]
        if name == "constant":
            src = Constant(v["value"])
        elif name == "step":
            src = Step(v["height"], v["offset"], v["start"])
        elif name == "ramp":
            src = Ramp(v["height"], v["duration"], v["offset"], v["start"])
        elif name == "sine":
            src = Sine(v["amplitude"], v["frequency"], v["phase"], v["offset"], v["start"])
        elif name == "chirp":
            if not 0 <= v["method"] < len(METHODS):
                raise SourceError(f"method: expected 0..{len(METHODS) - 1}, got {v['method']!r}")
            src = Chirp(v["amplitude"], v["f0"], v["f1"], v["duration"], METHODS[v["method"]],
                        v["phase"], v["offset"], v["start"])
        else:
            src = Noise(std=v["std"], seed=v["seed"], offset=v["offset"])
        self._core = src
        self._rng = src.generator() if isinstance(src, Noise) else None
        self._draws = 0
        self._publish()

    def _publish(self) -> None:
        src = self._core
        if self._rng is not None:  # sample n at step n, as sea_fmu.core.sources' noise sampler
            y = float(src.offset + src.std * self._rng.standard_normal(1)[0])
            self._draws += 1
        else:
            y = float(src.values(np.array([self.time()]))[0])
        check_finite((("y", y),))  # never published: the step (or initialisation) fails
        self._v["y"] = y

    def _step(self, t: float, h: float) -> None:
        pass  # the output is set once the clock has advanced

    def _after_step(self) -> None:
        self._publish()

    def _core_state(self):
        return {"draws": self._draws, "y": self._v["y"]}

    def _set_core_state(self, state) -> None:
        self._rng = self._core.generator() if isinstance(self._core, Noise) else None
        self._draws = 0
        if self._rng is not None and state["draws"]:
            self._rng.standard_normal(int(state["draws"]))  # replay the draws made so far
            self._draws = int(state["draws"])
        self._v["y"] = float(state["y"])
