"""Building FMUs: pythonfmu bundles with a guard library (:mod:`.build`) and native C
FMUs (:mod:`.native`)."""
