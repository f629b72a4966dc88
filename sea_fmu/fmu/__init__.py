"""Building FMUs.

pythonfmu bundles (:mod:`.build`), native C FMUs (:mod:`.native`) and SSP
archives (:mod:`.ssp`).
"""
