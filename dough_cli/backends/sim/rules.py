"""The simulator's numerical rules as they were before issue 14, and a way to run with them.

The rules are module constants that both paths of the press read at each call (contact.ARC_CENTRE,
WRAP, CHORD, BALANCE_TOL, BALANCE_STEPS; physics.TOP_CUT, FLAT). Since issue 14 their defaults are
the converged ones (docs/simulator.md, "Discretisation"); with BEFORE_ISSUE_14 set, and the numerics
and force scale of then (48 angles, kappa 0.645, k_b 232.5 N/m), the simulator gives the bytes it
gave before (tests/test_reproducible.py). The studies and the benchmark compare against it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from types import ModuleType

from . import contact, physics

BEFORE_ISSUE_14: Mapping[tuple[ModuleType, str], object] = {
    (contact, "ARC_CENTRE"): "crest",
    (physics, "TOP_CUT"): "plane",
    (contact, "WRAP"): "section",
    (contact, "CHORD"): "vertices",
    (physics, "FLAT"): "vertices",
    (contact, "BALANCE_TOL"): 0.02,
    (contact, "BALANCE_STEPS"): 1,
}
# The numerics and force scale of then, as config overrides (`dough ... --set KEY=VALUE`).
BEFORE_ISSUE_14_SETTINGS = {
    "backend.numerics.n_angles": 48,
    "backend.band.stiffness_n_per_m": 232.5,
    "dough.material.palpation_factor": 0.645,
}


@contextmanager
def switched(values: Mapping[tuple[ModuleType, str], object]) -> Iterator[None]:
    """Set each (module, constant) to its value for the block, and back after it (not thread-safe:
    for studies, benchmarks and tests, which run one simulator per process)."""
    saved = {key: getattr(*key) for key in values}
    try:
        for (module, name), value in values.items():
            setattr(module, name, value)
        yield
    finally:
        for (module, name), value in saved.items():
            setattr(module, name, value)
