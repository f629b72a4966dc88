"""C sources of the native FMUs (package data read by :mod:`sea_fmu.fmu.native`; no Python here)."""
