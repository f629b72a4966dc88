"""Co-simulation.

Scenario files (:mod:`.scenario`), the master (:mod:`.master`) and its compiled
loop for native FMUs (:mod:`.compiled`), runs and their results
(:mod:`.runner`), SSP export of a scenario (:mod:`.ssp`), real-time pacing
(:mod:`.realtime`), the limits any input is held to (:mod:`.limits`), signals
during a run (:mod:`.interrupt`) and temporary folders of killed runs
(:mod:`.tempdirs`).
"""
