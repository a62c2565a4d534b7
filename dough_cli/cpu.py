"""The floating-point kernels numpy and OpenBLAS run, pinned so that every x86-64 CPU with AVX2 and
FMA gives the same bits.

numpy's vector kernels above AVX2 (its AVX-512 dispatch targets, as numpy >= 2.4 names them) and
OpenBLAS's kernel per CPU give other last bits than the AVX2 ones; through a chaotic roll, other bits
become other sessions and other trial outcomes (docs/reproducibility.md). Both libraries read their
choice from the environment once, when they load, so the pin must come before the first
`import numpy` of a process:

- the `dough` entry point (`dough_cli.cli.entry.main`) calls `pin_kernels()` before it imports
  anything that loads numpy;
- the test suite calls it at the top of `tests/conftest.py`, which pytest loads before
  the tests;
- the process pool starts its workers inside `pinned_environ()`, and Ray's workers get
  `pinned_variables()` as their `runtime_env`, so a worker is pinned even when its parent was not.

Importing `dough_cli` pins nothing: a program that uses the package as a library keeps its own
kernels unless it calls `pin_kernels()` first. This module imports nothing but the standard library.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, MutableMapping

# numpy >= 2.4's dispatch targets above AVX2 (numpy._core._multiarray_umath.__cpu_dispatch__).
ABOVE_AVX2 = "X86_V4 AVX512_ICL AVX512_SPR"
# OpenBLAS's kernel for AVX2 + FMA CPUs; forcing it on a CPU without them would crash.
OPENBLAS_AVX2 = "Haswell"


def cpu_has(*flags: str) -> bool:
    """Whether this CPU reports every one of `flags` (names as in /proc/cpuinfo, e.g. "avx2");
    False where /proc/cpuinfo cannot be read."""
    with contextlib.suppress(OSError), open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
        for line in f:
            if line.startswith("flags"):
                have = set(line.split(":", 1)[1].split())
                return all(flag in have for flag in flags)
    return False


def pinned_variables(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """The environment variables that pin the kernels, with the values a process started from
    `environ` (default: this process's) should get: a variable already set there keeps its value
    (the caller's choice wins)."""
    environ = os.environ if environ is None else environ
    wanted = {"NPY_DISABLE_CPU_FEATURES": ABOVE_AVX2}
    if cpu_has("avx2", "fma"):
        wanted["OPENBLAS_CORETYPE"] = OPENBLAS_AVX2
    return {name: environ.get(name, value) for name, value in wanted.items()}


def pin_kernels(environ: MutableMapping[str, str] | None = None) -> bool:
    """Set the pinning variables in `environ` (default: this process's environment, so that every
    child process inherits them) where they are not set yet. Returns whether this process's numpy
    follows them: False if numpy is loaded already, too late to change its kernels here."""
    environ = os.environ if environ is None else environ
    environ.update(pinned_variables(environ))  # a variable already set keeps its value
    return "numpy" not in sys.modules


@contextlib.contextmanager
def pinned_environ() -> Iterator[None]:
    """This process's environment with the pinning variables set for the block's duration, then as it
    was: processes started inside the block (spawned workers) load numpy pinned."""
    added = {name: value for name, value in pinned_variables().items() if name not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)
