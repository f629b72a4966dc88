"""One thread for the numerical libraries of a sweep's processes (no numpy imported here).

Every worker runs OpenBLAS, OpenMP and MKL on one thread (:data:`THREAD_ENV`), so a
sum is split the same way everywhere and the same sweep gives the same table on
every executor (:mod:`.run`). The sweep's own process is set so too by
:func:`one_thread` before it imports numpy (``sea-fmu sweep`` does): it checks the
scenario and computes the statistics, small linear algebra that a pool of BLAS
threads only slows down on a machine whose cores the workers use (measured: 0.5 s
of the command's CPU for the 1,024 runs of ``scenarios/robustness.yaml``, and
threads that spin beside the workers).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["THREAD_ENV", "one_thread", "blas_thread_setters"]

#: Set in every worker (and by :func:`one_thread`): one thread for the numerical libraries.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}

#: Symbols that set OpenBLAS's thread count (plain, 64-bit-integer and SciPy builds).
_OPENBLAS_SETTERS = ("openblas_set_num_threads", "openblas_set_num_threads64_",
                     "scipy_openblas_set_num_threads", "scipy_openblas_set_num_threads64_")
#: Loaded libraries whose thread count is fixed when they are loaded unless set at run time.
_THREADED = ("blas", "lapack", "mkl", "gomp", "iomp", "omp.so")


def one_thread() -> bool:
    """This process's numerical libraries on one thread from now on.

    :data:`THREAD_ENV` into ``os.environ`` (read by the libraries when they load, and
    by every process started from here), and the thread count of those already loaded
    set through their setters. Returns whether every loaded one could be set.
    """
    os.environ.update(THREAD_ENV)
    if "numpy" not in sys.modules:
        return True
    setters = blas_thread_setters()
    for set_threads in setters or ():
        set_threads(1)
    return setters is not None


def blas_thread_setters() -> list[Callable[[int], Any]] | None:
    """The thread-count setters of the threaded numerical libraries loaded in this process.

    ``None`` if one of them has none that is known (only OpenBLAS's are), or if the
    loaded libraries cannot be listed (``/proc/self/maps``, Linux): a forked worker
    could not be set to one thread then.
    """
    import ctypes

    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    paths = sorted({line.split()[-1] for line in maps.splitlines()
                    if line.split()[-1:] and line.split()[-1].startswith("/")})
    setters = []
    for path in paths:
        if not any(k in Path(path).name.lower() for k in _THREADED):
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            return None
        found = [getattr(lib, n) for n in _OPENBLAS_SETTERS if hasattr(lib, n)]
        if not found:
            return None
        setters.append(found[0])
    return setters
