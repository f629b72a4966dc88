"""The core of sea-fmu: physics, controller design and the FMU interface tables.

Everything an FMU runs lives here and nowhere else: parameters, the SEA model,
the H2 2-DOF synthesis, discretisation, the controller, the plant, the human
arm, impedance, signal sources and the interface tables. Modules here import
each other with relative imports and nothing of sea_fmu outside this package
(nor fmpy, pythonfmu, pydantic or the CLI), so that :mod:`sea_fmu.fmu.build`
can bundle the package into an FMU under a name unique to the build.
"""

from ._version import __version__

__all__ = ["__version__"]
