"""Identify the actuator from a recorded experiment (load fixed): ``identify(data)``.

The plant with the load clamped is the velocity servo on the motor inertia, the spring
and a pure input delay::

    tau_L(s) = P(s) e^{-s T_d} omega_d(s),
    P(s) = K_s (K_pv s + K_iv) / (J_A s^3 + (b_f + K_pv) s^2 + (K_s + K_iv) s)

:func:`identify` reads a record (:mod:`.data`), fits the exactly sampled model to it by
output error (:mod:`.model`, :mod:`.fit`), compares it with the nonparametric Welch
estimate (:mod:`.frf`) and returns an :class:`~.result.Identification`, whose
:meth:`~.result.Identification.write` writes the parameter file ``params.json`` and a
report. See ``docs/identification.md``.

Examples
--------
>>> from sea_fmu.ident import identify                      # doctest: +SKIP
>>> ident = identify("results/identify_chirp/noisy.csv")   # doctest: +SKIP
>>> ident.parameters["J_A"], ident.intervals["J_A"]        # doctest: +SKIP
>>> ident.write("results/identify_chirp/ident")            # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sea_fmu import __version__
from sea_fmu.core.errors import ParameterError
from sea_fmu.core.params import MechanismParams, SeaParams

from .data import MOTOR_OUTPUTS, IdentificationError, Record, load_record
from .fit import CONFIDENCE, Fit, check_residuals, output_error_fit
from .frf import compare, estimate, model_response
from .model import PHYSICAL, coefficients
from .ranges import check_estimates, check_fixed, realisable_delay
from .result import (
    COEFFICIENT_TEXT,
    PARAMETERS,
    Coefficient,
    Identification,
    undetermined,
    write_param_file,
)

__all__ = ["identify", "Identification", "Coefficient", "IdentificationError",
           "write_param_file", "identifiable_text", "identified_here", "EXPLANATION",
           "scenario_context", "PARAMETERS", "default_fixed"]


def default_fixed() -> dict[str, float]:
    """``{"K_s": <Table 1 value>}``: the spring's datasheet stiffness, fixed by default."""
    return {"K_s": SeaParams().K_s}


def scenario_context(scenario: str | Path | Mapping[str, Any],
                     variant: str | None = None) -> dict[str, Any]:
    """What a scenario tells identification: the plant instance, its nominal values.

    The scenario is read and checked as ``sea-fmu validate`` and ``run`` read it
    (:func:`sea_fmu.cosim.scenario.load.load_scenario`: a regular file within the
    scenario size limit, bounded YAML, the schema), so that a malformed one is refused
    with its file, line and field.

    Parameters
    ----------
    scenario : path or mapping
        A scenario file (YAML) or its parsed content.
    variant : str, optional
        The variant that recorded the data (its overrides apply), if the scenario has it.

    Returns
    -------
    dict
        ``plant`` (instance name), ``plant_parameters`` (its parameter values),
        ``design`` (the controller's design parameters J_A ... K_iv, the nominal model),
        ``name`` and ``sampling`` (``step``, ``output_interval``, ``source``).

    Raises
    ------
    IdentificationError
        If the scenario cannot be read or is invalid (every problem listed), or names no
        plant instance.
    """
    import yaml

    from sea_fmu.cosim.scenario.load import load_scenario, parse_scenario
    from sea_fmu.cosim.scenario.schema import ScenarioError

    where = str(scenario) if isinstance(scenario, (str, Path)) else "the scenario"
    try:
        if isinstance(scenario, (str, Path)):
            sc = load_scenario(scenario)
        else:
            sc = parse_scenario(yaml.safe_dump(dict(scenario)))
    except ScenarioError as exc:
        raise IdentificationError(where, "invalid scenario: " + "; ".join(exc.problems)) \
            from None
    except yaml.YAMLError as exc:
        raise IdentificationError(where, f"cannot be read as a scenario ({exc})") from None
    plant = design = None
    for name, inst in sc.instances.items():
        stem = Path(str(inst.fmu)).stem
        if stem in ("SeaPlant", "SeaPlantBridge") and plant is None:
            plant = name
        if stem == "SeaController" and design is None:
            design = name
    if plant is None:   # a user's FMU: the instance the command is connected to
        for c in sc.connections:
            if c.to.endswith(".omega_d"):
                plant = c.to.rpartition(".")[0]
    if plant is None:
        raise IdentificationError(where, "no plant instance (SeaPlant, SeaPlantBridge, or "
                                  "an instance whose omega_d is connected)")
    params = dict(sc.instances[plant].parameters or {})
    dparams = dict(sc.instances[design].parameters or {}) if design else {}
    for ref, value in (sc.variants.get(variant) or {}).items():
        inst, _, name = ref.rpartition(".")
        target = params if inst == plant else dparams if inst == design else {}
        target[name] = value
    return {"plant": plant, "plant_parameters": params, "name": sc.name,
            "sampling": {"step": float(sc.time.step),
                         "output_interval": None if sc.time.output_interval is None
                         else float(sc.time.output_interval), "source": where},
            "design": {n: float(dparams[n]) for n in PHYSICAL if n in dparams
                       and isinstance(dparams[n], (int, float))}}


