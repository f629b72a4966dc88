"""Closed-loop steps/s of the compiled loop against ecos, libcosim and the Python master.

The workload is paper Fig. 9's loop as ``sea-fmu run --native`` runs it: the
``two_dof`` variant of ``scenarios/load_fixed_sine.yaml`` (SeaController 2-DOF,
SeaPlant load fixed with its seeded sensor noise, h = 1 ms, three connections,
the scenario's seven recorded columns), on the **native** FMUs of
``sea-fmu build --native``, the same files for every engine. Every figure is
macro steps per second of the stepping, best of ``--repeat`` runs; set-up
(instantiation, initialisation, plan) is left out: a 1-step run is timed and
subtracted where an engine has no separate stepping call. Rows:

* ``compiled loop`` (:mod:`sea_fmu.cosim.compiled`): Gauss-Seidel with the sine
  reference (the scenario), then with a constant reference (the work the two
  other engines do in their own loop), then Jacobi;
* ``ecos`` (pip ``ecospy``, its C++ engine stepping ``n`` steps in one call; the
  reference is a constant, ecos has no sine source): ``libtbb.so.12`` (pip ``tbb``)
  is loaded with ``RTLD_GLOBAL`` before ``import ecospy``, which needs it;
* ``libcosim`` (``libcosimpy`` ``simulate_until``, its own Jacobi loop, constant
  reference);
* ``Python master`` (:class:`sea_fmu.cosim.master.Master`, Gauss-Seidel, the
  scenario as is).

Goals: the compiled loop at least 1,000,000 steps/s and at least 2x
ecos, in the same run; both verdicts use the scenario's row (sine reference, more
work than ecos's constant one), and the ratio on the same work is printed too. The
machine's other load shows in the numbers: compare the rows of one run. Install the
engines with ``pip install -e '.[bench]'`` (ecospy, tbb; libcosimpy comes with
``.[test]``).

Run: ``python benchmarks/bench_compiled.py [--seconds 1000] [--repeat 5]``. Not a test.
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import math
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

from sea_fmu.core.sources import Constant
from sea_fmu.cosim import compiled
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.runner import build_master
from sea_fmu.cosim.scenario.checks import validate_against_fmus
from sea_fmu.cosim.scenario.fmus import set_values
from sea_fmu.cosim.scenario.load import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "load_fixed_sine.yaml"
VARIANT = "two_dof"
H = 1e-3


# ----------------------------------------------------------------------------- the loop


class Fig9:
    """The scenario's two_dof run on native FMUs, for any number of steps."""

    def __init__(self):
        self.sc = load_scenario(SCENARIO).with_native()
        self.infos = validate_against_fmus(self.sc)
        (self.variant,) = [v for v in self.sc.expand_variants() if v.name == VARIANT]
        if self.sc.time.step != H:
            raise SystemExit(f"{SCENARIO} has step {self.sc.time.step}, this benchmark {H}")
        self.paths = {n: self.infos[n].path for n in self.sc.instances}
        self.models = {n: spec.fmu for n, spec in self.sc.instances.items()}
        self.reference = self.sc.sources["controller.tau_ref"].amplitude

    def master(self, n: int, coupling: str | None = None, constant: bool = False) -> Master:
        sc = self.sc.with_stop(n * H)
        m = build_master(sc, self.infos, self.variant)
        if coupling is None and not constant:
            return m
        # the scenario's Source objects (m.sources holds them sampled on m's own grid)
        sources = {("controller", "tau_ref"): Constant(self.reference)} if constant \
            else sc.sources_built()
        return Master([i.cfg for i in m.instances], m.connections, sources, m.record, 0.0,
                      n * H, H, None, coupling or m.coupling,
                      m.order if (coupling or m.coupling) == "gauss-seidel" else None)

    def parameters(self, instance: str) -> dict[str, object]:
        """Parameters of ``instance`` in this variant, typed by the FMU's variables."""
        out = {}
        variables = self.infos[instance].variables
        for name, value in set_values(self.sc, self.variant, instance).items():
            kind = variables[name].type
            out[name] = (float(value) if kind == "Real" else bool(value) if kind == "Boolean"
                         else int(value))
        out_ref = {"controller": {"tau_ref": float(self.reference)}}.get(instance, {})
        return {**out, **out_ref}


