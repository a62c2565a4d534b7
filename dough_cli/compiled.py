"""The one way dough compiles its hot loops: numba's njit, cached on disk where numba can.

The simulator's press (backends/sim/kernels.py, kernels_cut.py) and Powell's planner
(planning/powell_kernel.py) are compiled with it. No fastmath: LLVM keeps every IEEE operation as
written, so a kernel that does a Python or numpy computation's operations in the same order gives
the same floats.
"""

from __future__ import annotations

import warnings

import numba

_warned_uncached = False


def jit(func):
    """njit with an on-disk cache where numba finds a writable place for one (__pycache__ next to
    the source, or NUMBA_CACHE_DIR), without it otherwise: numba refuses `cache=True` outright when
    no cache directory is usable, and the kernels then compile in each process instead.

    error_model="numpy": a division by zero gives inf or nan as in numpy instead of raising
    ZeroDivisionError, and, without that check, LLVM can vectorise the divisions."""
    global _warned_uncached
    try:
        return numba.njit(cache=True, error_model="numpy")(func)
    except RuntimeError as err:  # "cannot cache function ...: no locator available"
        if not _warned_uncached:  # one warning for the process, not one per kernel
            _warned_uncached = True
            warnings.warn(
                f"{err}; dough's compiled kernels are compiled in every process (set NUMBA_CACHE_DIR "
                "to a writable folder to keep them)",
                RuntimeWarning,
                stacklevel=2,
            )
        return numba.njit(error_model="numpy")(func)
