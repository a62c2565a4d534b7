"""The one way dough compiles its hot loops: numba's njit, cached on disk where numba can, and the
switch between a compiled path and the reference code it replaces.

The simulator's press (backends/sim/kernels.py, kernels_cut.py) and Powell's planner
(planning/powell_kernel.py) are compiled with it. No fastmath: LLVM keeps every IEEE operation as
written, so a kernel that does a Python or numpy computation's operations in the same order gives
the same floats.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import numba

from .errors import ConfigError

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


class PathSwitch:
    """Which of `paths` runs now (the first is the default): the environment variable `env_var`,
    unless `forced` is set (by `path(...)` in this process, for tests and benchmarks, or by a caller
    that pins the path for a while; not per thread)."""

    def __init__(self, env_var: str, paths: tuple[str, ...], what: str) -> None:
        self.env_var, self.paths, self.what = env_var, paths, what
        self.forced: str | None = None

    def mode(self) -> str:
        if self.forced is not None:
            return self.forced
        mode = (os.environ.get(self.env_var) or "").strip().lower() or self.paths[0]
        if mode not in self.paths:
            raise ConfigError(
                f"{self.env_var}={mode!r} is not one of {', '.join(self.paths)}; unset it or pick one"
            )
        return mode

    @contextmanager
    def path(self, mode: str) -> Iterator[None]:
        """Run the block on `mode`, whatever the environment says."""
        if mode not in self.paths:
            raise ValueError(f"{self.what} path {mode!r} is not one of {self.paths}")
        before, self.forced = self.forced, mode
        try:
            yield
        finally:
            self.forced = before
