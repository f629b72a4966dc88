"""pythonfmu slave scripts of the SeaPlant, SeaController and HumanArm FMUs.

Not imported by the library: :mod:`sea_fmu.fmu.build` copies these scripts, with
the core modules of :mod:`sea_fmu` they need, into the FMUs. Installed, this
folder is the package ``sea_fmu._fmu_src`` (see pyproject.toml).
"""
