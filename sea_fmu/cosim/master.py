"""A fixed-step co-simulation master for FMI 2.0 co-simulation FMUs, on fmpy.

It steps a :class:`~sea_fmu.cosim.plan.RunPlan` (built from a checked scenario,
or from the arguments below by :func:`~sea_fmu.cosim.plan.plan_from_arguments`),
trusts it, and checks only what needs a live FMU; fmpy is reached through
:mod:`sea_fmu.cosim.fmi` only.

The master runs N instances of any FMI 2.0 CS FMUs (each archive is extracted
once per process, however many instances use it), connected output to input
with the SSP linear transformation ``u = factor * y + offset``, plus signal
sources on inputs. FMI 3.0 CS FMUs are stepped through
:class:`sea_fmu.cosim.fmi.Fmu3Slave` (``Float64``/``Int32`` as ``Real``/``Integer``);
FMI 2.0 and 3.0 Model Exchange FMUs are integrated over each communication step,
inputs held, by :class:`sea_fmu.cosim.me.MeSlave` with the instance's solver
(``cfg.solver`` of a :class:`sea_fmu.cosim.scenario.fmus.SolvedInstance`, a
:class:`~sea_fmu.cosim.me.MeSettings`; default CVODE, rtol 1e-10).

Life cycle per instance (FMI 2.0, section 4.2.4)::

    instantiate (logging on) -> set parameters and start values -> setupExperiment
    -> enterInitializationMode -> exitInitializationMode -> doStep ... -> terminate
    -> freeInstance

Parameters and start values (including the value of each source-driven input
at ``t0``) are set in the *instantiated* state, before
``enterInitializationMode``, the one phase where FMI 2.0 allows both.

Stepping
--------
Communication points are ``t_n = t0 + n h`` from an integer counter. One macro
step from ``t_n``:

* **Gauss-Seidel** (default): instances in ``order``; each sets its inputs
  from the *latest* outputs (so an instance later in the order sees the
  outputs its predecessors produced in this step), steps, and reads its
  outputs. The order is given, or derived from the connections by a
  topological sort (:func:`derive_order`) whose loops are broken at a sampled
  instance (all its connected outputs ``discrete``, like the controller's
  ``omega_d``), else at the first declared: the controller steps before the
  plant, reading the plant at ``t_n`` and handing it the command for
  ``[t_n, t_n+1]``.
* **Jacobi**: every instance sets its inputs from the outputs at ``t_n``, then
  all step. In a loop this adds one communication step of delay to every
  connection whose producer would have run first under Gauss-Seidel.

Inputs: an input takes at most one connection; sources on an input are
*added* to the connection's value (e.g. sensor noise summed into a feedback),
or drive it alone.

Recording
---------
Every ``record_every`` steps a row is stored in a buffer of
:data:`~sea_fmu.cosim.record.CHUNK_ROWS` rows, handed to a sink as a numpy
structured array (``time`` first, then ``"<instance>.<variable>"`` in the order
asked for) whenever it is full (:mod:`sea_fmu.cosim.record`; by default the
whole record in one array); the sources are read a chunk at a time likewise. Row
``t_n`` holds the outputs at ``t_n`` (after the step that ended there) and the
input values applied over ``[t_n, t_n + h)``. The last row's inputs are
evaluated from the outputs at the stop time (no step is taken past it).

Errors
------
Every FMI status is checked: ``fmi2Warning`` is logged and the run goes on;
``fmi2Discard``, ``fmi2Error`` and ``fmi2Fatal`` stop it with a
:class:`SimulationError` naming the instance, the variable where known, the
time, and the messages the FMU logged. An error the FMU *logs* while returning
OK (pythonfmu slaves report bad parameters that way) stops the run too. Every
Real output of every instance is read after every step, recorded or not, and a
NaN or infinity in any of them is a :class:`SimulationError` naming instance,
variable and time (so a quantised or saturated output cannot hide a NaN state
behind a finite recorded value); so is an input the master would set to a
non-finite value (a finite output times a large ``factor``). All instances
are terminated and freed on success, on error and on Ctrl-C (an instance
that returned ``fmi2Error`` is freed without ``fmi2Terminate``; one that
returned ``fmi2Fatal`` is not called again, as the standard requires).
Ctrl-C (SIGINT) and SIGTERM during a run are deferred to the end of the
current step (:mod:`sea_fmu.cosim.interrupt`), so they never surface as an FMU
error, however many arrive.

Speed
-----
All values the loop moves live in one contiguous array of doubles that the
FMUs' ``fmi2GetReal``/``fmi2SetReal`` read and write in place (value-reference
arrays and buffers are built once), and the step loop is generated as
straight-line Python for the wiring at hand (:attr:`Master.loop_source`):
about 7 us of master work per macro step on top of the FMUs' own time, see
``benchmarks/bench_master.py``.

Examples
--------
>>> from sea_fmu.fmu.build import fmu_path                     # doctest: +SKIP
>>> m = Master([InstanceConfig("ctrl", fmu_path("SeaController")),  # doctest: +SKIP
...             InstanceConfig("plant", fmu_path("SeaPlant"))],
...            [Connection(("ctrl", "omega_d"), ("plant", "omega_d")),
...             Connection(("plant", "tau_L_meas"), ("ctrl", "tau_meas"))],
...            sources={("ctrl", "tau_ref"): Step(0.01, start=0.01)},
...            record=[("plant", "tau_L")], start=0.0, stop=0.1, step=1e-3)
>>> data = m.run()                                            # doctest: +SKIP
>>> data.dtype.names                                          # doctest: +SKIP
('time', 'plant.tau_L')
"""