def setup_subtracted(run: Callable[[int], None]) -> Callable[[int], float]:
    """Seconds of ``run(n)`` minus those of ``run(1)``: the stepping alone."""
    def timed(n: int) -> float:
        t = time.perf_counter()
        run(1)
        setup = time.perf_counter() - t
        t = time.perf_counter()
        run(n)
        return max(time.perf_counter() - t - setup, 1e-9)
    return timed


# ----------------------------------------------------------------------------- engines


def compiled_rate(fig: Fig9, coupling: str | None = None, constant: bool = False):
    plans = {}

    def run(n: int) -> None:
        if n not in plans:  # the plan is built once, as a sweep would reuse its inputs
            plans[n] = compiled.compiled_plan(fig.master(n, coupling, constant))
        t, _ = compiled.run_compiled(plans[n])
        if not math.isclose(t[-1], n * H):
            raise RuntimeError(f"the compiled loop stopped at {t[-1]} s")

    return setup_subtracted(run)


def master_rate(fig: Fig9):
    def run(n: int) -> None:
        fig.master(n).run()
    return setup_subtracted(run)


def load_ecospy():
    """``import ecospy`` after loading libtbb.so.12 (pip ``tbb``) with RTLD_GLOBAL."""
    candidates = [Path(sys.prefix, "lib", "libtbb.so.12"), Path(sys.base_prefix, "lib",
                                                                  "libtbb.so.12")]
    found = [p for p in candidates if p.is_file()]
    name = str(found[0]) if found else ctypes.util.find_library("tbb")
    if name is None:
        raise RuntimeError("libtbb.so.12 not found: pip install tbb")
    ctypes.CDLL(name, mode=ctypes.RTLD_GLOBAL)
    import ecospy

    return ecospy


def ecos_rate(fig: Fig9):
    ecospy = load_ecospy()

    def timed(n: int) -> float:
        s = ecospy.EcosSimulationStructure()
        for inst, path in fig.paths.items():
            s.add_model(inst, str(path))
        for c in fig.sc.connections:
            if c.factor != 1.0 or c.offset != 0.0:
                raise RuntimeError("this benchmark maps plain connections only")
            s.make_real_connection(c.from_.replace(".", "::"), c.to.replace(".", "::"))
        params = {f"{inst}::{k}": v for inst in fig.paths for k, v in fig.parameters(inst).items()}
        s.add_parameter_set("fig9", params)
        sim = ecospy.EcosSimulation(structure=s, step_size=H)
        try:
            if not sim.init(parameter_set="fig9"):
                raise RuntimeError(f"ecos init failed: {ecospy.EcosLib.get_last_error()}")
            t = time.perf_counter()
            sim.step(n)
            dt = time.perf_counter() - t
            if not math.isclose(sim.get_time(), n * H, rel_tol=1e-6):
                raise RuntimeError(f"ecos stopped at {sim.get_time()} s")
            if not math.isfinite(sim.get_real("plant::tau_L")):
                raise RuntimeError("ecos: plant.tau_L is not finite")
        finally:
            sim.terminate()
            sim.free()
        return dt

    return timed


