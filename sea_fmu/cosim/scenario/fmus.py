"""Which FMU an instance names, its model description, the values a run sets, and the
resolved :class:`~sea_fmu.cosim.plan.RunPlan` of one variant."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sea_fmu.cosim.fmi import FmuReadError, ModelInfo
from sea_fmu.cosim.fmi import model_info as _read_model
from sea_fmu.cosim.limits import LimitError, check_fmu_file
from sea_fmu.cosim.plan import (
    Connection,
    PlannedInstance,
    RunPlan,
    make_plan,
)

from .schema import (
    BUILTIN_FMUS,
    ME_FMUS,
    NATIVE_FMUS,
    Scenario,
    ScenarioError,
    Variant,
    split_ref,
)

# ----------------------------------------------------------------------------- FMUs


def scenarios_dir() -> Path:
    """The folder of the paper's scenario files that ship with sea-fmu.

    Installed from a wheel they sit in ``sea_fmu/_scenarios``; in a source
    checkout (or an editable install) in the repository's ``scenarios/``.
    """
    package = Path(__file__).resolve().parents[2]  # sea_fmu/
    candidates = (package / "_scenarios", package.parent / "scenarios")
    for candidate in candidates:
        if candidate.is_dir() and any(candidate.glob("*.yaml")):
            return candidate
    raise ScenarioError([f"the scenario files are not installed (looked in {candidates[0]}"
                         f" and {candidates[1]})"])


def resolve_fmu(spec: str, base_dir: Path, build: bool = True, native: bool = False) -> Path:
    """The FMU file (or extracted folder) an instance's ``fmu:`` value names.

    Parameters
    ----------
    spec : str
        A built-in name, or a path (``${VAR}`` and ``{builtin_dir}`` expanded,
        relative paths against ``base_dir``).
    base_dir : Path
        The scenario file's folder.
    build : bool
        Build the built-in FMUs if needed (for names and ``{builtin_dir}``);
        with ``False`` a built-in name resolves to its name only.
    native : bool
        Resolve a built-in name to its native C FMU (:mod:`sea_fmu.fmu.native`).

    Raises
    ------
    ScenarioError
        If the path does not exist or a variable is not set.
    """
    if native and spec not in NATIVE_FMUS:
        raise ScenarioError([f"native: only {', '.join(NATIVE_FMUS)} have a native build, "
                             f"not {spec!r}"])
    if spec in BUILTIN_FMUS:
        if not build:
            return Path(spec)
        if spec in ME_FMUS:
            from sea_fmu.fmu.native3 import build_me_fmus

            return Path(build_me_fmus(versions=["2.0"])["2.0"])
        if native:
            from sea_fmu.fmu.native import native_fmu_path

            return Path(native_fmu_path(spec))
        from sea_fmu.fmu.build import fmu_path

        return Path(fmu_path(spec))
    text = spec
    for m in re.finditer(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}|\$([A-Za-z_][A-Za-z0-9_]*)", spec):
        var = m.group(1) or m.group(2)
        if var not in os.environ:
            raise ScenarioError([f"environment variable {var} (in {spec!r}) is not set"])
    text = os.path.expandvars(text)
    if "{builtin_dir}" in text:
        if not build:
            return Path(text)
        from sea_fmu.fmu.build import build_fmus

        paths = build_fmus()
        text = text.replace("{builtin_dir}", str(Path(next(iter(paths.values()))).parent))
    path = Path(text).expanduser()
    relative = not path.is_absolute()
    if relative:
        path = (base_dir / path)
    if not path.exists():
        # the path as the filesystem was asked: absolute, '..' folded (a relative one
        # with the scenario's folder it was resolved against)
        looked = os.path.abspath(path)
        how = (f" (relative to the scenario's folder {os.path.abspath(base_dir)})"
               if relative else "")
        raise ScenarioError([f"FMU {spec!r} not found: looked for {looked}{how}; give a "
                             f"built-in name ({', '.join(BUILTIN_FMUS)}) or a path to an FMI "
                             f"2.0 co-simulation FMU or an FMI 2.0/3.0 Model Exchange FMU"])
    if path.is_dir() and not (path / "modelDescription.xml").exists():
        raise ScenarioError([f"FMU folder {path} has no modelDescription.xml"])
    try:
        check_fmu_file(path)
    except (LimitError, OSError) as exc:
        raise ScenarioError([f"FMU {spec!r}: {exc}"]) from None
    return path


def model_info(path: Path) -> ModelInfo:
    """The model description of an FMU (:func:`sea_fmu.cosim.fmi.model_info`, one cache).

    Raises
    ------
    ScenarioError
        If the FMU cannot be read or is neither an FMI 2.0 co-simulation FMU nor an
        FMI 2.0/3.0 Model Exchange FMU.
    """
    try:
        return _read_model(path)
    except FmuReadError as exc:
        raise ScenarioError([str(exc)]) from None


def effective_parameters(scenario: Scenario, infos: dict[str, ModelInfo], variant: Variant,
                         instance: str) -> dict[str, Any]:
    """Every parameter of ``instance`` as this variant runs it.

    FMU start values, overlaid with the instance's ``parameters``, overlaid with
    the variant's overrides.
    """
    out = infos[instance].parameter_starts()
    out.update(set_values(scenario, variant, instance))
    return out


def set_values(scenario: Scenario, variant: Variant, instance: str) -> dict[str, Any]:
    """The values a run sets on ``instance``: its ``parameters``, overlaid with the
    variant's overrides (what :func:`effective_parameters` lays over the start values)."""
    out = dict(scenario.instances[instance].parameters)
    for (inst, name), value in variant.overrides.items():
        if inst == instance:
            out[name] = value
    return out


