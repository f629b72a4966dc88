"""Hardware in the loop.

The UDP protocol (:mod:`.protocol`: version 2, with its session rules, optional
HMAC key and security model; version 1 documented beside it), the bridge's
client (:mod:`.bridge`, bundled in the SeaPlantBridge FMU) and a virtual rig
(:mod:`.rig`).
"""
