"""The one way dough compiles its hot loops: numba's njit, cached on disk where numba can, and what
calling compiled code from Python needs (one array type, Ctrl-C kept).

The simulator's physics (backends/sim/), every model kind's prediction (models/kernel.py) and the
planners' rollout and Powell (planning/rollout.py, planning/bounded_powell.py) are compiled with it. No
fastmath: LLVM keeps every IEEE operation as written, so the floats are those of the source's
operations in the source's order. NUMBA_DISABLE_JIT=1 runs the same source as Python.
"""

from __future__ import annotations

import functools
import hashlib
import pickle
import warnings
from pathlib import Path
from types import ModuleType

import numba
import numpy as np

_warned_uncached = False


def jit(func=None, *, depends: tuple[ModuleType, ...] = ()):
    """njit with an on-disk cache where numba finds a writable place for one (__pycache__ next to
    the source, or NUMBA_CACHE_DIR), without it otherwise: numba refuses `cache=True` outright when
    no cache directory is usable, and the kernels then compile in each process instead.

    error_model="numpy": a division by zero gives inf or nan as in numpy instead of raising
    ZeroDivisionError, and, without that check, LLVM can vectorise the divisions.

    `depends`: the modules of the numba code `func` calls from other files (`@jit(depends=(m,))`).
    numba reuses a cache while the function's own file is unchanged, so an edit of a kernel in
    another file would otherwise leave the caller running the kernel as it was when compiled."""
    if func is None:
        return functools.partial(jit, depends=depends)
    global _warned_uncached
    try:
        return _forgiving(_stale_with(numba.njit(cache=True, error_model="numpy")(func), depends))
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


def _stale_with(dispatcher, depends: tuple[ModuleType, ...]):
    """`dispatcher` with the sources of `depends` in its cache's freshness stamp. numba keeps the
    stamp (a hash of the function's file) in the index it writes and compares it with a fresh one
    before loading, so the cache is recompiled when any of these files changes too. Where this
    numba keeps its index elsewhere, the cache is only as fresh as numba makes it."""
    index = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if depends and hasattr(index, "_source_stamp"):
        sources = tuple(hashlib.sha256(Path(m.__file__).read_bytes()).hexdigest() for m in depends)
        index._source_stamp = (index._source_stamp, sources)
    return dispatcher


def _forgiving(dispatcher):
    """`dispatcher` reading a cache index it cannot unpickle as an empty one (so it compiles and
    writes its own) instead of failing. numba unpickles an index's signatures before it checks its
    freshness stamp; one written by other code of this package (a signature naming a class this
    checkout lacks: another branch, an older or newer release) would raise AttributeError or
    ImportError on every call."""
    index = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    load = getattr(index, "_load_index", None)
    if load is None:
        return dispatcher

    def load_or_empty():
        try:
            return load()
        except (AttributeError, ImportError, EOFError, TypeError, ValueError, pickle.UnpicklingError):
            return {}

    index._load_index = load_or_empty
    return dispatcher


def f64(a) -> np.ndarray:
    """A C-contiguous float64 array (no copy where it is one already): the one array type the
    kernels are compiled for, so that no other layout triggers a second compilation."""
    return np.ascontiguousarray(a, dtype=np.float64)


def from_kernel(a: np.ndarray) -> np.ndarray:
    """A kernel's array with numpy's own dtype object: numba's compares equal to it but is another
    object, and some numpy loops then leave their fast path (np.maximum.at on such values is 30 times
    slower)."""
    return a.view(a.dtype.type)


def keeps_interrupts(func):
    """Decorate a Python function that calls kernels so that Ctrl-C stays a KeyboardInterrupt. A
    SIGINT that lands while numba converts a kernel's arguments or results surfaces as a SystemError
    ("returned a result with an exception set") caused, one or two SystemErrors down, by the
    KeyboardInterrupt; the commands' Ctrl-C handling (exit 130, the steps so far kept) looks for the
    KeyboardInterrupt."""

    @functools.wraps(func)
    def call(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except SystemError as exc:
            if _interrupted(exc):
                raise KeyboardInterrupt from None
            raise

    return call


def _interrupted(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is somewhere in the chain of causes (numba wraps one SystemError
    in another on the way out)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
