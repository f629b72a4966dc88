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


class SignalSource(SeaSlaveBase):
    """A signal ``y(t)`` of :mod:`sea_fmu.core.sources` (FMI 2.0 co-simulation)."""

    MODEL = "SignalSource"

    def _build(self) -> None:
        v = self._v
        kind = v["kind"]
        if not (isinstance(kind, int) and 0 <= kind < len(KINDS)):
            raise SourceError(f"kind: expected 0..{len(KINDS) - 1}, got {kind!r}")
        name = KINDS[kind]
        if name in ("table", "sum"):  # data compiled into the native SignalSource only
            raise SourceError(f"kind: {kind} ({name}) is the native SignalSource's (its "
                              f"signal compiled in); this FMU has kinds 0..5")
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
