"""Co-simulation.

Scenario files (:mod:`.scenario`: schema, checks, FMU resolution), the plan of
a run that the checks resolve (:mod:`.plan`), the one adapter to fmpy
(:mod:`.fmi`), the master's loop (:mod:`.master`) and its compiled twin for
native FMUs (:mod:`.compiled`), runs and their results (:mod:`.runner`; the
metric kinds are :mod:`sea_fmu.analysis.metrics`), SSP export of a scenario
(:mod:`.ssp`), real-time pacing
(:mod:`.realtime`), the limits any input is held to (:mod:`.limits`), signals
during a run (:mod:`.interrupt`) and temporary folders of killed runs
(:mod:`.tempdirs`).
"""
