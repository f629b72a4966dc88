"""Hardware in the loop.

The UDP protocol (:mod:`.protocol`), the bridge's client (:mod:`.bridge`, bundled in
the SeaPlantBridge FMU) and a virtual rig (:mod:`.rig`).
"""
