"""sea-fmu: torque and impedance control of a cable-driven series elastic actuator.

The physics and the controller design (after Zou et al., "Impedance Control of a
Cable-Driven Series Elastic Actuator with the 2-DOF Control Structure") live in
this package's core modules; FMI 2.0 co-simulation FMUs, a co-simulation master
and a CLI are built on top of them.
"""

from sea_fmu.core._version import __version__  # noqa: E402
from sea_fmu.core.errors import (  # noqa: E402
    DesignError,
    ParameterError,
    SeaFmuError,
)
from sea_fmu.core.params import DesignWeights, SeaParams  # noqa: E402

__all__ = [
    "__version__",
    "SeaFmuError",
    "ParameterError",
    "DesignError",
    "SeaParams",
    "DesignWeights",
]
