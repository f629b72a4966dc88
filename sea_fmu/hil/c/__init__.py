"""Portable C99 of the HIL link: SHA-256/HMAC, protocol v2 packets, the rig library.

Package data only (no Python): :mod:`sea_fmu.hil.native_rig` compiles the reference
virtual rig from these files; a firmware port compiles ``sha256.c``,
``hil_protocol.c`` and ``sea_rig.c`` (see docs/hil_porting.md).
"""
