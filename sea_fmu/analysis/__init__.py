"""Analysis of designs and runs.

Loop analysis (:mod:`.loop`), the design table (:mod:`.design_report`) and the
paper's report (:mod:`.report`).
"""
