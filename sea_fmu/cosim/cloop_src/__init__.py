"""C source of the compiled co-simulation loop.

Package data read by :mod:`sea_fmu.cosim.compiled`; no Python here.
"""
