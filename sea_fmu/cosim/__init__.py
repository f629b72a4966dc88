"""Co-simulation.

Scenario files (:mod:`.scenario`), the master (:mod:`.master`), runs and their
results (:mod:`.runner`, :mod:`.metrics`), real-time pacing (:mod:`.realtime`),
the limits any input is held to (:mod:`.limits`), signals during a run
(:mod:`.interrupt`) and temporary folders of killed runs (:mod:`.tempdirs`).
"""
