"""The plan of one run: what the master steps, resolved and checked before it starts.

A :class:`RunPlan` holds everything a run needs that no live FMU is needed for:
the time grid as integer counts (``t_n = t0 + n h``, a row every
``record_every`` steps), each instance's model description and the values set
on it, the connections, the sources (checked on the whole grid, read a chunk at a
time), the recorded columns (default: every output) and the Gauss-Seidel order. The master and the
compiled loop trust it and keep only the checks that need an FMU (statuses,
NaN outputs, non-finite inputs).

Two ways lead to a plan:

* from a scenario (:mod:`sea_fmu.cosim.scenario`), whose checks ran once, with
  ``file:line`` locations, when it was loaded and resolved:
  :func:`make_plan` builds the plan without checking again;
* from arguments in code (:class:`~sea_fmu.cosim.master.Master` with instances
  and connections): :func:`plan_from_arguments` applies the same rules (the
  functions below, which the scenario checks call too) and raises the first
  problem as a :class:`SimulationError`.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sea_fmu.core.errors import ParameterError, SeaFmuError
from sea_fmu.core.params import check_variable_value
from sea_fmu.core.sources import Source
from sea_fmu.cosim.fmi import FmuReadError, ModelInfo, model_info
from sea_fmu.cosim.limits import LimitError, time_grid

__all__ = ["SimulationError", "InstanceConfig", "Connection", "PlannedInstance", "RunPlan",
           "make_plan", "plan_from_arguments", "derive_order", "sampled_instances",
           "unknown_variable", "variable_problem", "settable_problem", "recordable_problem",
           "order_problems", "COUPLINGS"]

#: The coupling schemes.
COUPLINGS = ("gauss-seidel", "jacobi")


class SimulationError(SeaFmuError, RuntimeError):
    """A co-simulation failed.

    Attributes
    ----------
    instance : str or None
        The instance that failed.
    variable : str or None
        The variable involved, where known.
    time : float or None
        Simulation time of the failure [s].
    """

    def __init__(self, message: str, instance: str | None = None,
                 variable: str | None = None, time: float | None = None):
        self.instance = instance
        self.variable = variable
        self.time = time
        where = []
        if instance is not None:
            where.append(f"instance {instance!r}")
        if variable is not None:
            where.append(f"variable {variable!r}")
        if time is not None:
            where.append(f"t = {time:.9g} s")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


@dataclass(frozen=True)
class InstanceConfig:
    """One FMU instance, as given in code.

    Parameters
    ----------
    name : str
        Unique instance name (also the FMI ``instanceName``).
    path : Path
        The ``.fmu`` file or an extracted FMU folder.
    parameters : mapping
        Variable name -> value of parameters and start values, set before
        ``enterInitializationMode``. Python ``float``/``int``/``bool``/``str``
        select fmi2SetReal/Integer/Boolean/String by the variable's type.
    """

    name: str
    path: Path
    parameters: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``dst = factor * src + offset``, with ``src``/``dst`` as ``(instance, variable)``."""

    src: tuple[str, str]
    dst: tuple[str, str]
    factor: float = 1.0
    offset: float = 0.0


# ----------------------------------------------------------------------------- rules
# Each rule is written once: the scenario checks put a file:line before its message,
# plan_from_arguments raises it.


