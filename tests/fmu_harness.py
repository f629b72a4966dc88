"""Shared helpers of the pythonfmu FMU tests (not a test module).

:func:`session_fmus` builds the FMUs once per session into a temporary folder
(behind each module's ``built_fmus`` fixture); :class:`Slave` is a thin driver
over fmpy's ``FMU2Slave`` that captures the FMU's log messages.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import fmpy
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from sea_fmu.fmu.build import build_fmus

MODELS = ("SeaPlant", "SeaController", "HumanArm")
FMI_DISCARD = 2  # what a rejected doStep returns (see fmu_src/seafmu_slave_base.py)


@dataclass(frozen=True)
class BuiltFmu:
    """A built FMU, its model description and one extraction of it."""

    name: str
    path: Path
    md: object
    unzipdir: str

    @property
    def vr(self) -> dict[str, int]:
        return {v.name: v.valueReference for v in self.md.modelVariables}

    @property
    def types(self) -> dict[str, str]:
        return {v.name: v.type for v in self.md.modelVariables}


_BUILT: dict[str, BuiltFmu] = {}


def session_fmu_folder(tmp_path_factory) -> Path:
    """The folder :func:`session_fmus` builds into: ``build_fmus`` there reuses its FMUs."""
    return tmp_path_factory.getbasetemp() / "fmus" / "out"


def session_fmus(tmp_path_factory) -> dict[str, BuiltFmu]:
    """The three FMUs, built once per session (every test_fmu_* module's fixture calls this)."""
    if not _BUILT:
        folder = session_fmu_folder(tmp_path_factory)
        root = folder.parent
        for name, path in build_fmus(folder).items():
            md = read_model_description(str(path))
            _BUILT[name] = BuiltFmu(name, path, md,
                                    extract(str(path), unzipdir=str(root / f"unzip-{name}")))
    return _BUILT


class Slave:
    """One instance of a built FMU, driven through fmpy's FMU2Slave.

    Log messages are captured in :attr:`messages` as ``(status, category, text)``.
    ``params`` are set before initialisation; ``initialize=False`` stops after
    ``setupExperiment`` so a test can set more.
    """

    _count = 0

    def __init__(self, fmu: BuiltFmu, params: dict | None = None, name: str | None = None,
                 start_time: float = 0.0, initialize: bool = True):
        Slave._count += 1
        self.fmu = fmu
        self.messages: list[tuple[int, str, str]] = []
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.f = FMU2Slave(guid=fmu.md.guid, unzipDirectory=fmu.unzipdir,
                           modelIdentifier=fmu.name,
                           instanceName=name or f"{fmu.name}{Slave._count}")
        self.f.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.f.setupExperiment(startTime=start_time)
        self.f.enterInitializationMode()
        self.set(**(params or {}))
        if initialize:
            self.f.exitInitializationMode()

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, (category or b"").decode(), message.decode()))

    def log_text(self) -> str:
        return "\n".join(m for _, _, m in self.messages)

    def set(self, **values) -> None:
        vr, types = self.fmu.vr, self.fmu.types
        for name, value in values.items():
            setter = {"Real": self.f.setReal, "Integer": self.f.setInteger,
                      "Boolean": self.f.setBoolean, "String": self.f.setString}[types[name]]
            setter([vr[name]], [value])

    def get(self, name: str):
        getter = {"Real": self.f.getReal, "Integer": self.f.getInteger,
                  "Boolean": self.f.getBoolean, "String": self.f.getString}[self.fmu.types[name]]
        value = getter([self.fmu.vr[name]])[0]
        return value.decode() if isinstance(value, bytes) else value

    def reals(self, names) -> list[float]:
        vr = self.fmu.vr
        return self.f.getReal([vr[n] for n in names])

    def step(self, t: float, h: float, **inputs) -> None:
        if inputs:
            vr = self.fmu.vr
            self.f.setReal([vr[n] for n in inputs], list(inputs.values()))
        self.f.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def run(self, n0: int, n: int, h: float, inputs, outputs) -> np.ndarray:
        """Steps ``n0 .. n0+n-1`` at ``t = k h``; ``inputs(k)`` gives the inputs of step k.

        Returns the outputs after each step, shape ``(n, len(outputs))``.
        """
        out = np.empty((n, len(outputs)))
        for i, k in enumerate(range(n0, n0 + n)):
            self.step(k * h, h, **inputs(k))
            out[i] = self.reals(outputs)
        return out

    def free(self) -> None:
        self.f.terminate()
        self.f.freeInstance()


def build_script_fmu(tmp_path_factory, module: str, source: str):
    """A test FMU built with pythonfmu's own builder from ``source`` (module ``module``)."""
    from pythonfmu.builder import FmuBuilder

    folder = tmp_path_factory.mktemp(module)
    script = folder / f"{module}.py"
    script.write_text(source)
    saved = list(sys.path)
    try:
        return FmuBuilder.build_FMU(script, dest=folder / "out")
    finally:
        sys.path[:] = saved
        sys.modules.pop(module, None)
