"""Where the suite finds the C hosts (fmusim, OMSimulator): ``../shared/tools`` beside
the checkout, or the folder named by ``SEA_FMU_TOOLS`` (a checkout elsewhere). Tests of
a host that is absent skip, naming the path they looked for."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOOLS = Path(os.environ.get("SEA_FMU_TOOLS") or ROOT.parent / "shared" / "tools")
FMUSIM = TOOLS / "fmusim" / "fmusim"
OMS_DIR = TOOLS / "omsimulator"
OMS = OMS_DIR / "bin" / "OMSimulator"
OMS_LIB = OMS_DIR / "lib" / "x86_64-linux-gnu"