def unknown_variable(info: ModelInfo, inst: str, var: str,
                     causalities: Iterable[str] | None = None) -> str:
    """The message for a variable ``info``'s FMU does not have (with close matches)."""
    names = [n for n, v in info.variables.items()
             if causalities is None or v.causality in causalities]
    close = difflib.get_close_matches(var, names, n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"{inst} ({info.path.name}) has no variable {var!r}{hint}"


def variable_problem(info: ModelInfo, ref: tuple[str, str],
                     causalities: Sequence[str] | None = None, real: bool = False
                     ) -> str | None:
    """Why ``ref`` cannot be used with these causalities (and type Real), or ``None``.

    Connections need a Real ``output`` (from) and a Real ``input`` (to); sources
    drive Real inputs.
    """
    inst, var = ref
    v = info.variables.get(var)
    if v is None:
        return unknown_variable(info, inst, var, causalities)
    if causalities and v.causality not in causalities:
        return (f"{inst}.{var} is a{'n' if v.causality[0] in 'aeiou' else ''} {v.causality}; "
                f"expected {' or '.join(causalities)}")
    if real and v.type != "Real":
        return f"{inst}.{var} is {v.type}; connections and sources carry Real values only"
    return None


def settable_problem(info: ModelInfo, inst: str, var: str, value: Any) -> str | None:
    """Why ``value`` cannot be set on ``inst.var`` before initialisation, or ``None``."""
    v = info.variables.get(var)
    if v is None:
        return unknown_variable(info, inst, var, ("parameter", "input"))
    if v.causality not in ("parameter", "input") or v.variability == "constant":
        return (f"{inst}.{var} is a {v.variability} {v.causality}; only parameters and inputs "
                f"(start values) can be set")
    try:  # the one check of a value against a variable's type and range
        check_variable_value(v, value, f"{inst}.{var}")
    except ParameterError as exc:
        return f"{inst}.{var} is {v.type}: {str(exc).partition(': ')[2]}"
    return None


def recordable_problem(info: ModelInfo, ref: tuple[str, str]) -> str | None:
    """Why ``ref`` cannot be recorded (unknown, or a String), or ``None``."""
    problem = variable_problem(info, ref)
    if problem is None and info.variables[ref[1]].type == "String":
        problem = (f"{ref[0]}.{ref[1]} is a String; only Real, Integer and Boolean variables "
                   f"can be recorded")
    return problem


def order_problems(order: Sequence[str], names: Sequence[str]) -> list[tuple[int | None, str]]:
    """``(position in order or None, message)`` of every problem of a Gauss-Seidel order."""
    out: list[tuple[int | None, str]] = []
    for i, n in enumerate(order):
        if n not in names:
            out.append((i, f"unknown instance {n!r}"))
    missing = [n for n in names if n not in order]
    dup = sorted({n for n in order if list(order).count(n) > 1})
    if missing:
        out.append((None, f"must list every instance; missing {', '.join(missing)}"))
    if dup:
        out.append((None, f"lists {', '.join(dup)} more than once"))
    return out


def derive_order(names: Sequence[str], connections: Sequence[Connection],
                 prefer: Sequence[str] = ()) -> list[str]:
    """Gauss-Seidel order: producers before consumers, cycles broken deliberately.

    Kahn's topological sort on the graph ``src instance -> dst instance``. When
    every remaining instance waits on another (a loop), the loop is broken at
    the first declared instance in ``prefer`` that feeds another remaining
    instance, else at the first declared one. The master prefers *sampled*
    instances (:func:`sampled_instances`): stepping a controller first lets it
    read the plant at ``t_n`` and hand the plant the command for ``[t_n, t_n+1]``.

    Examples
    --------
    >>> c = [Connection(("ctrl", "u"), ("plant", "u")), Connection(("plant", "y"), ("ctrl", "y")),
    ...      Connection(("plant", "y"), ("scope", "y"))]
    >>> derive_order(["scope", "ctrl", "plant"], c)
    ['ctrl', 'plant', 'scope']
    >>> derive_order(["scope", "plant", "ctrl"], c, prefer=["ctrl"])
    ['ctrl', 'plant', 'scope']
    """
    names = list(names)
    preds: dict[str, set[str]] = {n: set() for n in names}
    for c in connections:
        if c.src[0] != c.dst[0] and c.src[0] in preds and c.dst[0] in preds:
            preds[c.dst[0]].add(c.src[0])
    order: list[str] = []
    remaining = list(names)
    while remaining:
        ready = [n for n in remaining if not (preds[n] - set(order))]
        if ready:
            pick = ready[0]
        else:
            in_loop = [n for n in remaining if any(n in preds[m] for m in remaining)]
            pick = next((n for n in in_loop if n in prefer), in_loop[0])
        order.append(pick)
        remaining.remove(pick)
    return order


def sampled_instances(infos: Mapping[str, ModelInfo],
                      connections: Sequence[Connection]) -> list[str]:
    """Instances whose connected outputs are all discrete-time (sampled controllers)."""
    out = []
    for name, info in infos.items():
        used = {c.src[1] for c in connections if c.src[0] == name}
        var = info.variables
        if used and all(n in var and var[n].variability == "discrete" for n in used):
            out.append(name)
    return out


# ----------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class PlannedInstance:
    """One instance of a plan: its name, model and the values set before initialisation."""

    name: str
    info: ModelInfo
    parameters: Mapping[str, Any] = field(default_factory=dict)

    @property
    def path(self) -> Path:
        """The FMU file or folder."""
        return self.info.path


@dataclass(frozen=True)
class RunPlan:
    """A resolved run (build it with :func:`make_plan` or :func:`plan_from_arguments`).

    Attributes
    ----------
    instances : tuple of PlannedInstance
        In declaration order.
    connections : tuple of Connection
        At most one per input, Real output to Real input.
    sources : dict
        ``(instance, input) ->`` :class:`~sea_fmu.cosim.record.GridSignal`: the values
        on the grid ``t0 + n h``, ``n = 0..n_steps`` (checked finite), read a chunk at a
        time, added to a connection on the same input.
    columns : tuple of (str, str)
        Recorded variables, in record order.
    t0, h : float
        Start time and communication step [s].
    n_steps, record_every : int
        Steps of the run; steps between recorded rows.
    coupling : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    order : tuple of str
        Stepping order (every instance once).
    """

    instances: tuple[PlannedInstance, ...]
    connections: tuple[Connection, ...]
    sources: dict[tuple[str, str], Any]
    columns: tuple[tuple[str, str], ...]
    t0: float
    h: float
    n_steps: int
    record_every: int
    coupling: str
    order: tuple[str, ...]

    @property
    def stop(self) -> float:
        """``t0 + n_steps h`` [s]."""
        return self.t0 + self.n_steps * self.h

    @property
    def n_rows(self) -> int:
        """Recorded rows (the row at ``t0`` included)."""
        return self.n_steps // self.record_every + 1


def _sample(ref: tuple[str, str], src: Source, t0: float, h: float, n: int):
    """The source on the grid as a :class:`~sea_fmu.cosim.record.GridSignal`.

    Read a chunk at a time by the master and the compiled loop, so a run's memory does
    not grow with its length; checked finite here, on the whole grid, before any FMU
    starts.
    """
    from sea_fmu.cosim.record import GridSignal  # record imports this module lazily

    signal = GridSignal(ref, src, t0, h, n)
    signal.check()
    return signal


def make_plan(instances: Sequence[PlannedInstance], connections: Sequence[Connection],
              sources: Mapping[tuple[str, str], Source], record: Sequence[tuple[str, str]] | None,
              t0: float, h: float, n_steps: int, record_every: int,
              coupling: str = "gauss-seidel", order: Sequence[str] | None = None) -> RunPlan:
    """The plan of a run whose settings are already checked (no check but the sources').

    ``record`` ``None`` records every output of every instance; ``order`` ``None``
    derives the Gauss-Seidel order (:func:`derive_order`, preferring sampled
    instances).

    Raises
    ------
    SimulationError
        If a source is not finite somewhere on the grid (naming it and the time).
    """
    infos = {p.name: p.info for p in instances}
    names = list(infos)
    connections = tuple(connections)
    if order is None:
        order = derive_order(names, connections, sampled_instances(infos, connections))
    columns = ([(p.name, v) for p in instances for v in p.info.outputs()] if record is None
               else [tuple(r) for r in record])
    values = {tuple(ref): _sample(tuple(ref), src, float(t0), float(h), n_steps)
              for ref, src in sources.items()}
    return RunPlan(tuple(instances), connections, values, tuple(columns), float(t0), float(h),
                   int(n_steps), int(record_every), coupling, tuple(order))


def _check_arguments(instances: Sequence[InstanceConfig], connections: Sequence[Connection],
                     sources: Mapping, record, coupling: str, order) -> None:
    names = [c.name for c in instances]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise SimulationError(f"instance names must be unique; repeated: {', '.join(dup)}")
    for ref in [c.src for c in connections] + [c.dst for c in connections] \
            + list(sources) + list(record or []):
        if ref[0] not in names:
            raise SimulationError(f"unknown instance {ref[0]!r} in {ref[0]}.{ref[1]}")
    dsts = [c.dst for c in connections]
    if len(set(dsts)) != len(dsts):
        dup = sorted({f"{d[0]}.{d[1]}" for d in dsts if dsts.count(d) > 1})
        raise SimulationError(f"an input takes one connection; several drive {', '.join(dup)}")
    if coupling not in COUPLINGS:
        raise SimulationError(f"coupling must be 'gauss-seidel' or 'jacobi', got {coupling!r}")
    if order is not None and order_problems(order, names):
        raise SimulationError(f"order {list(order)} must list every instance once")


def _check_variables(infos: Mapping[str, ModelInfo], instances: Sequence[InstanceConfig],
                     connections: Sequence[Connection], sources: Mapping, record,
                     t0: float) -> None:
    def check(ref, problem):
        if problem is not None:
            raise SimulationError(problem, ref[0], ref[1], t0)

    for cfg in instances:
        for name, value in cfg.parameters.items():
            check((cfg.name, name), settable_problem(infos[cfg.name], cfg.name, name, value))
    for c in connections:
        check(c.src, variable_problem(infos[c.src[0]], c.src, ("output",), real=True))
        check(c.dst, variable_problem(infos[c.dst[0]], c.dst, ("input",), real=True))
    for ref in sources:
        check(ref, variable_problem(infos[ref[0]], ref, ("input",), real=True))
    for ref in record or []:
        check(ref, recordable_problem(infos[ref[0]], tuple(ref)))


def plan_from_arguments(instances: Sequence[InstanceConfig],
                        connections: Sequence[Connection] = (),
                        sources: Mapping[tuple[str, str], Source] | None = None,
                        record: Sequence[tuple[str, str]] | None = None,
                        start: float = 0.0, stop: float = 1.0, step: float = 1e-3,
                        output_interval: float | None = None, coupling: str = "gauss-seidel",
                        order: Sequence[str] | None = None) -> RunPlan:
    """The checked plan of a run given in code (the arguments of
    :class:`~sea_fmu.cosim.master.Master`).

    Raises
    ------
    SimulationError
        On the first inconsistency: a repeated instance name, an unknown instance,
        two connections on one input, a bad grid (:func:`~.limits.time_grid`), an
        unknown coupling or an order that does not list every instance once, an
        FMU that cannot be read, a variable that does not exist or has the wrong
        causality or type, or a source that is not finite.
    """
    sources = dict(sources or {})
    connections = list(connections)
    _check_arguments(instances, connections, sources, record, coupling, order)
    try:
        n, k = time_grid(start, stop, step, output_interval)
    except LimitError as exc:
        raise SimulationError(f"bad time grid: {exc}") from None
    infos: dict[str, ModelInfo] = {}
    for cfg in instances:
        try:
            infos[cfg.name] = model_info(cfg.path)
        except FmuReadError as exc:
            raise SimulationError(str(exc), cfg.name, None, float(start)) from None
    _check_variables(infos, instances, connections, sources, record, float(start))
    planned = [PlannedInstance(c.name, infos[c.name], dict(c.parameters)) for c in instances]
    return make_plan(planned, connections, sources,
                     None if record is None else [tuple(r) for r in record],
                     start, step, n, k, coupling, order)
