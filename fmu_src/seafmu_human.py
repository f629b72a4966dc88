"""HumanArm FMU: :class:`sea_fmu.core.human.HumanArmModel` (no physics here).

Parameters, inputs and outputs are those of ``sea_fmu.core.interface.HUMAN_ARM``.
The arm is stateless and ``tau_h`` is a direct feedthrough: it is
``tau_h(t, phi_L, omega_L)`` at the FMU's current time ``t`` (``t0`` after
initialisation, ``t + h`` after ``doStep(t, h)``) and the latest inputs. A
``tau_h`` that is not finite is never published: after a step it fails the
step (its value and the time named), after a ``fmi2SetReal`` the last value
stays until the next step rejects the inputs.
"""

from __future__ import annotations

from seafmu_slave_base import NonFiniteError, SeaSlaveBase

from sea_fmu.core.errors import SeaFmuError
from sea_fmu.core.human import HumanArmModel
from sea_fmu.core.params import check_value

_PARAMS = ("K_h", "B_h", "amplitude", "frequency", "offset", "pulse_time",
           "pulse_amplitude", "pulse_duration")


class HumanArm(SeaSlaveBase):
    """Human arm at the handle: impedance around an intended motion (FMI 2.0 co-simulation)."""

    MODEL = "HumanArm"

    def _build(self) -> None:
        self._core = HumanArmModel(**{n: self._v[n] for n in _PARAMS})
        self._refresh(strict=True)

    def _refresh(self, strict: bool = False) -> None:
        """``tau_h`` at the current time and inputs.

        A value that is not finite (or an input that is not) keeps the last one;
        with ``strict`` it raises :class:`NonFiniteError` (after a step).
        """
        if self._core is None:
            return
        v = self._v
        try:
            tau_h = self._core.tau_h(self.time(), v["phi_L"], v["omega_L"])
        except (SeaFmuError, ValueError):
            return  # the next doStep rejects the input and names it
        if tau_h - tau_h != 0.0:
            if strict:
                raise NonFiniteError("tau_h", tau_h)
            return
        v["tau_h"] = tau_h

    def _inputs_changed(self) -> None:
        self._refresh()

    def _step(self, t: float, h: float) -> None:
        check_value("phi_L", self._v["phi_L"], minimum=None)
        check_value("omega_L", self._v["omega_L"], minimum=None)

    def _after_step(self) -> None:
        self._refresh(strict=True)

    def _core_state(self):
        return {}

    def _set_core_state(self, state) -> None:
        self._refresh()
