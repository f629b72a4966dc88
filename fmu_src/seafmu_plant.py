"""SeaPlant FMU: the physical SEA of :class:`sea_fmu.core.plant.SeaPlantModel` (no physics here).

Parameters, inputs and outputs are those of ``sea_fmu.core.interface.SEA_PLANT``.
After ``doStep(t, h)`` the outputs are the plant's at ``t + h``; the inputs
are held over ``[t, t + h]``. Any communication step size is accepted; the
plant integrates with fixed RK4 substeps of at most ``max_substep``.

Every output is checked for finiteness before it is published: a step after
which one is not finite fails (``fmi2Discard``, the output and time named) and
the outputs stay at the last valid values. The outputs are the integrator
states ``phi_A``, ``omega_A``, ``phi_L``, ``omega_L`` and functions of them; the
one state that is not an output (the servo integral) enters ``omega_A`` within
the same RK4 substep, so a non-finite state always shows in an output.
"""

from __future__ import annotations

from operator import attrgetter

from seafmu_slave_base import SeaSlaveBase, check_finite

from sea_fmu.core.params import MechanismParams, SeaParams
from sea_fmu.core.plant import OUTPUT_NAMES, SeaPlantModel

_SEA = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max", "r_winch", "T_d")
_MECH = ("spring_free_length", "spring_max_length", "spring_pretension",
         "stop_stiffness_ratio", "J_L", "b_L", "encoder_resolution")
#: Plant attributes published as FMI outputs (and the two flags, as locals).
_PUBLISHED = (*OUTPUT_NAMES, "slack", "at_stop")
_read = attrgetter(*_PUBLISHED)
_N_REAL = len(OUTPUT_NAMES)


class SeaPlant(SeaSlaveBase):
    """Cable-driven series elastic actuator (FMI 2.0 co-simulation)."""

    MODEL = "SeaPlant"

    def _build(self) -> None:
        v = self._v
        plant = SeaPlantModel(sea=SeaParams(**{n: v[n] for n in _SEA}),
                              mech=MechanismParams(**{n: v[n] for n in _MECH}),
                              load_mode=v["load_mode"], noise_variance=v["noise_variance"],
                              seed=v["seed"], max_substep=v["max_substep"])
        plant.reset(phi_A0=v["phi_A0"], phi_L0=v["phi_L0"])
        self._core = plant
        self._publish()

    def _publish(self) -> None:
        values = _read(self._core)
        total = sum(values[:_N_REAL])
        if total - total != 0.0:  # a NaN or inf among them (or an overflow of the sum)
            check_finite(zip(OUTPUT_NAMES, values, strict=False))
        self._v.update(zip(_PUBLISHED, values, strict=True))

    def _step(self, t: float, h: float) -> None:
        v = self._v
        self._core.step(t, h, v["omega_d"], v["phi_L_in"], v["tau_h"])
        self._publish()

    def _core_state(self):
        return self._core.get_state()

    def _set_core_state(self, state) -> None:
        self._core.set_state(state)
        self._publish()
