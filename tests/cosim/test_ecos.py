"""The native Fig. 9 loop (SeaController + SeaPlant) in ecos (pip ``ecospy``).

ecos (Vico, NTNU) is a C++ co-simulation engine: an ``EcosSimulationStructure`` names the
FMUs, their connections and a parameter set; ``EcosSimulation.step`` advances every FMU
by ``h`` with the outputs of the step before as inputs (a Jacobi scheme). It has no
signal sources, so the controller's ``tau_ref`` is a constant start value in the
parameter set (0.033 N.m, the Fig. 9 amplitude) and the reference is this project's
master on the same FMUs with ``coupling: jacobi`` and a constant ``tau_ref``.

ecos runs in a child interpreter that never imports sea_fmu (as a user's script would):
``libtbb.so.12`` (pip ``tbb``) is loaded with ``RTLD_GLOBAL`` before ``import ecospy``,
which needs it. The FMUs are native (no Python in ecos's process).

Tolerance: 1e-9 of each signal's range. Both step the same FMUs with the same
``t_k = k h`` and the same inputs: measured bit-identical (0.0, printed with ``-rA``);
the Gauss-Seidel master, one sample of delay less, is checked to be far outside it.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sea_fmu.core.sources import Constant
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.runner import build_master
from sea_fmu.cosim.scenario.checks import validate_against_fmus
from sea_fmu.cosim.scenario.fmus import set_values
from sea_fmu.cosim.scenario.load import load_scenario

# (not imported here: ecospy's import needs libtbb loaded first, which the child does)
pytestmark = [pytest.mark.hosts, pytest.mark.slow,
              pytest.mark.skipif(importlib.util.find_spec("ecospy") is None,
                                 reason="ecospy is not installed (pip install '.[test]')")]

H = 1e-3
N = 1000  # 1 s: the loop's transient and settling
TAU_REF = 0.033  # N.m
SIGNALS = ("plant.tau_L", "plant.phi_A", "plant.omega_A", "controller.omega_d")
RTOL = 1e-9  # of each signal's range

ECOS = textwrap.dedent("""
    import ctypes, ctypes.util, json, sys
    from pathlib import Path
    import numpy as np

    spec = json.loads(sys.argv[1])
    candidates = [Path(sys.prefix, "lib", "libtbb.so.12"),
                  Path(sys.base_prefix, "lib", "libtbb.so.12")]
    found = [str(p) for p in candidates if p.is_file()] or [ctypes.util.find_library("tbb")]
    ctypes.CDLL(found[0], mode=ctypes.RTLD_GLOBAL)
    import ecospy

    s = ecospy.EcosSimulationStructure()
    for inst, path in spec["fmus"].items():
        s.add_model(inst, path)
    for a, b in spec["connections"]:
        s.make_real_connection(a.replace(".", "::"), b.replace(".", "::"))
    s.add_parameter_set("fig9", spec["parameters"])
    sim = ecospy.EcosSimulation(structure=s, step_size=spec["h"])
    assert sim.init(parameter_set="fig9"), ecospy.EcosLib.get_last_error()
    rows = []
    for k in range(spec["n"]):
        sim.step(1)
        rows.append([sim.get_time()] + [sim.get_real(n.replace(".", "::"))
                                        for n in spec["signals"]])
    sim.terminate()
    sim.free()
    assert "sea_fmu" not in sys.modules
    np.save(spec["out"], np.array(rows))
""")


def _fig9():
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "scenarios" / "load_fixed_sine.yaml"
    sc = load_scenario(path).with_native().with_stop(N * H)
    infos = validate_against_fmus(sc)
    (variant,) = [v for v in sc.expand_variants() if v.name == "two_dof"]
    return sc, infos, variant


def _parameters(sc, infos, variant) -> dict[str, object]:
    out = {}
    for inst in sc.instances:
        variables = infos[inst].variables
        for name, value in set_values(sc, variant, inst).items():
            kind = variables[name].type
            out[f"{inst}::{name}"] = (float(value) if kind == "Real" else bool(value)
                                      if kind == "Boolean" else int(value))
    out["controller::tau_ref"] = TAU_REF
    return out


def test_ecos_runs_the_native_loop_as_the_jacobi_master(tmp_path):
    sc, infos, variant = _fig9()
    assert sc.time.step == H
    m = build_master(sc, infos, variant)
    def master(coupling):
        return Master([i.cfg for i in m.instances], m.connections,
                      {("controller", "tau_ref"): Constant(TAU_REF)}, m.record, 0.0, N * H, H,
                      None, coupling, m.order if coupling == "gauss-seidel" else None).run()

    ref, seidel = master("jacobi"), master("gauss-seidel")
    spec = {"fmus": {n: str(infos[n].path) for n in sc.instances},
            "connections": [[c.from_, c.to] for c in sc.connections],
            "parameters": _parameters(sc, infos, variant), "h": H, "n": N,
            "signals": list(SIGNALS), "out": str(tmp_path / "ecos.npy")}
    assert all(c.factor == 1.0 and c.offset == 0.0 for c in sc.connections)
    # 1,000 steps of two native FMUs: well under a second; no timeout a busy machine trips
    run = subprocess.run([sys.executable, "-I", "-c", ECOS, json.dumps(spec)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    got = np.load(tmp_path / "ecos.npy")
    assert np.allclose(got[:, 0], H * np.arange(1, N + 1), rtol=0, atol=1e-9)
    assert len(ref) == N + 1 and ref["time"][0] == 0.0  # the master's row 0 is t = 0
    worst = {}
    for j, name in enumerate(SIGNALS, start=1):
        span = float(np.ptp(ref[name]))
        assert span > 0, name  # the loop moved
        worst[name] = float(np.max(np.abs(got[:, j] - ref[name][1:]))) / span
    # the comparison sees one step of delay: Gauss-Seidel's loop is far outside RTOL
    off = np.max(np.abs(seidel["plant.tau_L"] - ref["plant.tau_L"])) / np.ptp(ref["plant.tau_L"])
    assert off > 1e3 * RTOL, off
    print("ecos vs master (Jacobi), of range:", {k: f"{v:.2g}" for k, v in worst.items()})
    assert all(v <= RTOL for v in worst.values()), worst