def recorded_refs(sc: Scenario, infos: dict[str, ModelInfo]) -> list[tuple[str, str]]:
    """The ``(instance, variable)`` columns a run records: ``record`` (default: every
    output of every instance), then the variables the metrics read."""
    if sc.record is not None:
        rec = [split_ref(r) for r in sc.record]
    else:
        rec = [(n, name) for n in sc.instances for name in infos[n].outputs()]
    for r in sc.metric_refs():
        ref = split_ref(r)
        if ref not in rec:
            rec.append(ref)
    return rec


@dataclass(frozen=True)
class SolvedInstance(PlannedInstance):
    """A planned instance with the integrator of a Model Exchange FMU.

    ``solver`` (:class:`sea_fmu.cosim.me.MeSettings`, ``None``: the default CVODE)
    is what :class:`~sea_fmu.cosim.master.Master` hands
    :func:`sea_fmu.cosim.fmi.instantiate`; a co-simulation FMU ignores it.
    """

    solver: Any = None


def solver_settings(sc: Scenario, instance: str):
    """The :class:`~sea_fmu.cosim.me.MeSettings` of an instance's ``solver:`` (``None``
    if it has none)."""
    spec = sc.instances[instance].solver
    return None if spec is None else spec.settings()


def run_plan(sc: Scenario, infos: dict[str, ModelInfo], variant: Variant) -> RunPlan:
    """The :class:`~sea_fmu.cosim.plan.RunPlan` of one run of a checked scenario.

    What the checks resolved is handed on and not checked again: the time grid,
    the model infos, the connections, the sources as built by the checks (sampled
    on the grid here) and the recorded columns (:func:`recorded_refs`).

    Raises
    ------
    SimulationError
        If a source is not finite somewhere on the grid.
    """
    t = sc.time
    n, k = t.grid()
    instances = [SolvedInstance(name, infos[name], set_values(sc, variant, name),
                                solver_settings(sc, name)) for name in sc.instances]
    connections = [Connection(split_ref(c.from_), split_ref(c.to), c.factor, c.offset)
                   for c in sc.connections]
    return make_plan(instances, connections, sc.sources_built(), recorded_refs(sc, infos),
                     t.start, t.step, n, k, sc.coupling.method, sc.coupling.order)
