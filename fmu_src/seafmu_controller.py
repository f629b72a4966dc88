"""SeaController FMU: :class:`sea_fmu.controller.SeaControllerModel` at sample time Ts.

Parameters, inputs and outputs are those of ``sea_fmu.interface.SEA_CONTROLLER``.
C1, C2 and C_L are synthesised when the FMU leaves initialisation mode, from
its own parameters. Every communication step must be ``Ts`` (relative
tolerance 1e-9) and start at ``t0 + n Ts``. After ``doStep(t, Ts)`` the output
``omega_d`` is the command computed from the inputs at ``t``, to be held over
``[t, t + Ts]`` (so a master steps the controller before the plant).
"""

from __future__ import annotations

import numpy as np
from seafmu_slave_base import STEP_RTOL, SeaSlaveBase

from sea_fmu.controller import ControllerConfig, SeaControllerModel
from sea_fmu.errors import ParameterError
from sea_fmu.interface import METHOD_CODES
from sea_fmu.params import DesignWeights, PIGains, SeaParams

_SEA = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max")
_ARRAYS = ("torque", "compensator", "velocity")


class SeaController(SeaSlaveBase):
    """Sampled 2-DOF / PI torque and impedance controller (FMI 2.0 co-simulation)."""

    MODEL = "SeaController"

    def _build(self) -> None:
        v = self._v
        method = METHOD_CODES.get(v["method"])
        if method is None:
            codes = ", ".join(f"{k} {name}" for k, name in METHOD_CODES.items())
            raise ParameterError("method", f"must be one of {codes}; got {v['method']!r}")
        config = ControllerConfig(
            mode=v["mode"], structure=v["structure"],
            sea=SeaParams(**{n: v[n] for n in _SEA}),
            weights=DesignWeights(rho=v["rho"], lam=v["lam"], k=v["k"]),
            gains=PIGains(Kp=v["Kp"], Ki=v["Ki"]),
            Ts=v["Ts"], I_d=v["I_d"], B_d=v["B_d"], compensator=bool(v["compensator"]),
            compensator_kind=v["compensator_kind"],
            compensator_cutoff_hz=v["compensator_cutoff_hz"], method=method, T_f=v["T_f"])
        self._core = SeaControllerModel(config)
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
