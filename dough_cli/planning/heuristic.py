"""The paper's heuristic (Sec. IV-D): ell = 4/5 ell_max for a high band force, delta = z_h - z_g / 2.

Heights are above the table, so z_h - z_g/2 = h - h_g/2 with h_g the goal height (the goal
cylinder's diameter). Both are clipped to the state's box: ell >= w, delta in [delta_min,
h - tip_clearance].
"""

from __future__ import annotations

import numpy as np

from .base import BasePlanner, PlanResult
from .rollout import predicted_bounds

PAPER_ELL_FRACTION = 0.8
PAPER_GOAL_HEIGHT_FRACTION = 0.5


def heuristic_actions(states: np.ndarray, goal_height: float, ell_max: float, delta_min: float,
                      ell_fraction: float = PAPER_ELL_FRACTION,
                      goal_height_fraction: float = PAPER_GOAL_HEIGHT_FRACTION,
                      tip_clearance: float = 0.0) -> np.ndarray:  # fmt: skip
    """Shape (K, 2): the heuristic (ell, delta) in metres for states (K, 3), clipped to each state's box."""
    lo, hi = predicted_bounds(states, ell_max, delta_min, tip_clearance)
    ell = np.full(len(lo), ell_fraction * ell_max)
    return np.clip(np.column_stack([ell, states[:, 2] - goal_height_fraction * goal_height]), lo, hi)


class HeuristicPlanner(BasePlanner):
    name = "heuristic"
    needs_model = False

    def __init__(self, ell_max: float, delta_min: float, ell_fraction: float = PAPER_ELL_FRACTION,
                 goal_height_fraction: float = PAPER_GOAL_HEIGHT_FRACTION,
                 tip_clearance: float = 0.0):  # fmt: skip
        super().__init__(ell_max, delta_min, horizon=1, gamma=1.0, tip_clearance=tip_clearance)
        self.ell_fraction, self.goal_height_fraction = float(ell_fraction), float(goal_height_fraction)

    def solve(self, state, goal, model, rng, previous=None) -> PlanResult:
        self._box(state, goal)
        action = heuristic_actions(
            state.lwh.reshape(1, 3), goal.h, self.ell_max, self.delta_min, self.ell_fraction,
            self.goal_height_fraction, self.tip_clearance,
        )[0]  # fmt: skip
        return self._single_action_result(state, goal, model, action)
