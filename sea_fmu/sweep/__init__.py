"""Robustness sweeps and Monte Carlo studies of a scenario (``sea-fmu sweep``).

Layers: this package sits above :mod:`sea_fmu.cosim` and reaches it only through
:mod:`sea_fmu.sweep.adapter`. :mod:`.spec` is the ``sweep:`` section of a scenario
and its samples, :mod:`.run` the executors (local processes, Dask) and the
journal-backed loop, :mod:`.results` the journal and the table, :mod:`.plots`
the figures.
"""