def libcosim_rate(fig: Fig9):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ns = round(H * 1e9)

    def vr(inst, name):
        return fig.infos[inst].variables[name].valueReference

    def timed(n: int) -> float:
        ex = CosimExecution.from_step_size(step_size=ns)
        idx = {inst: ex.add_local_slave(CosimLocalSlave(str(path), inst))
               for inst, path in fig.paths.items()}
        for c in fig.sc.connections:
            (a, b), (d, e) = c.from_.split("."), c.to.split(".")
            ex.connect_real_variables(idx[a], vr(a, b), idx[d], vr(d, e))
        for inst in fig.paths:
            for name, value in fig.parameters(inst).items():
                setter = (ex.boolean_initial_value if isinstance(value, bool)
                          else ex.real_initial_value if isinstance(value, float)
                          else ex.integer_initial_value)
                setter(idx[inst], vr(inst, name), value)
        if not ex.simulate_until(ns):  # initialise and take the first step
            raise RuntimeError(f"libcosim failed: {ex.status()}")
        t = time.perf_counter()
        if not ex.simulate_until((n + 1) * ns):
            raise RuntimeError(f"libcosim failed: {ex.status()}")
        dt = time.perf_counter() - t
        del ex
        return dt

    return timed


# ----------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1000.0,
                    help="simulated time per run of the compiled loop and ecos [s]")
    ap.add_argument("--repeat", type=int, default=5, help="runs per row (the best is shown)")
    args = ap.parse_args(argv)
    n = int(round(args.seconds / H))
    n_slow = max(1000, n // 20)  # the Python master and libcosim: a twentieth as long
    fig = Fig9()
    print(f"paper Fig. 9 loop ({SCENARIO.name}, {VARIANT}), native FMUs, h = {H * 1e3:g} ms, "
          f"best of {args.repeat}; Python {platform.python_version()} on {platform.machine()}")
    print(f"{'':56s} {'steps':>9s} {'steps/s':>11s}")
    rows = [
        ("compiled loop, gauss-seidel, sine reference (scenario)", "compiled", n,
         lambda: compiled_rate(fig)),
        ("compiled loop, gauss-seidel, constant reference", "compiled-constant", n,
         lambda: compiled_rate(fig, constant=True)),
        ("compiled loop, jacobi, sine reference", "compiled-jacobi", n,
         lambda: compiled_rate(fig, coupling="jacobi")),
        ("ecos (ecospy step(n)), constant reference", "ecos", n, lambda: ecos_rate(fig)),
        ("libcosim simulate_until (jacobi), constant reference", "libcosim", n_slow,
         lambda: libcosim_rate(fig)),
        ("sea_fmu.cosim.master (Python), gauss-seidel, sine", "master", n_slow,
         lambda: master_rate(fig)),
    ]
    # the repeats go round the engines, so a change in the machine's load hits them alike
    timers: dict[str, Callable[[int], float]] = {}
    failed: dict[str, str] = {}
    for _, key, _, factory in rows:
        try:
            timers[key] = factory()
        except Exception as exc:  # a missing optional engine is reported, not fatal
            failed[key] = f"{type(exc).__name__}: {exc}"
    rates: dict[str, float] = {}
    for _ in range(args.repeat):
        for _, key, steps, _ in rows:
            if key in timers and key not in failed:
                try:
                    rates[key] = max(rates.get(key, 0.0), steps / timers[key](steps))
                except Exception as exc:
                    failed[key] = f"{type(exc).__name__}: {exc}"
    for label, key, steps, _ in rows:
        if key in failed:
            print(f"{label:56s} {steps:9d} {'n/a':>11s}  ({failed[key]})")
        else:
            print(f"{label:56s} {steps:9d} {rates[key]:11,.0f}")
    c = rates.get("compiled")
    if c is not None:
        print(f"goal compiled >= 1,000,000 steps/s: {c:,.0f} "
              f"({'met' if c >= 1e6 else 'NOT met'})")
    if c is not None and "ecos" in rates:
        ratio = c / rates["ecos"]
        print(f"compiled / ecos: {ratio:.2f}x (goal >= 2x: {'met' if ratio >= 2 else 'NOT met'})")
    if "compiled-constant" in rates and "ecos" in rates:
        print(f"compiled / ecos on the same work (constant reference both): "
              f"{rates['compiled-constant'] / rates['ecos']:.2f}x")
    if c is not None and "master" in rates:
        print(f"compiled / Python master: {c / rates['master']:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