#: What a fixed-load record can identify, in general (``identify.md`` and
#: ``identify.json`` carry it; the terminal gets :func:`identified_here` only).
EXPLANATION = (
    "With the load fixed, tau_L/omega_d = P(s) e^(-s T_d), P(s) = (b1 s + b0) / "
    "(s^3 + a2 s^2 + a1 s) with b1 = K_s K_pv/J_A, b0 = K_s K_iv/J_A, "
    "a2 = (b_f + K_pv)/J_A, a1 = (K_s + K_iv)/J_A: from the torque alone these four "
    "combinations (and the delay T_d) are identifiable, not the five parameters; "
    "one must be fixed (K_s, from the spring's datasheet, by default). The winch "
    "angle gives phi_A/omega_d = P(s)/K_s (omega_A, s P(s)/K_s): K_pv/J_A, "
    "K_iv/J_A, a2 and a1, again four. Recorded together, the torque and the winch "
    "angle give their ratio K_s (tau_L = K_s phi_A with the load fixed), and all "
    "five separate. Identifiable without fixing anything, from either signal: "
    "K_iv/K_pv (the servo's zero, b0/b1), (K_s + K_iv)/J_A and (b_f + K_pv)/J_A "
    "(the servo's poles) and T_d.")

#: The caveat of a fit of the torque and the winch angle together.
RIG_TORQUE_NOTE = (
    "Note: on the rig the torque reading is the spring's deflection times "
    "its datasheet stiffness, so K_s from tau_L/phi_A checks that stiffness "
    "against the winch encoder (cable stretch, pretension), not against an "
    "independent torque sensor.")


def identified_here(channels: set[str], fixed: Mapping[str, float],
                    undetermined_names: tuple[str, ...] = ()) -> list[str]:
    """What this fit identifies, one short line each: the outputs fitted and what they
    separate, and the estimates the data leave undetermined (if any)."""
    torque = "tau_L" in channels
    motor = [c for c in MOTOR_OUTPUTS if c in channels]
    used = ", ".join((["the torque"] if torque else []) + motor)
    phys_fixed = [k for k in fixed if k != "T_d"]
    if torque and motor and not phys_fixed:
        here = "all five separate and are estimated"
    elif torque and motor:
        here = ("all five could separate; " + ", ".join(phys_fixed) + " held fixed here "
                "(--free K_s estimates K_s)")
    else:
        here = "four combinations are identifiable"
    fixed_txt = ", ".join(f"{k} = {v:.6g}" for k, v in fixed.items()) or "nothing"
    lines = [f"Fitted here: {used}; so {here}; fixed: {fixed_txt}."]
    if undetermined_names:
        lines.append("Not determined by these data (interval wider than a factor 2, or at "
                     "the search edge): " + ", ".join(undetermined_names)
                     + "; excite more (amplitude, bandwidth) or record the winch angle.")
    return lines


def identifiable_text(channels: set[str], fixed: Mapping[str, float],
                      undetermined_names: tuple[str, ...] = ()) -> str:
    """Which combinations of the physical parameters the fitted outputs identify: the
    :data:`EXPLANATION`, :func:`identified_here` and, for the torque and the winch
    angle together, the :data:`RIG_TORQUE_NOTE`."""
    here = identified_here(channels, fixed, undetermined_names)
    note = ([RIG_TORQUE_NOTE] if "tau_L" in channels
            and any(c in channels for c in MOTOR_OUTPUTS) else [])
    return " ".join([EXPLANATION, here[0], *note, *here[1:]])


