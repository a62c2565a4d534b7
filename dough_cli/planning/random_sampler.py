"""The paper's random sampler (Sec. IV-C): ell ~ U[w, ell_max], delta ~ U[delta_min, h - tip_clearance].

Used for exploration (data collection, where no model exists yet) and as the baseline policy. It
plans one action; when a model is given it is used only to report the predicted next state.
"""

from __future__ import annotations

import numpy as np

from .base import BasePlanner, PlanResult


class RandomPlanner(BasePlanner):
    name = "random"
    needs_model = False

    def __init__(self, ell_max: float, delta_min: float, tip_clearance: float = 0.0):
        super().__init__(ell_max, delta_min, horizon=1, gamma=1.0, tip_clearance=tip_clearance)

    def solve(self, state, goal, model, rng: np.random.Generator, previous=None) -> PlanResult:
        lo, hi = self._box(state, goal, needs_goal=model is not None)
        action = lo + rng.random(2) * (hi - lo)
        return self._single_action_result(state, goal, model, action)
