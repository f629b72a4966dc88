"""SeaController FMU: :class:`sea_fmu.core.controller.SeaControllerModel` at sample time Ts.

Parameters, inputs and outputs are those of ``sea_fmu.core.interface.SEA_CONTROLLER``.
C1, C2 and C_L are synthesised when the FMU leaves initialisation mode, from
its own parameters.

Multi-rate rule: a communication step ``h`` must be a whole number ``m >= 1``
of samples, ``m = round(h / Ts)`` with ``|h / Ts - m| <= 1e-9 m`` (at most
``sea_fmu.core.controller.MAX_SAMPLES_PER_STEP`` per step: the rule is
``samples_per_step`` there, and the native controller's); ``doStep(t, h)`` runs ``m`` samples
with the inputs set before it held over the step, as a sampled controller
sees the signals of a host with a coarser step, and the outputs after it are
those of the last sample. Any other ``h`` is refused (``fmi2Discard``, the
reason naming ``h`` and ``Ts``). Time is counted in samples: the FMU is at
``t0 + k Ts`` with an integer ``k`` that each step advances by its ``m``, so
the check of the communication point stays exact however ``m`` changes. With
``m = 1`` the output ``omega_d`` after ``doStep(t, Ts)`` is the command
computed from the inputs at ``t``, to be held over ``[t, t + Ts]`` (so a
master steps the controller before the plant).

After each step the outputs and the state of the torque loop are checked for
finiteness; a step after which one is not finite fails (the variable and time
named) instead of publishing a NaN or a command latched at the saturation by
an infinite state. The compensator's output enters the torque loop's input and
the velocity filter's enters ``tau_d`` at the same sample, so a non-finite
state of either shows there too (the velocity filter's only where it is used,
in impedance mode); checking those two small states on every step would cost
more than a third of a sample.
"""

from __future__ import annotations

import numpy as np
from seafmu_slave_base import SeaSlaveBase, check_finite

from sea_fmu.core.controller import (
    STEP_RULE,
    ControllerConfig,
    SeaControllerModel,
    samples_per_step,
)

_ARRAYS = ("torque", "compensator", "velocity")


class SeaController(SeaSlaveBase):
    """Sampled 2-DOF / PI torque and impedance controller (FMI 2.0 co-simulation)."""

    MODEL = "SeaController"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = f"{self.description}. {STEP_RULE}"
        self._m = 1

    def _build(self) -> None:
        self._core = SeaControllerModel(ControllerConfig.from_values(self._v))
        self._publish()

    def _publish(self) -> None:
        core = self._core
        omega_d, tau_d = core.omega_d, core.tau_d
        total = omega_d + tau_d + core.torque.x.sum()
        if total - total != 0.0:  # a NaN or inf somewhere (or an overflow of the sum)
            check_finite((("omega_d", omega_d), ("tau_d", tau_d)))
            check_finite((f"the torque loop's state x[{i}]", float(value))
                         for i, value in enumerate(core.torque.x))
        v = self._v
        v["omega_d"] = omega_d
        v["tau_d"] = tau_d

    def _initial_step(self) -> float:
        return self._core.config.Ts  # the clock counts samples: t = t0 + n Ts

    def _check_step(self, t: float, h: float) -> str | None:
        m, problem = samples_per_step(h, self._core.config.Ts)
        if problem is not None:
            return problem
        self._m = m
        return super()._check_step(t, h)

    def _advance(self, h: float) -> None:
        self._n += self._m  # samples, exact whatever the step

    def _step(self, t: float, h: float) -> None:
        v = self._v
        step = self._core.step
        tau_ref, phi_L_ref = v["tau_ref"], v["phi_L_ref"]
        tau_meas, phi_L_meas = v["tau_meas"], v["phi_L_meas"]
        for _ in range(self._m):
            step(tau_ref, phi_L_ref, tau_meas, phi_L_meas)
        self._publish()

    def _core_state(self):
        state = self._core.get_state()
        for key in _ARRAYS:
            state[key] = [float(x) for x in np.asarray(state[key]).ravel()]
        return state

    def _set_core_state(self, state) -> None:
        state = dict(state)
        for key in _ARRAYS:
            state[key] = np.array(state[key], dtype=float)
        self._core.set_state(state)
        self._publish()
