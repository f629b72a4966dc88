"""C sources of the FMI 3.0 and Model Exchange FMUs.

Package data read by :mod:`sea_fmu.fmu.native3`; no Python here.
"""
