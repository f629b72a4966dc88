"""Shared helpers of the native FMU tests (not a test module): the closed-loop cases
(paper scenarios) and :class:`Slave`, an fmpy FMU2Slave that keeps the log messages."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)

from sea_fmu.core.params import SeaParams

H = 1e-3
K_S = SeaParams().K_s


# ----------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class Case:
    """A closed-loop run: parameters by FMU variable name, reference signals, duration."""

    name: str
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    arm: dict | None = None
    tau: tuple = ("none", 0.0, 0.0, 0.0)   # kind (none/sine/chirp), amplitude [N.m], f0, f1 [Hz]
    phi: tuple = ("none", 0.0, 0.0)        # kind (none/sine), amplitude [rad], f [Hz]
    stop: float = 1.0

    def tau_ref(self, t: float) -> float:
        kind, amp, f0, f1 = self.tau
        if kind == "sine":
            return amp * math.sin(2.0 * math.pi * f0 * t)
        if kind == "chirp":
            return amp * math.sin(2.0 * math.pi * (f0 * t + (f1 - f0) * t * t / (2.0 * self.stop)))
        return 0.0

    def phi_in(self, t: float) -> float:
        kind, amp, f = self.phi
        return amp * math.sin(2.0 * math.pi * f * t) if kind == "sine" else 0.0

    def host_args(self) -> list[str]:
        """The same run as ``key=value`` arguments of the C host."""
        args = [f"stop={self.stop!r}", f"h={H!r}", f"tau_ref={self.tau[0]}",
                f"tau_amp={self.tau[1]!r}", f"tau_f0={self.tau[2]!r}", f"tau_f1={self.tau[3]!r}",
                f"phi_in={self.phi[0]}", f"phi_amp={self.phi[1]!r}", f"phi_f={self.phi[2]!r}"]
        for prefix, params in (("p", self.plant), ("c", self.controller), ("a", self.arm or {})):
            args += [f"{prefix}.{k}={float(v)!r}" for k, v in params.items()]
        return args


# Paper scenarios (Zou et al.): Fig. 9 load-fixed 0.033 N.m at 2 Hz, 2-DOF and PI;
# Fig. 10 chirp 0 -> 5 Hz; Fig. 8 impedance with 2 Hz handle motion, I_d = 0.2 and
# 1.4 K_s, with the paper's and the inverse compensator; a free handle driven by the
# human arm (with a torque pulse, cf. Fig. 12); an end-stop case that leaves the
# linear region (slack cable and spring stop).
SINE = ("sine", 0.033, 2.0, 0.0)
#: A plant that is not Table 1, as an identification might give it.
IDENTIFIED = {"J_A": 7.6e-4, "b_f": 0.0071, "K_s": 0.0512, "K_pv": 0.0431, "K_iv": 1.262}
CASES = [
    Case("sine_2dof", controller={"structure": 0}, tau=SINE),
    Case("sine_pi", controller={"structure": 1}, tau=SINE),
    Case("chirp_2dof", controller={"structure": 0}, tau=("chirp", 0.033, 0.0, 5.0), stop=2.0),
    *(Case(f"impedance_{f}Ks_kind{kind}", plant={"load_mode": 1},
           controller={"mode": 1, "I_d": f * K_S, "compensator_kind": kind},
           phi=("sine", 1.0, 2.0))
      for f in (0.2, 1.4) for kind in (0, 1)),
    Case("free_handle_arm", plant={"load_mode": 2}, controller={"mode": 1, "I_d": K_S},
         arm={"pulse_time": 0.5, "pulse_amplitude": 0.02, "pulse_duration": 0.05}),
    Case("end_stop", plant={"load_mode": 1}, controller={"mode": 1, "I_d": 1.4 * K_S},
         phi=("sine", 12.0, 2.0), stop=0.5),
    # an identified plant given only as FMU parameters, to the plant and to the
    # controller, which designs itself for it in C when it leaves initialisation
    Case("identified_2dof", plant=IDENTIFIED, controller=IDENTIFIED | {"rho": 8e-4}, tau=SINE),
    Case("identified_impedance_kind1", plant=IDENTIFIED | {"load_mode": 1},
         controller=IDENTIFIED | {"mode": 1, "I_d": 0.7 * K_S, "compensator_kind": 1,
                                  "method": 1, "lam": 2.0},
         phi=("sine", 1.0, 2.0)),
    # the identified plant with an input delay: exact in the plant, Pade in the design
    Case("delayed_2dof", plant=IDENTIFIED | {"T_d": 2e-3},
         controller=IDENTIFIED | {"T_d": 2e-3, "rho": 8e-4}, tau=SINE),
]
CASE_BY_NAME = {c.name: c for c in CASES}


_EXTRACTED: dict[str, tuple] = {}


def _extracted(path: Path):
    key = str(path)
    if key not in _EXTRACTED:
        md = read_model_description(key)
        _EXTRACTED[key] = (md, extract(key))
    return _EXTRACTED[key]


class Slave:
    """An fmpy FMU2Slave with a logger that keeps the messages."""

    def __init__(self, path: Path, name: str = "x", params: dict | None = None,
                 initialise: bool = True):
        md, unzipped = _extracted(path)
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._on_log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.set(params or {})
        if initialise:
            self.initialise()

    def _on_log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode("utf-8")))

    def set(self, params: dict) -> None:
        for name, value in params.items():
            kind = self.type[name]
            if kind == "Real":
                self.fmu.setReal([self.vr[name]], [float(value)])
            elif kind == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(value)])
            else:
                self.fmu.setBoolean([self.vr[name]], [bool(value)])

    def initialise(self) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def errors(slave: Slave) -> list[str]:
    return [m for status, m in slave.messages if status >= 3]
