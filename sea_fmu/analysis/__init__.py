"""Analysis of designs and of recorded runs (no co-simulation here).

Loop analysis (:mod:`.loop`), the design table (:mod:`.design_report`) and the
metrics computed from recorded signals (:mod:`.metrics`).
"""
