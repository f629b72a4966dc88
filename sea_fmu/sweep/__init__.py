"""Robustness sweeps and Monte Carlo studies of a scenario (``sea-fmu sweep``).

Layers: this package sits above :mod:`sea_fmu.cosim` and reaches it only through
:mod:`sea_fmu.sweep.adapter`. :mod:`.spec` is the ``sweep:`` section of a scenario
and its samples (checked before any run), :mod:`.inputs` the files the scenario
names (read once, hashed into the fingerprint, copied for the workers), :mod:`.run`
the executors (local processes, Dask) and the journal-backed loop, :mod:`.results`
the journal (checked as input on ``--resume``) and the table, :mod:`.plots` the
figures.
"""
