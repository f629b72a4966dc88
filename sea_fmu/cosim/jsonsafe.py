"""Plain JSON from the library's results (numpy scalars and arrays, non-finite floats)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def jsonable(x: Any, nonfinite: Callable[[float], Any] = str) -> Any:
    """``x`` with numpy types made plain and non-finite floats replaced.

    Parameters
    ----------
    x : object
        Nested dicts, lists, tuples, arrays and scalars.
    nonfinite : callable
        Replacement of ``inf``/``nan`` (JSON has neither): ``str`` gives
        ``"inf"``, ``"-inf"``, ``"nan"``; ``lambda v: None`` gives ``null``.
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v, nonfinite) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v, nonfinite) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v, nonfinite) for v in x.tolist()]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return nonfinite(x)
    return x
