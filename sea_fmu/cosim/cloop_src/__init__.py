"""C source of the compiled co-simulation loop (package data read by :mod:`sea_fmu.cosim.compiled`; no Python here)."""
