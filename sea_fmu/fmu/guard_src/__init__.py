"""C source of the FMI guard library of the pythonfmu FMUs (package data read by
:mod:`sea_fmu.fmu.build`; no Python here). The three ``fmi2*.h`` files are the
standard FMI 2.0 headers (2-clause BSD, Modelica Association)."""
