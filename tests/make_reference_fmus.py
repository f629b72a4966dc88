"""Write the Reference-FMUs cross-check files of every model from the core models.

``python tests/make_reference_fmus.py`` writes, per model, in
``tests/data/reference_fmus/<Model>/`` (the layout of modelica/Reference-FMUs, where
these files sit beside each model's sources, and of the FMI cross-check repository,
where they sit beside the ``.fmu``):

* ``<Model>_in.csv``: the inputs, one row per communication point (``time`` first, then
  every input of the table, by name); a co-simulation host sets the row of ``t_n`` before
  the step from ``t_n``, so no host interpolates between rows; for model exchange
  (:data:`ME_MODELS`) the same inputs as a staircase, each change a repeated time;
* ``<Model>_ref.opt``: ``StartTime``, ``StopTime``, ``StepSize``, ``OutputInterval``,
  ``RelTol`` (the tolerance a model-exchange host's solver gets; co-simulation
  ignores it);
* ``<Model>_ref.csv``: the outputs at every output point, computed here by the core
  models of :mod:`sea_fmu.core` with the table's default parameters (never by an FMU:
  the suite checks the FMUs, pythonfmu and native, against these rows;
  tests/fmu/test_fmu_reference.py).

The files are small (a few hundred rows) and written with ``repr`` of each float, so
a rerun on the same machine gives the same bytes; the check is within a tolerance,
never byte for byte.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from sea_fmu.core import interface
from sea_fmu.core.controller import ControllerConfig, SeaControllerModel
from sea_fmu.core.human import HumanArmModel
from sea_fmu.core.params import MechanismParams, SeaParams
from sea_fmu.core.plant import SeaPlantModel
from sea_fmu.core.sources import Constant

ROOT = Path(__file__).resolve().parent / "data" / "reference_fmus"
START, STOP, STEP = 0.0, 0.5, 1e-3
N = round((STOP - START) / STEP)
REL_TOL = 1e-6


def grid() -> np.ndarray:
    """The communication points ``t_n = t0 + n h`` (an integer count, never ``t += h``)."""
    return START + np.arange(N + 1) * STEP


def table(model: str) -> tuple[interface.Variable, ...]:
    """The interface table of ``model`` (a pythonfmu/native model or a native-only one)."""
    return {**interface.MODELS, **interface.NATIVE_ONLY}[model].table


def _defaults(model: str) -> dict:
    return {v.name: v.start for v in table(model)}


def _inputs(model: str) -> list[str]:
    return [v.name for v in table(model) if v.causality == "input"]


def _outputs(model: str) -> list[str]:
    return [v.name for v in table(model) if v.causality == "output"]


def plant_inputs(t: np.ndarray) -> dict[str, np.ndarray]:
    """omega_d: a 3 Hz sine, then a command past the saturation (60 rad/s) that winds
    the winch until one cable is slack and the other spring at its end stop, then back."""
    omega = np.where(t < 0.2, 8.0 * np.sin(2 * math.pi * 3.0 * t),
                     np.where(t < 0.4, 60.0, -20.0))
    return {"omega_d": omega, "phi_L_in": np.zeros_like(t), "tau_h": np.zeros_like(t)}


def plant_reference(t, u):
    v = _defaults("SeaPlant")
    plant = SeaPlantModel(sea=SeaParams(**{n: v[n] for n in (
        "J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max", "r_winch", "T_d")}),
        mech=MechanismParams(**{n: v[n] for n in (
            "J_L", "b_L", "spring_free_length", "spring_max_length", "spring_pretension",
            "stop_stiffness_ratio", "encoder_resolution")}),
        load_mode=v["load_mode"], noise_variance=v["noise_variance"], seed=v["seed"],
        max_substep=v["max_substep"])
    plant.reset(v["phi_A0"], v["phi_L0"])
    rows = [plant.outputs()]
    for n in range(N):
        plant.step(t[n], STEP, u["omega_d"][n], u["phi_L_in"][n], u["tau_h"][n])
        rows.append(plant.outputs())
    return rows


def controller_inputs(t):
    """Torque mode: a 0.01 N.m step at 0.05 s (below the saturation of omega_d)
    and a 2 Hz sine; the measured torque a first-order lag of the reference."""
    ref = np.where(t >= 0.05, 0.01, 0.0) + 0.005 * np.sin(2 * math.pi * 2.0 * t)
    meas = 0.8 * ref * (1.0 - np.exp(-t / 0.02))
    return {"tau_ref": ref, "phi_L_ref": np.zeros_like(t), "tau_meas": meas,
            "phi_L_meas": 0.1 * np.sin(2 * math.pi * 1.0 * t)}


def controller_reference(t, u):
    core = SeaControllerModel(ControllerConfig.from_values(_defaults("SeaController")))
    rows = [{"omega_d": core.omega_d, "tau_d": core.tau_d}]
    for n in range(N):
        core.step(u["tau_ref"][n], u["phi_L_ref"][n], u["tau_meas"][n], u["phi_L_meas"][n])
        rows.append({"omega_d": core.omega_d, "tau_d": core.tau_d})
    return rows


def arm_inputs(t):
    """The handle moved at 1.5 Hz (angle and its speed)."""
    w = 2 * math.pi * 1.5
    return {"phi_L": 0.5 * np.sin(w * t), "omega_L": 0.5 * w * np.cos(w * t)}


def arm_reference(t, u):
    v = _defaults("HumanArm")
    arm = HumanArmModel(**{n: v[n] for n in ("K_h", "B_h", "amplitude", "frequency", "offset",
                                             "pulse_time", "pulse_amplitude",
                                             "pulse_duration")})
    # tau_h is a direct feedthrough of the inputs: at t_n it is computed with the inputs
    # set for the step that ended there (the row of t_(n-1)), as a host that sets the
    # inputs of t_n only before the next step reads it
    rows = [{"tau_h": arm.tau_h(t[0], u["phi_L"][0], u["omega_L"][0])}]
    for n in range(1, N + 1):
        rows.append({"tau_h": arm.tau_h(t[n], u["phi_L"][n - 1], u["omega_L"][n - 1])})
    return rows


def source_reference(t, u):
    v = _defaults("SignalSource")
    return [{"y": float(y)} for y in Constant(value=v["value"]).values(t)]


#: Model -> (inputs of the grid, reference rows of the grid).
MODELS = {
    "SeaPlant": (plant_inputs, plant_reference),
    "SeaController": (controller_inputs, controller_reference),
    "HumanArm": (arm_inputs, arm_reference),
    "SignalSource": (lambda t: {}, source_reference),
    # the plant as model exchange: the same run (the co-simulation plant's RK4 is exact
    # to ~1e-9 of range here); its inputs as a staircase (below), the solver's tolerance
    "SeaPlantME": (plant_inputs, plant_reference),
}
#: Models whose hosts integrate continuous time: the relative tolerance of the solver and
#: inputs written as a staircase (each change a repeated time: the value held over the
#: step that ends there, then the new one), since an ME host interpolates between rows.
ME_MODELS = {"SeaPlantME": 1e-9}


def _csv(path: Path, names: list[str], columns: list) -> None:
    lines = [",".join(names)]
    for row in zip(*columns):
        lines.append(",".join(repr(float(x)) for x in row))
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def write(model: str, root: Path = ROOT) -> Path:
    """Write the three files of ``model`` into ``root/<model>/``; return the folder."""
    make_inputs, make_reference = MODELS[model]
    t = grid()
    inputs = make_inputs(t)
    assert list(inputs) == _inputs(model), (model, list(inputs))
    rows = make_reference(t, inputs)
    folder = root / model
    folder.mkdir(parents=True, exist_ok=True)
    if inputs and model in ME_MODELS:
        times = np.repeat(t, 2)[1:]                                # t0 t1 t1 t2 t2 ... tN
        held = [np.repeat(c, 2)[:-1] for c in inputs.values()]     # u0 u0 u1 u1 u2 ... uN
        _csv(folder / f"{model}_in.csv", ["time", *inputs], [times, *held])
    elif inputs:
        _csv(folder / f"{model}_in.csv", ["time", *inputs], [t, *inputs.values()])
    else:
        (folder / f"{model}_in.csv").unlink(missing_ok=True)
    outputs = _outputs(model)
    _csv(folder / f"{model}_ref.csv", ["time", *outputs],
         [t, *([r[name] for r in rows] for name in outputs)])
    (folder / f"{model}_ref.opt").write_text(
        f"StartTime, {START!r}\nStopTime, {STOP!r}\nStepSize, {STEP!r}\n"
        f"OutputInterval, {STEP!r}\nRelTol, {ME_MODELS.get(model, REL_TOL)!r}\n",
        encoding="ascii")
    return folder


def main(argv: list[str]) -> int:
    for model in argv or list(MODELS):
        print(write(model))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
