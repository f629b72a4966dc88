"""sea-fmu: torque and impedance control of a cable-driven series elastic actuator.

The physics and the controller design (after Zou et al., "Impedance Control of a
Cable-Driven Series Elastic Actuator with the 2-DOF Control Structure") live in
this package's core modules; FMUs (FMI 2.0 and 3.0, co-simulation and Model
Exchange), a co-simulation master and a CLI are built on top of them.

The two entry points most users want are here:

* :func:`run` — co-simulate a scenario file (every variant) and return its recorded
  arrays and metrics (:func:`sea_fmu.cosim.runner.run`);
* :func:`design` — the 2-DOF H2 (``structure=0``) or PI (``structure=1``) torque
  controller for a set of plant parameters (:func:`sea_fmu.core.synthesis.design`).

Both are imported on first use, so ``import sea_fmu`` stays cheap (no numpy, scipy,
matplotlib or pydantic).

Examples
--------
>>> import math
>>> from sea_fmu import design
>>> from sea_fmu.core.synthesis import bandwidth
>>> d = design(0)                   # 2-DOF, Table 1 of the paper, rho = 0.0005
>>> d.is_internally_stable()
True
>>> round(bandwidth(d.G1) / (2 * math.pi), 1)   # -3 dB bandwidth of G1 [Hz]
12.2

>>> from sea_fmu import run
>>> res = run("scenarios/load_fixed_sine.yaml", write=False)   # doctest: +SKIP
>>> res["two_dof"].metrics["tracking"]["rms_error"]              # doctest: +SKIP
0.005712
"""

from __future__ import annotations

from sea_fmu.core._version import __version__
from sea_fmu.core.errors import (
    DesignError,
    ParameterError,
    SeaFmuError,
)
from sea_fmu.core.params import DesignWeights, SeaParams

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (~9 ms)
if TYPE_CHECKING:  # pragma: no cover
    from sea_fmu.core.synthesis import design
    from sea_fmu.cosim.runner import run

__all__ = [
    "__version__",
    "run",
    "design",
    "SeaFmuError",
    "ParameterError",
    "DesignError",
    "SeaParams",
    "DesignWeights",
]

#: Public names imported on first access (PEP 562): name -> module holding it.
_LAZY = {"run": "sea_fmu.cosim.runner", "design": "sea_fmu.core.synthesis"}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'sea_fmu' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
