"""Co-simulation.

Scenario files (:mod:`.scenario`), the master (:mod:`.master`), runs and their
results (:mod:`.runner`, :mod:`.metrics`), real-time pacing (:mod:`.realtime`).
"""