def identify(data: str | Path | Mapping[str, Any], *, fixed: Mapping[str, float] | None = None,
             scenario: str | Path | Mapping[str, Any] | None = None,
             outputs: tuple[str, ...] | None = None,
             initial: Mapping[str, float] | None = None, plant: str | None = None,
             delay: float | None = None) -> Identification:
    """Identify the plant (load fixed) from a recorded run.

    Parameters
    ----------
    data : path or mapping
        CSV written by ``sea-fmu run`` (``time``, ``<plant>.omega_d`` and at least one of
        ``<plant>.tau_L_meas`` / ``tau_L``, ``phi_A``, ``omega_A``), or column -> array.
    fixed : mapping, optional
        Parameters held at a value (any of J_A, b_f, K_pv, K_iv, K_s, T_d), SI. Default
        :func:`default_fixed` (K_s at the Table 1 value); ``{}`` frees K_s (needs the
        torque and the winch angle or speed).
    scenario : path or mapping, optional
        The scenario that recorded ``data``: names the plant instance, its ``omega_max``
        and spring geometry (checks), and the controller's design parameters (the start).
    outputs : tuple of str, optional
        Plant outputs to fit; default the torque (``tau_L_meas``, else ``tau_L``) and
        ``phi_A`` (else ``omega_A``), those recorded.
    initial : mapping, optional
        Start of the search (default: the scenario's design parameters, else Table 1).
    plant : str, optional
        Plant instance name (default from the scenario, else the one recording outputs).
    delay : float, optional
        Start of the delay search [s] (default: 0 and 2 samples are tried).

    Returns
    -------
    Identification

    Raises
    ------
    IdentificationError
        If the data cannot identify the plant (the message names the column or the
        parameter and says why): among others a record that is not one row per step
        (:data:`~.data.MODEL_ASSUMES`; from its time column, ``omega_cmd``, held
        outputs, the ``metrics.json`` beside it, the scenario, the fit's residual); a
        fixed value (before anything is read) or an estimate (before anything is
        written) that ``sea-fmu design``, ``rig`` or ``build`` would refuse
        (:func:`~.ranges.check_plant`); an invalid scenario (every problem, file:line).
    """
    fixed = default_fixed() if fixed is None else dict(fixed)
    check_fixed(fixed)
    variant = Path(data).stem if isinstance(data, (str, Path)) else None
    ctx = scenario_context(scenario, variant) if scenario is not None else {}
    pp = ctx.get("plant_parameters", {})
    try:
        sea = SeaParams(**{n: pp[n] for n in ("omega_max", "r_winch") if n in pp})
        mech_names = ("spring_free_length", "spring_max_length", "spring_pretension")
        mech = MechanismParams(**{n: pp[n] for n in mech_names if n in pp})
    except ParameterError as exc:
        raise IdentificationError(str(scenario), f"plant parameter {exc}") from None
    rec = load_record(data, plant=plant or ctx.get("plant"), outputs=outputs, sea=sea,
                      mech=mech, sampling=ctx.get("sampling"))
    if outputs is None and "phi_A" in rec.outputs and "omega_A" in rec.outputs:
        rec = _drop(rec, "omega_A")     # the derivative of phi_A: no new information
    start = SeaParams().as_dict()
    start.update(ctx.get("design", {}))
    start.update(dict(initial or {}))
    f = output_error_fit(rec, {n: float(start[n]) for n in PHYSICAL}, fixed, delay=delay)
    check_residuals(rec, f)
    params = dict(f.parameters, T_d=realisable_delay(f.parameters["T_d"], f.intervals["T_d"]))
    check_estimates(params)            # before anything is written or compared
    und = undetermined(f)
    coef = {k: Coefficient(v, f.coefficient_intervals[k], COEFFICIENT_TEXT[k])
            for k, v in coefficients(f.parameters).items()}
    frfs, frf_q = {}, {}
    for c in rec.outputs:
        est = estimate(rec.u, rec.outputs[c], rec.h, rec.reference)
        frfs[c] = est
        frf_q[c] = compare(est, est.smoothed(
            lambda ff, c=c: model_response(params, params["T_d"], rec.h, c, ff)))
    quality = {"outputs": {c: {"nrmse": f.nrmse[c], "sigma": f.sigma[c],
                               "offset": f.offsets[c], "column": rec.columns[c]}
                           for c in rec.outputs},
               "frf": frf_q, "samples": rec.n, "h": rec.h, "dof": f.dof,
               "residual_variance": f.cost, "evaluations": f.nfev,
               "correlation": {"names": list(f.free), "matrix": f.correlation.tolist()}}
    if params["T_d"] != f.parameters["T_d"]:    # see ranges.realisable_delay
        quality["T_d_fitted"] = f.parameters["T_d"]
    source = {"tool": "sea-fmu identify", "sea_fmu_version": __version__,
              "data": rec.source, "columns": dict(rec.columns),
              "scenario": str(scenario) if isinstance(scenario, (str, Path)) else
              ctx.get("name"), "method": "output error, exact ZOH model with input delay",
              "confidence": CONFIDENCE}
    return Identification(params, dict(f.intervals), coef,
                          identifiable_text(set(rec.outputs), fixed, und), quality,
                          dict(fixed), und, source, rec, f, frfs)


def _drop(rec: Record, name: str) -> Record:
    from dataclasses import replace

    return replace(rec, outputs={k: v for k, v in rec.outputs.items() if k != name},
                   columns={k: v for k, v in rec.columns.items() if k != name})


__all__ += ["Fit", "Record"]
