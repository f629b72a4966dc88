"""Measure whether the registry's pythonfmu3 builds the pythonfmu path as FMI 3.0.

Not a test (pythonfmu3 is not a project dependency): run it in a scratch venv that
has pythonfmu3, fmpy, numpy and scipy, with the project on PYTHONPATH::

    python3 -m venv /tmp/pf3 && /tmp/pf3/bin/pip install pythonfmu3 fmpy numpy scipy
    PYTHONPATH=/work/main /tmp/pf3/bin/python tests/fmi3_host/pythonfmu3_probe.py OUT_DIR \
        NATIVE_SEAPLANT_FMI2.fmu

It builds an FMI 3.0 co-simulation SeaPlant with pythonfmu3 from the same
interface table (sea_fmu.core.interface) around the same core model
(sea_fmu.core.plant.SeaPlantModel), validates it with fmpy, runs it and the
native FMI 2.0 SeaPlant with the same input (noise off), saves and restores its
state, and prints what it measured.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

SLAVE = textwrap.dedent('''
    from pythonfmu3 import (Fmi3Slave, Fmi3Causality, Fmi3Variability, Float64, Int32,
                            Boolean, String)
    from sea_fmu.core import interface
    from sea_fmu.core.params import MechanismParams, SeaParams
    from sea_fmu.core.plant import SeaPlantModel, OUTPUT_NAMES

    _SEA = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max", "r_winch")
    _MECH = ("J_L", "b_L", "spring_free_length", "spring_max_length", "spring_pretension",
             "stop_stiffness_ratio", "encoder_resolution")
    _TYPES = {"Real": Float64, "Integer": Int32, "Boolean": Boolean, "String": String}


    class SeaPlant3py(Fmi3Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.description = "SeaPlant (pythonfmu3 probe)"
            self.core = None
            for v in interface.variables("SeaPlant"):
                setattr(self, v.name, v.start)
                kw = dict(causality=getattr(Fmi3Causality, v.causality),
                          description=v.description)
                if v.causality == "parameter":
                    kw["variability"] = Fmi3Variability.fixed
                elif v.variability == "constant":
                    kw["variability"] = Fmi3Variability.constant
                elif v.type != "Real":
                    kw["variability"] = Fmi3Variability.discrete
                self.register_variable(_TYPES[v.type](v.name, **kw))
            # FMI 3.0 needs the independent variable; registered last so that the other
            # value references are those of the table (pythonfmu3 numbers by registration)
            self.time = 0.0
            self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                           variability=Fmi3Variability.continuous))

        def exit_initialization_mode(self):
            sea = {n: getattr(self, n) for n in _SEA if n in SeaParams.__dataclass_fields__}
            self.core = SeaPlantModel(sea=SeaParams(**sea),
                                      mech=MechanismParams(**{n: getattr(self, n) for n in _MECH}),
                                      load_mode=self.load_mode,
                                      noise_variance=self.noise_variance, seed=self.seed,
                                      max_substep=self.max_substep)
            self.core.reset(phi_A0=self.phi_A0, phi_L0=self.phi_L0)
            self._publish()

        def _publish(self):
            for name, value in self.core.outputs().items():
                setattr(self, name, value)

        def do_step(self, current_time, step_size):
            self.core.step(current_time, step_size, self.omega_d, self.phi_L_in, self.tau_h)
            self._publish()
            self.time = current_time + step_size
            return True
''')


def main(out: Path, native_fmi2: Path) -> None:
    import numpy as np
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    out.mkdir(parents=True, exist_ok=True)
    script = out / "SeaPlant3py.py"
    script.write_text(SLAVE, encoding="utf-8")
    build = subprocess.run([sys.executable, "-m", "pythonfmu3", "build", "-f", str(script),
                            "-d", str(out), "--handle-state", "--serialize-state"],
                           capture_output=True, text=True)
    print("pythonfmu3 build: exit", build.returncode, build.stderr.strip()[-300:])
    fmu = out / "SeaPlant3py.fmu"
    if not fmu.is_file():
        return
    md = read_model_description(str(fmu))
    print("fmiVersion", md.fmiVersion, "| CoSimulation", md.coSimulation is not None,
          "| ModelExchange", md.modelExchange is not None)
    print("canGetAndSetFMUState", md.coSimulation.canGetAndSetFMUstate,
          "| canSerializeFMUState", md.coSimulation.canSerializeFMUstate,
          "| needsExecutionTool", md.coSimulation.needsExecutionTool)
    print("fmpy validate:", validate_fmu(str(fmu)) or "no problems")
    from sea_fmu.core import interface
    rows = [(v.name, vr) for vr, v in enumerate(interface.variables("SeaPlant"))]
    got = [(v.name, v.valueReference) for v in md.modelVariables if v.name != "time"]
    print("names and value references as the interface table:", got == rows)
    t = np.arange(0.0, 1.0 + 1e-9, 1e-3)
    sig = np.array(list(zip(t, 20.0 * np.sin(2 * math.pi * 1.5 * t))),
                   dtype=[("time", float), ("omega_d", float)])
    kw = dict(stop_time=1.0, output_interval=1e-3, input=sig, output=["tau_L", "phi_A"],
              start_values={"load_mode": 0})
    a = simulate_fmu(str(fmu), **kw)
    b = simulate_fmu(str(native_fmi2), **kw)
    diff, peak = np.max(np.abs(a["tau_L"] - b["tau_L"])), np.max(np.abs(b["tau_L"]))
    print(f"max |tau_L(pythonfmu3) - tau_L(native FMI 2.0)| = {diff:.3g} N.m "
          f"(peak {peak:.3g} N.m)")
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave
    s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(str(fmu)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    s.instantiate()
    s.enterInitializationMode()
    s.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    tt = 0.0
    for _ in range(100):
        s.setFloat64([vr["omega_d"]], [10.0])
        s.doStep(tt, 1e-3)
        tt += 1e-3
    try:
        state = s.getFMUState()
        blob = s.serializeFMUState(state)
        s.doStep(tt, 1e-3)
        x1 = s.getFloat64([vr["phi_A"]])[0]
        s.setFMUState(s.deserializeFMUState(blob))
        s.doStep(tt, 1e-3)
        x2 = s.getFloat64([vr["phi_A"]])[0]
        print(f"state round trip through bytes: {len(blob)} bytes, replay equal: {x1 == x2}")
    except Exception as exc:
        print("state round trip failed:", exc)
    s.terminate()
    s.freeInstance()


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
