"""SeaController FMU: :class:`sea_fmu.core.controller.SeaControllerModel` at sample time Ts.

Parameters, inputs and outputs are those of ``sea_fmu.core.interface.SEA_CONTROLLER``.
C1, C2 and C_L are synthesised when the FMU leaves initialisation mode, from
its own parameters. Every communication step must be ``Ts`` (relative
tolerance 1e-9) and start at ``t0 + n Ts``. After ``doStep(t, Ts)`` the output
``omega_d`` is the command computed from the inputs at ``t``, to be held over
``[t, t + Ts]`` (so a master steps the controller before the plant).
"""

from __future__ import annotations

import numpy as np
from seafmu_slave_base import STEP_RTOL, SeaSlaveBase

from sea_fmu.core.controller import ControllerConfig, SeaControllerModel

_ARRAYS = ("torque", "compensator", "velocity")


class SeaController(SeaSlaveBase):
    """Sampled 2-DOF / PI torque and impedance controller (FMI 2.0 co-simulation)."""

    MODEL = "SeaController"

    def _build(self) -> None:
        self._core = SeaControllerModel(ControllerConfig.from_values(self._v))
        self._publish()

    def _publish(self) -> None:
        self._v["omega_d"] = self._core.omega_d
        self._v["tau_d"] = self._core.tau_d

    def _initial_step(self) -> float:
        return self._core.config.Ts

    def _check_step(self, t: float, h: float) -> str | None:
        Ts = self._core.config.Ts
        if not abs(h - Ts) <= STEP_RTOL * Ts:
            return f"communication step size {h!r} s is not the sample time Ts = {Ts!r} s"
        return super()._check_step(t, h)

    def _step(self, t: float, h: float) -> None:
        v = self._v
        self._core.step(v["tau_ref"], v["phi_L_ref"], v["tau_meas"], v["phi_L_meas"])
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
