"""The ranges an identified plant must lie in: those of the commands that read ``params.json``.

``sea-fmu design --params``, ``sea-fmu rig --params`` and ``sea-fmu build --native
--params`` read the parameter file identification writes. They accept a plant if

* :class:`~sea_fmu.core.params.SeaParams` accepts its values (``J_A``, ``K_s``,
  ``K_pv``, ``K_iv`` finite and > 0, ``b_f`` finite and >= 0, ``0 <= T_d <=``
  :data:`~sea_fmu.core.params.T_D_MAX`), the check of every one of the three;
* the plant model accepts them (:class:`~sea_fmu.core.plant.SeaPlantModel`, what the
  SeaPlant FMU and ``sea-fmu rig`` build, in each load mode: its RK4 substep must
  resolve the fastest mode, so a tiny ``J_A`` is refused);
* and, for ``design`` (and the controller the native FMU designs at start-up), both
  designs can be made for it at the default Pade order
  (:data:`~sea_fmu.core.synthesis.PADE_ORDER`): the 2-DOF H2 and the PI design of
  :mod:`sea_fmu.core.synthesis`, whose checks include the Pade approximant's phase error
  at the design's bandwidth (so ``T_d`` is at most about 22 ms at the paper's plant), the
  shortest delay it realises (:data:`T_D_MIN`) and the stability of the loops,
  continuous and sampled at the controller's default ``Ts``.

:func:`check_plant` applies exactly these checks, through the same functions, to a fixed
value before the fit (with the nominal values for the parameters still free) and to the
estimates before anything is written; :func:`~.result.write_param_file` applies it to
what it writes.
"""

from __future__ import annotations

from collections.abc import Mapping

from sea_fmu.core.controller import ControllerConfig
from sea_fmu.core.discrete import check_sampled_loop
from sea_fmu.core.errors import DesignError, ParameterError
from sea_fmu.core.params import T_D_MAX, SeaParams
from sea_fmu.core.plant import LoadMode, SeaPlantModel
from sea_fmu.core.synthesis import PADE_ORDER, PADE_T_D_MIN, design_pi, design_two_dof

from .data import IdentificationError

__all__ = ["check_plant", "check_fixed", "check_estimates", "realisable_delay", "PLANT_NAMES",
           "RANGES", "T_D_MIN"]

#: Sample time and discretisation at which the sampled loops are checked: the
#: controller's defaults (those of ``sea-fmu design`` and of the FMUs).
DESIGN_TS = ControllerConfig().Ts
DESIGN_METHOD = ControllerConfig().method
#: Shortest non-zero delay the default design realises (:data:`PADE_T_D_MIN`) [s].
T_D_MIN = PADE_T_D_MIN[PADE_ORDER]
#: The plant parameters a parameter file gives (the names of SeaPlant and SeaController).
PLANT_NAMES = ("J_A", "b_f", "K_pv", "K_iv", "K_s", "T_d")
#: The range of each, as :class:`SeaParams` checks it (for the messages).
RANGES = {"J_A": "> 0 kg.m2", "b_f": ">= 0 N.m.s/rad", "K_pv": "> 0 N.m.s/rad",
          "K_iv": "> 0 N.m/rad", "K_s": "> 0 N.m/rad",
          "T_d": f"from 0 to T_D_MAX = {T_D_MAX:g} s"}


def check_plant(values: Mapping[str, float], what: str) -> SeaParams:
    """The plant ``values`` as :class:`SeaParams`, if design, rig and build accept it.

    Parameters
    ----------
    values : mapping
        Some or all of :data:`PLANT_NAMES` (SI); the others take Table 1's values.
    what : str
        What the values are, for the message (``"fixed"``, ``"estimated"``).

    Raises
    ------
    IdentificationError
        Naming the parameter, its value and the range (a value :class:`SeaParams`
        refuses), or saying why a design cannot be made for this plant.
    """
    for name in values:
        if name not in PLANT_NAMES:
            raise IdentificationError(name, f"not a plant parameter; those are "
                                      f"{', '.join(PLANT_NAMES)}")
    try:
        sea = SeaParams(**{n: values[n] for n in PLANT_NAMES if n in values})
    except ParameterError as exc:
        v = values.get(exc.field)
        shown = f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else repr(v)
        raise IdentificationError(exc.field, f"{what} value {shown} is out of its range "
                                  f"({RANGES.get(exc.field, '?')}) that sea-fmu design, rig "
                                  f"and build check: {str(exc).partition(': ')[2]}") from None
    for mode in LoadMode:
        try:
            SeaPlantModel(sea, load_mode=mode)
        except ParameterError as exc:
            raise IdentificationError(_culprit(str(exc)), f"SeaPlant (and sea-fmu rig) would "
                                      f"refuse the plant with the {what} values "
                                      f"({_listed(sea)}) in load mode {int(mode)} "
                                      f"({mode.name.lower()}): {exc}") from None
    try:
        for design in (design_two_dof(sea, pade_order=PADE_ORDER),
                       design_pi(sea, pade_order=PADE_ORDER)):
            check_sampled_loop(design, DESIGN_TS, DESIGN_METHOD)
    except DesignError as exc:
        raise IdentificationError(_culprit(str(exc)), f"sea-fmu design --params would refuse "
                                  f"the plant with the {what} values ({_listed(sea)}) at its "
                                  f"default Pade order {PADE_ORDER}: {exc}") from None
    except (ArithmeticError, ValueError) as exc:    # a synthesis overflowed (extreme values)
        raise IdentificationError("parameters", f"no design can be made for the plant with "
                                  f"the {what} values: {exc}") from None
    return sea


def _listed(sea: SeaParams) -> str:
    return ", ".join(f"{n} = {getattr(sea, n):.6g}" for n in PLANT_NAMES)


def _culprit(message: str) -> str:
    head = message.partition(":")[0]
    return head if head in PLANT_NAMES else "parameters"


def check_fixed(fixed: Mapping[str, object]) -> None:
    """Refuse a fixed value out of its range before anything is read.

    Each value is checked alone against :class:`SeaParams`' range, then the plant of
    the fixed values and Table 1 for the others through :func:`check_plant` (a delay
    the default design cannot approximate is refused here, not after the fit).
    """
    for name, value in fixed.items():
        if name not in PLANT_NAMES:
            raise IdentificationError(name, f"not a plant parameter; fix one of "
                                      f"{', '.join(PLANT_NAMES)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise IdentificationError(name, f"fixed value must be a number, got {value!r}")
        check_plant({name: value}, "fixed")
    check_plant(fixed, "fixed")


def check_estimates(parameters: Mapping[str, float]) -> SeaParams:
    """Refuse estimates that design, rig or build would refuse (see :func:`check_plant`)."""
    return check_plant(parameters, "estimated")


def realisable_delay(T_d: float, interval: tuple[float, float]) -> float:
    """The delay estimate as the designs take it: below :data:`T_D_MIN`, 0 or T_D_MIN.

    The default design refuses a delay in ``(0, T_D_MIN)`` (its Pade approximant cannot
    be realised in double precision). An estimate there whose interval holds the nearer
    of 0 and ``T_D_MIN`` is taken as that value (at 1 ms samples ``T_D_MIN`` is 1e-4 of a
    sample: the fit cannot tell them apart); otherwise it is returned unchanged, and
    :func:`check_estimates` refuses it.
    """
    if not 0.0 < T_d < T_D_MIN:
        return T_d
    near = 0.0 if T_d < 0.5 * T_D_MIN else T_D_MIN
    return near if interval[0] <= near <= interval[1] else T_d
