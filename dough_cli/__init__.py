"""dough: roll elasto-plastic dough into a log with an elastic hand and model-based RL."""

import os as _os
import sys as _sys

__version__ = "0.1.0"

# numpy's vector kernels above AVX2 (its AVX-512 dispatch targets, as numpy >= 2.4 names them) and
# OpenBLAS's kernel per CPU give other last bits than the AVX2 ones; through a chaotic roll, other
# bits become other sessions and other trial outcomes. Pinned here, before numpy is imported,
# every x86-64 CPU with AVX2 and FMA runs the same kernels (README, "Reproducible").
_ABOVE_AVX2 = "X86_V4 AVX512_ICL AVX512_SPR"


def _cpu_has(*flags: str) -> bool:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    have = set(line.split(":", 1)[1].split())
                    return all(flag in have for flag in flags)
    except OSError:
        pass
    return False


def _pin_floating_point() -> None:
    """Set the kernels numpy and OpenBLAS pick, unless numpy is loaded already (too late) or the
    variables are set (the caller's choice wins)."""
    if "numpy" in _sys.modules:
        return
    _os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", _ABOVE_AVX2)
    if _cpu_has("avx2", "fma"):  # forcing Haswell kernels on a CPU without them would crash
        _os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")


_pin_floating_point()