from __future__ import annotations

import array
import ctypes
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from sea_fmu.core.sources import Source
from sea_fmu.cosim import fmi, record
from sea_fmu.cosim.fmi import STATUS, status_label
from sea_fmu.cosim.interrupt import Interrupted, deferred
from sea_fmu.cosim.plan import (
    Connection,
    InstanceConfig,
    PlannedInstance,
    RunPlan,
    SimulationError,
    plan_from_arguments,
)

__all__ = ["Master", "SimulationError", "InstanceConfig", "Connection"]


# ----------------------------------------------------------------------------- master


class _Instance:
    """Runtime data of one instance (FMU object, FMI state)."""

    def __init__(self, cfg: PlannedInstance):
        self.cfg = cfg
        self.name = cfg.name
        self.fmu: Any = None
        self.md: Any = cfg.info.description
        self.vars: dict[str, Any] = cfg.info.variables
        self.instantiated = False
        self.initialized = False
        self.failed = False   # returned fmi2Error: only fmi2FreeInstance is allowed then
        self.fatal = False    # returned fmi2Fatal: no call at all is allowed then


class Master:
    """Fixed-step co-simulation of FMI 2.0 CS instances; see the module notes.

    Parameters
    ----------
    instances : sequence of InstanceConfig
        The instances, in declaration order (names unique).
    connections : sequence of Connection
        Output -> input connections (Real variables).
    sources : mapping
        ``(instance, input) -> Source``; added to a connection on the same input.
    record : sequence of (instance, variable), optional
        Variables to record (outputs, inputs, parameters or locals; Real,
        Integer or Boolean). Default: every output of every instance.
    start, stop, step : float
        Start and stop time and communication step [s]; ``stop - start`` must be
        a whole number of steps.
    output_interval : float, optional
        Time between recorded rows [s], a whole multiple of ``step`` (default
        ``step``).
    coupling : {"gauss-seidel", "jacobi"}
        Coupling scheme.
    order : sequence of str, optional
        Gauss-Seidel order (default :func:`derive_order`).

    Raises
    ------
    SimulationError
        On inconsistent settings (unknown instance, duplicate name, bad grid).
    """

    def __init__(self, instances: Sequence[InstanceConfig] | RunPlan,
                 connections: Sequence[Connection] = (),
                 sources: Mapping[tuple[str, str], Source] | None = None,
                 record: Sequence[tuple[str, str]] | None = None,
                 start: float = 0.0, stop: float = 1.0, step: float = 1e-3,
                 output_interval: float | None = None, coupling: str = "gauss-seidel",
                 order: Sequence[str] | None = None):
        if isinstance(instances, RunPlan):
            plan = instances
        else:
            plan = plan_from_arguments(instances, connections, sources, record, start, stop,
                                       step, output_interval, coupling, order)
        #: The plan this master runs (:class:`~sea_fmu.cosim.plan.RunPlan`).
        self.plan = plan
        self.instances = [_Instance(p) for p in plan.instances]
        self._by_name = {i.name: i for i in self.instances}
        self.connections = list(plan.connections)
        #: ``(instance, input) -> values`` on the grid (the plan's).
        self.sources = plan.sources
        self.t0, self.h, self.n_steps, self.record_every = (plan.t0, plan.h, plan.n_steps,
                                                           plan.record_every)
        self.coupling = plan.coupling
        self.order = list(plan.order)
        self.record = list(plan.columns)
        #: Messages logged by the FMUs: (instance, status, category, message).
        self.log: list[tuple[str, str, str, str]] = []
        self._errors: list[tuple[str, str]] = []
        self._interrupted = [0]   # the signal received (sea_fmu.cosim.interrupt), polled
        #: Source of the step loop compiled for the last run (for inspection).
        self.loop_source = ""

    # -- logging ------------------------------------------------------------------
    def _on_log(self, inst: str, status: int, category: str, message: str) -> None:
        label = status_label(status)
        self.log.append((inst, label, category, message))
        if status >= 3:
            self._errors.append((inst, message))

    def _logged(self, inst: str) -> str:
        msgs = [m for (i, lab, _, m) in self.log if i == inst and lab != "OK"]
        return ("; FMU log: " + " | ".join(msgs[-5:])) if msgs else ""

    def _raise_logged_errors(self, t: float) -> None:
        if self._errors:
            inst, msg = self._errors[0]
            inst = inst if inst in self._by_name else None
            var = self._variable_from_log(inst) if inst is not None else None
            raise SimulationError(f"the FMU reported an error: {msg}", inst, var, t)

    def _fail(self, inst: _Instance, what: str, status: int, t: float,
              variable: str | None = None) -> None:
        label = status_label(status) if 0 <= status < len(STATUS) else f"status {status}"
        if status == 1:
            return
        if status == 4:
            inst.fatal = True
        elif status == 3:
            inst.failed = True
        if variable is None:
            variable = self._variable_from_log(inst.name)
        raise SimulationError(f"{what} returned fmi2{label}{self._logged(inst.name)}",
                              inst.name, variable, t)

    def _variable_from_log(self, inst: str) -> str | None:
        known = self._by_name[inst].vars
        for (i, lab, _, m) in reversed(self.log):
            if i == inst and lab != "OK":
                for word in m.replace(":", " ").replace(",", " ").replace("'", " ").split():
                    if word in known:
                        return word
        return None

    # -- set-up ---------------------------------------------------------------------
    def _var(self, inst: _Instance, name: str):
        v = inst.vars.get(name)
        if v is None:
            raise SimulationError(f"no such variable in {inst.cfg.path.name}", inst.name, name,
                                  self.t0)
        return v

    def _instantiate(self, inst: _Instance) -> None:
        try:
            inst.fmu = fmi.instantiate(inst.cfg.info, inst.name,
                                       getattr(inst.cfg, "solver", None))
        except fmi.FmuReadError as exc:
            raise SimulationError(str(exc), inst.name, None, self.t0) from None
        except Exception as exc:
            raise SimulationError(f"fmi2Instantiate failed: {exc}{self._logged(inst.name)}",
                                  inst.name, None, self.t0) from None
        inst.instantiated = True
        if fmi.is_model_exchange(inst.cfg.info):
            # a MeSlave's integration errors (solver, runaway events) reach the log
            # as the FMU's own logged errors do
            inst.fmu.error_sink = lambda n, m: self._on_log(n, 3, "logStatusError", m)

    def _set_value(self, inst: _Instance, name: str, value: Any) -> None:
        FMICallException = fmi.call_exception()
        v = self._var(inst, name)
        vr = [v.valueReference]
        try:
            if v.type == "Real":
                inst.fmu.setReal(vr, [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                inst.fmu.setInteger(vr, [int(value)])
            elif v.type == "Boolean":
                inst.fmu.setBoolean(vr, [bool(value)])
            elif v.type == "String":
                inst.fmu.setString(vr, [str(value)])
            else:
                raise SimulationError(f"cannot set a {v.type} variable", inst.name, name,
                                      self.t0)
        except FMICallException as exc:
            self._fail(inst, f"setting it to {value!r}: {exc.function}", exc.status,
                       self.t0, name)
        except (TypeError, ValueError) as exc:
            raise SimulationError(f"cannot set it to {value!r}: {exc}", inst.name, name,
                                  self.t0) from None

    def _call(self, inst: _Instance, what: str, func: Callable, t: float, *args) -> None:
        FMICallException = fmi.call_exception()
        try:
            func(*args)
        except FMICallException as exc:
            self._fail(inst, what, exc.status, t)

    def run(self, progress: Callable[[int], None] | None = None,
            progress_every: int = 0, sink: Any = None) -> Any:
        """Run from start to stop and return the recorded structured array.

        Parameters
        ----------
        progress : callable, optional
            Called with the number of steps done since the previous call.
        progress_every : int
            Steps between progress calls (default: about 1 % of the run).
        sink : optional
            Receives the record in chunks of :data:`~sea_fmu.cosim.record.CHUNK_ROWS`
            rows (:mod:`sea_fmu.cosim.record`); default an
            :class:`~sea_fmu.cosim.record.ArraySink` of the whole record.

        Returns
        -------
        numpy.ndarray
            Structured array, field ``time`` first, then ``"inst.var"``
            (with a ``sink``: its ``result()``).

        Raises
        ------
        SimulationError
            If an FMU fails or produces NaN/inf; see the module notes.
        sea_fmu.cosim.interrupt.Interrupted
            A ``KeyboardInterrupt``, on SIGINT (Ctrl-C) or SIGTERM, raised at the end
            of the step during which the signal arrived, after terminating and
            freeing every instance.
        """
        self.log.clear()
        self._errors.clear()
        with fmi.log_route(self._by_name, self._on_log), deferred() as deferral:
            self._interrupted = deferral.flag
            try:
                return self._run(progress, progress_every, sink)
            finally:
                self._shutdown()

    def _shutdown(self) -> None:
        """Terminate (if initialised) and free every instance; never raises.

        An instance that returned ``fmi2Fatal`` is not called again.
        """
        for inst in self.instances:
            if inst.fmu is None or not inst.instantiated or inst.fatal:
                continue
            if inst.initialized and not inst.failed:
                try:
                    inst.fmu.terminate()
                except Exception:
                    pass
            try:
                inst.fmu.freeInstance()
            except Exception:
                pass
            inst.fmu = None
            inst.instantiated = inst.initialized = False

    # -- the run ------------------------------------------------------------------
    def _run(self, progress, progress_every, sink) -> Any:
        t0, h, N, k = self.t0, self.h, self.n_steps, self.record_every
        t_stop = t0 + N * h
        for inst in self.instances:
            self._instantiate(inst)
        self._raise_logged_errors(t0)

        # sources: read SOURCE_CHUNK steps at a time into fixed buffers (the plan's
        # sampled arrays or lazy GridSignals); 8 bytes a step, and indexing gives a float
        src_values = dict(self.sources)

        # parameters and start values, before enterInitializationMode
        for inst in self.instances:
            for name, value in inst.cfg.parameters.items():
                self._set_value(inst, name, value)
        driven_by_conn = {c.dst for c in self.connections}
        for ref, vals in src_values.items():
            if ref not in driven_by_conn:
                self._set_value(self._by_name[ref[0]], ref[1], record.first_value(vals))
        self._raise_logged_errors(t0)
        for inst in self.instances:
            fmu = inst.fmu
            self._call(inst, "fmi2SetupExperiment", fmu.setupExperiment, t0, None, t0, t_stop)
            self._call(inst, "fmi2EnterInitializationMode", fmu.enterInitializationMode, t0)
            inst.initialized = True
        for inst in self.instances:
            self._call(inst, "fmi2ExitInitializationMode", inst.fmu.exitInitializationMode, t0)
        self._raise_logged_errors(t0)

        lay = _Layout(self, src_values)
        n_rows = N // k + 1
        dtype = record.record_dtype(lay.columns)
        if sink is None:
            sink = record.ArraySink(dtype, n_rows)
        chunk_rows = min(record.CHUNK_ROWS, n_rows)
        data = np.zeros((chunk_rows, lay.width))
        writer = _ChunkWriter(self, lay, data, dtype, sink)
        for p in lay.plans:  # initial outputs at t0
            self._get_outputs(p, t0)
        if progress_every <= 0:
            progress_every = max(1, N // 100)
        feed = _SourceFeed(src_values, N)
        loop = self._compile(lay, data, feed, writer)
        filled = loop(progress, int(progress_every))
        # final row: outputs at stop; inputs evaluated from them (no step is taken)
        if N % k == 0:
            self._fetch_extras(lay.plans, t_stop)
            last = feed.last()
            for p in lay.plans:
                p.eval_inputs(lay.plans_by_name, last)
                self._check_inputs(p, t_stop)
            if filled == chunk_rows:
                writer.flush(filled)
                filled = 0
            data[filled, :] = np.frombuffer(lay.state, dtype=np.float64)
            filled += 1
        writer.flush(filled)
        for inst in self.instances:
            self._call(inst, "fmi2Terminate", inst.fmu.terminate, t_stop)
            inst.initialized = False
        return sink.result()

    def _get_outputs(self, p: _Plan, t: float) -> None:
        if p.n_out:
            s = p.get_real(p.comp, p.out_vr, p.n_out, p.out_buf)
            if s:
                self._fail(p.inst, "fmi2GetReal", s, t)
            self._check_finite(p, p.out_buf, p.out_names, t)

    def _fetch_extras(self, plans: Sequence[_Plan], t: float) -> None:
        """Recorded values not fetched every step, read at a recording step."""
        state = None
        for p in plans:
            if p.n_extra_real:
                s = p.get_real(p.comp, p.extra_real_vr, p.n_extra_real, p.extra_real_buf)
                if s:
                    self._fail(p.inst, "fmi2GetReal", s, t)
                self._check_finite(p, p.extra_real_buf, p.extra_real_names, t)
            if p.extra_int_slots:
                s = p.get_int(p.comp, p.extra_int_vr, len(p.extra_int_slots), p.extra_int_buf)
                if s:
                    self._fail(p.inst, "fmi2GetInteger", s, t)
                state = p.layout.state
                for j, slot in enumerate(p.extra_int_slots):
                    state[slot] = float(p.extra_int_buf[j])
            if p.extra_bool_slots:
                s = p.get_bool(p.comp, p.extra_bool_vr, len(p.extra_bool_slots),
                               p.extra_bool_buf)
                if s:
                    self._fail(p.inst, "fmi2GetBoolean", s, t)
                state = p.layout.state
                for j, slot in enumerate(p.extra_bool_slots):
                    state[slot] = 1.0 if p.extra_bool_buf[j] else 0.0

    def _check_finite(self, p: _Plan, buf, names, t: float) -> None:
        for j, name in enumerate(names):
            v = buf[j]
            if not math.isfinite(v):
                raise SimulationError(f"output is {v!r}", p.name, name, t)

    def _check_inputs(self, p: _Plan, t: float) -> None:
        """Raise naming the first non-finite input of ``p`` (an overflowing connection)."""
        for j, name in enumerate(p.in_names):
            v = p.in_buf[j]
            if not math.isfinite(v):
                ref = (p.name, name)
                c = p.layout.by_dst.get(ref)
                if c is None:
                    why = "its source"
                else:
                    why = (f"{c.factor!r} * {c.src[0]}.{c.src[1]} + {c.offset!r}"
                           + (" plus its source" if ref in self.sources else ""))
                raise SimulationError(f"input computed as {v!r} (from {why}); not set",
                                      p.name, name, t)

    # -- the compiled step loop ---------------------------------------------------
    def _compile(self, lay: _Layout, data: np.ndarray, feed: _SourceFeed,
                 writer: _ChunkWriter) -> Callable:
        """Generate the step loop for this wiring (straight-line code per step).

        The loop is the hot path: 1 kHz control means 10,000 macro steps per
        simulated 10 s, each a handful of FMI calls. Generating it as Python
        source with every buffer, value reference and connection unrolled
        removes the per-step interpretation of the wiring (tuple unpacking,
        loops over connection lists, attribute lookups). The source is kept in
        :attr:`loop_source`.
        """
        N, k = self.n_steps, self.record_every
        ns: dict[str, Any] = {
            "t0": self.t0, "h": self.h, "N": N, "K": k,
            "memmove": ctypes.memmove, "errors": self._errors, "flag": self._interrupted,
            "Interrupted": Interrupted,
            "raise_logged": self._raise_logged_errors,
            "fetch": lambda t: self._fetch_extras(lay.extra_plans, t),
            "fail": lambda p, what, s, t: self._fail(p.inst, what, s, t),
            "fail_do": lambda p, s, t: self._fail(
                p.inst, f"fmi2DoStep(t = {t:.9g} s, h = {self.h:g} s)", s, t),
            "check": lambda p, t: self._check_finite(p, p.out_buf, p.out_names, t),
            "check_in": self._check_inputs,
            "data_addr": data.ctypes.data, "state_addr": ctypes.addressof(lay.state),
            "OUT_BYTES": 8 * lay.out_width, "IN_BYTES": 8 * (lay.width - lay.out_width),
            "STRIDE": 8 * lay.width, "_data": data, "_state": lay.state,
            "CHUNK_ROWS": data.shape[0], "flush": writer.flush, "refill": feed.refill,
            "SOURCE_CHUNK": record.SOURCE_CHUNK,
        }
        src_names: dict[tuple[str, str], str] = {}
        for m, ref in enumerate(feed.refs):
            src_names[ref] = f"S{m}"
            ns[f"S{m}"] = feed.buffers[m]
        q_of = {p.name: q for q, p in enumerate(lay.plans)}
        for q, p in enumerate(lay.plans):
            ns.update({f"P{q}": p, f"c{q}": p.comp, f"set{q}": p.set_real, f"do{q}": p.do_step,
                       f"get{q}": p.get_real, f"iv{q}": p.in_vr, f"ib{q}": p.in_buf,
                       f"ov{q}": p.out_vr, f"ob{q}": p.out_buf})

        def set_inputs(q: int, p: _Plan, ind: str) -> list[str]:
            return _set_inputs_code(q, p, ind, lay, q_of, src_names)

        step_and_get = _step_code

        ind = " " * 12
        L = ["def _loop(progress, every):",
             "    n_next = every - 1",
             "    last = 0",
             "    rc = 0",
             "    row = data_addr",
             "    filled = 0",
             "    for a in range(0, N, SOURCE_CHUNK):",
             "        refill(a)",
             "        for j in range(min(SOURCE_CHUNK, N - a)):",
             "            n = a + j",
             "            t = t0 + n * h"]
        if k == 1:
            L += ["            rec = True"]
        else:
            L += ["            rec = rc == 0",
                  "            if rec:",
                  "                rc = K",
                  "            rc -= 1"]
        L += ["            if rec:"]
        if lay.extra_plans:
            L += ["                fetch(t)"]
        L += ["                memmove(row, state_addr, OUT_BYTES)"]
        order = [(q_of[name], self._by_name[name]) for name in self.order]
        if self.coupling == "jacobi":
            for q, _ in order:
                L += set_inputs(q, lay.plans[q], ind)
            for q, _ in order:
                L += step_and_get(q, lay.plans[q], ind)
        else:
            for q, _ in order:
                L += set_inputs(q, lay.plans[q], ind)
                L += step_and_get(q, lay.plans[q], ind)
        L += ["            if rec:",
              "                memmove(row + OUT_BYTES, state_addr + OUT_BYTES, IN_BYTES)",
              "                filled += 1",
              "                if filled == CHUNK_ROWS:",
              "                    flush(filled)",
              "                    filled = 0",
              "                    row = data_addr",
              "                else:",
              "                    row += STRIDE",
              "            if errors:",
              "                raise_logged(t)",
              "            if flag[0]:",
              "                raise Interrupted(flag[0])",
              "            if n >= n_next:",
              "                if progress is not None:",
              "                    progress(n + 1 - last)",
              "                last = n + 1",
              "                n_next += every",
              "    if progress is not None and N > last:",
              "        progress(N - last)",
              "    return filled"]
        self.loop_source = "\n".join(L) + "\n"
        exec(compile(self.loop_source, "<sea_fmu.cosim.master step loop>", "exec"), ns)
        return ns["_loop"]


def _set_inputs_code(q: int, p: _Plan, ind: str, lay: _Layout, q_of: dict[str, int],
                     src_names: dict[tuple[str, str], str]) -> list[str]:
    """The loop's lines that compute and set the inputs of plan ``q``."""
    out = []
    for j, name in enumerate(p.in_names):
        ref = (p.name, name)
        conn = lay.by_dst.get(ref)
        terms = []
        if conn is not None:
            src_q = q_of[conn.src[0]]
            i = lay.plans[src_q].out_names.index(conn.src[1])
            expr = f"ob{src_q}[{i}]"
            if conn.factor != 1.0:
                expr += f" * {float(conn.factor)!r}"
            if conn.offset != 0.0:
                expr += f" + {float(conn.offset)!r}"
            terms.append(expr)
        if ref in src_names:
            terms.append(f"{src_names[ref]}[j]")
        out.append(f"{ind}ib{q}[{j}] = {' + '.join(terms)}")
    if p.n_in:
        total = " + ".join(f"ib{q}[{j}]" for j in range(p.n_in))
        out += [f"{ind}x = {total}",
                f"{ind}if x - x != 0.0:",
                f"{ind}    check_in(P{q}, t)",
                f"{ind}s = set{q}(c{q}, iv{q}, {p.n_in}, ib{q})",
                f"{ind}if s:",
                f"{ind}    fail(P{q}, 'fmi2SetReal', s, t)"]
    return out

def _step_code(q: int, p: _Plan, ind: str) -> list[str]:
    """The loop's lines that step plan ``q`` and read and check its outputs."""
    out = [f"{ind}s = do{q}(c{q}, t, h, 1)",
           f"{ind}if s:",
           f"{ind}    fail_do(P{q}, s, t)"]
    if p.n_out:
        total = " + ".join(f"ob{q}[{i}]" for i in range(p.n_out))
        out += [f"{ind}s = get{q}(c{q}, ov{q}, {p.n_out}, ob{q})",
                f"{ind}if s:",
                f"{ind}    fail(P{q}, 'fmi2GetReal', s, t0 + (n + 1) * h)",
                f"{ind}x = {total}",
                f"{ind}if x - x != 0.0:",
                f"{ind}    check(P{q}, t0 + (n + 1) * h)"]
    return out


class _SourceFeed:
    """The sources' values for the loop, :data:`~sea_fmu.cosim.record.SOURCE_CHUNK` steps
    at a time, in one ``array.array`` per source (indexing gives a float)."""

    def __init__(self, src_values: Mapping, n_steps: int):
        self.refs = list(src_values)
        self.values = [src_values[r] for r in self.refs]
        self.n_steps = n_steps
        self.buffers = [array.array("d", bytes(8 * record.SOURCE_CHUNK)) for _ in self.refs]

    def refill(self, first: int) -> None:
        """Steps ``first .. first + SOURCE_CHUNK - 1`` (or to the end) into the buffers."""
        stop = min(first + record.SOURCE_CHUNK, self.n_steps)
        for vals, buf in zip(self.values, self.buffers, strict=True):
            part = np.ascontiguousarray(record.source_chunk(vals, first, stop), dtype=np.float64)
            ctypes.memmove(buf.buffer_info()[0], part.ctypes.data, 8 * (stop - first))

    def last(self) -> dict:
        """``ref -> value`` at the stop time (step ``n_steps``; read after every chunk)."""
        n = self.n_steps
        return {ref: float(record.source_chunk(vals, n, n + 1)[0])
                for ref, vals in zip(self.refs, self.values, strict=True)}


class _ChunkWriter:
    """Converts the loop's buffer rows (the whole state) to the record's rows for the sink."""

    def __init__(self, master: Master, lay: _Layout, data: np.ndarray, dtype: np.dtype, sink):
        self.t0, self.h, self.k = master.t0, master.h, master.record_every
        self.data = data
        self.sink = sink
        self.block = np.empty(data.shape[0], dtype=dtype)
        self.fields = [(f"{i}.{v}", lay.index[(i, v)]) for i, v in lay.columns]
        self.rows = 0

    def flush(self, filled: int) -> None:
        """Hand the first ``filled`` rows of the buffer to the sink."""
        if filled <= 0:
            return
        block = self.block[:filled]
        block["time"] = record.row_times(self.t0, self.h, self.k, self.rows, self.rows + filled)
        for name, col in self.fields:
            block[name] = self.data[:filled, col]
        self.rows += filled
        self.sink.write(block)


class _Plan:
    """Buffers, value references and wiring of one instance for the step loop."""

    def __init__(self, inst: _Instance, layout: _Layout):
        self.inst = inst
        self.name = inst.name
        self.layout = layout
        raw = fmi.raw_functions(inst.fmu)
        self.comp = raw.component
        self.set_real = raw.set_real
        self.get_real = raw.get_real
        self.get_int = raw.get_int
        self.get_bool = raw.get_bool
        self.do_step = raw.do_step

    def vrs(self, names: Sequence[str]):
        return fmi.value_references(self.inst.cfg.info, list(names))

    def eval_inputs(self, plans: dict[str, _Plan], src_now: dict) -> None:
        """Inputs from the current outputs and the sources' values ``src_now`` (no setReal)."""
        by_dst = self.layout.by_dst
        for j, name in enumerate(self.in_names):
            ref = (self.name, name)
            c = by_dst.get(ref)
            value = 0.0
            if c is not None:
                src = plans[c.src[0]]
                value = src.out_buf[src.out_names.index(c.src[1])] * c.factor + c.offset
            if ref in src_now:
                value = value + src_now[ref] if c is not None else src_now[ref]
            self.in_buf[j] = value


class _Layout:
    """All values the loop moves, in one contiguous ``state`` array of doubles.

    ``state = [every-step outputs of each instance | recorded extras | driven
    inputs of each instance]``. The FMUs' getReal writes straight into views of
    it and setReal reads from views of it, so recording a row is two memmoves
    (outputs before the step, inputs after they are set).
    """

    def __init__(self, master: Master, src_values):
        # the plan is checked: connections run from Real outputs to Real inputs, the
        # recorded columns exist and are not Strings
        self.by_dst = {c.dst: c for c in master.connections}
        insts = master.instances
        conn_out: dict[str, list[str]] = {i.name: [] for i in insts}
        for c in master.connections:
            if c.src[1] not in conn_out[c.src[0]]:
                conn_out[c.src[0]].append(c.src[1])
        columns = list(master.record)
        rec_by: dict[str, list[str]] = {i.name: [] for i in insts}
        for inst_name, var in columns:
            rec_by[inst_name].append(var)
        driven: dict[str, list[str]] = {i.name: [] for i in insts}
        for ref in list(self.by_dst) + list(src_values):
            if ref[1] not in driven[ref[0]]:
                driven[ref[0]].append(ref[1])

        every: dict[str, list[str]] = {}
        extras: dict[str, list[str]] = {}
        for inst in insts:
            names = list(conn_out[inst.name])
            # every Real output is read after every step, recorded or not, so that a NaN
            # or infinity in any of them stops the run (one fmi2GetReal per instance)
            for v in inst.md.modelVariables:
                if v.causality == "output" and v.type == "Real" and v.name not in names:
                    names.append(v.name)
            every[inst.name] = names
            ex = [n for n in rec_by[inst.name] if n not in names and n not in driven[inst.name]]
            # Real extras first (one view for fmi2GetReal), then Integer and Boolean slots
            rank = {"Real": 0, "Integer": 1, "Enumeration": 1, "Boolean": 2}
            extras[inst.name] = sorted(ex, key=lambda n, i=inst: rank[i.vars[n].type])
        # offsets in the state array
        self.index: dict[tuple[str, str], int] = {}
        pos = self._place(insts, every, 0)
        pos = self._place(insts, extras, pos)
        self.out_width = pos
        pos = self._place(insts, driven, pos)
        self.width = max(pos, 1)
        self.state = fmi.real_array(self.width)
        self.real_type = type(self.state)._type_

        self.plans_by_name: dict[str, _Plan] = {}
        for inst in insts:
            self.plans_by_name[inst.name] = self._plan(inst, every[inst.name],
                                                       driven[inst.name], extras[inst.name])
        self.plans = [self.plans_by_name[i.name] for i in insts]
        self.extra_plans = [p for p in self.plans if p.n_extra]
        self.columns = columns

    def _place(self, insts, names: dict[str, list[str]], pos: int) -> int:
        """Give each instance's ``names`` the next slots of ``state`` from ``pos``."""
        for inst in insts:
            for n in names[inst.name]:
                self.index[(inst.name, n)] = pos
                pos += 1
        return pos

    def _plan(self, inst: _Instance, outs: list[str], ins: list[str], ex: list[str]) -> _Plan:
        """The plan of one instance: views of ``state`` for its outputs, extras and inputs."""
        def view(names, inst_name):
            if not names:
                return fmi.real_array(1)
            first = self.index[(inst_name, names[0])]
            return (self.real_type * len(names)).from_buffer(self.state, 8 * first)

        p = _Plan(inst, self)
        p.out_names = outs
        p.n_out = len(p.out_names)
        p.out_vr = p.vrs(p.out_names)
        p.out_buf = view(p.out_names, inst.name)
        p.in_names = ins
        p.n_in = len(p.in_names)
        p.in_vr = p.vrs(p.in_names)
        p.in_buf = view(p.in_names, inst.name)
        for j, name in enumerate(p.in_names):  # start values until the first step
            start = fmi.start_value(inst.vars[name])
            p.in_buf[j] = start if start is not None else 0.0
        real = [n for n in ex if inst.vars[n].type == "Real"]
        ints = [n for n in ex if inst.vars[n].type in ("Integer", "Enumeration")]
        bools = [n for n in ex if inst.vars[n].type == "Boolean"]
        p.extra_real_names = real
        p.n_extra_real = len(real)
        p.extra_real_vr = p.vrs(real)
        p.extra_real_buf = view(real, inst.name)
        p.extra_int_vr = p.vrs(ints)
        p.extra_int_buf = fmi.int_array(len(ints))
        p.extra_int_slots = [self.index[(inst.name, n)] for n in ints]
        p.extra_bool_vr = p.vrs(bools)
        p.extra_bool_buf = fmi.bool_array(len(bools))
        p.extra_bool_slots = [self.index[(inst.name, n)] for n in bools]
        p.n_extra = len(ex)
        return p
