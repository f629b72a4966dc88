"""Reports: the paper's evidence regenerated from the scenarios (:mod:`.paper`).

A report runs scenarios (:mod:`sea_fmu.cosim`) and analyses them
(:mod:`sea_fmu.analysis`), so it sits above both.
"""
