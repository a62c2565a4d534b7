"""Numerical optimisation of the whole H-step sequence with Powell's method (paper Sec. IV-F-2).

The 2H variables are normalised per step: u in [0, 1] maps to [lo, hi] of the box of the state the
model predicts before that step, so every point the optimiser tries is a feasible sequence and the
bounds (0, 1) are the same for every variable. The optimiser is our bounded Powell
(planning/bounded_powell.py) on `rollout.sequence_cost`, compiled for a model with a kernel form
and interpreted for any other; it uses no randomness, so the plan is deterministic given the state,
the goal, the model and the warm start.

Start (docs/method.md): the previous step's plan shifted by one (its last action repeated) when
one is given and `warm_start` is on; otherwise the heuristic sequence (the paper's fixed policy,
rolled forward through the model) or, with start="centre", the middle of every box.
"""

from __future__ import annotations

import math
from typing import Literal

import numba
import numpy as np

from ..compiled import f64, jit, keeps_interrupts
from ..errors import ConfigError
from ..models import kernel
from ..types import RollAction
from . import bounded_powell, rollout
from .base import BasePlanner, PlanResult, shift_plan, to_actions
from .heuristic import heuristic_actions
from .rollout import discount_weights, evaluate, predicted_bounds, sequence_task


@jit(depends=(rollout, bounded_powell, kernel))
def _minimise_compiled(task, x0, xtol, ftol, maxiter):
    return bounded_powell.minimise(task, x0, xtol, ftol, maxiter)


@keeps_interrupts
def minimise_sequence(task: tuple, x0: np.ndarray, xtol: float, ftol: float, maxiter: int):
    """Powell on the sequence cost of `task` from x0: (x, cost, sweeps, evaluations, converged),
    compiled where the task holds a kernel form."""
    x0 = f64(x0)
    # With numba's JIT off, no overload of bounded_powell.objective is used: the task is not callable.
    if isinstance(task[0], tuple) and not numba.config.DISABLE_JIT:
        return _minimise_compiled(task, x0, float(xtol), float(ftol), int(maxiter))
    return bounded_powell.minimise(lambda u: rollout.sequence_cost(task, u), x0, xtol, ftol, maxiter)


class PowellPlanner(BasePlanner):
    name = "powell"

    def __init__(self, ell_max: float, delta_min: float, horizon: int = 10, gamma: float = 0.9,
                 start: Literal["heuristic", "centre"] = "heuristic", warm_start: bool = True,
                 xtol: float = 1e-2, ftol: float = 1e-4, maxiter: int | None = None,
                 tip_clearance: float = 0.0):  # fmt: skip
        super().__init__(ell_max, delta_min, horizon, gamma, tip_clearance)
        if start not in ("heuristic", "centre"):
            raise ConfigError(f"powell: start = {start!r}; use heuristic or centre")
        if xtol <= 0 or ftol <= 0:
            raise ConfigError(f"powell: xtol = {xtol} and ftol = {ftol} must be positive")
        if maxiter is not None and maxiter < 1:
            raise ConfigError(f"powell: maxiter = {maxiter} must be at least 1 (or null for 1000 x 2H)")
        self.start, self.warm_start, self.maxiter = start, bool(warm_start), maxiter
        self.xtol, self.ftol = float(xtol), float(ftol)

    def _to_unit(self, model, state, sequence: np.ndarray) -> np.ndarray:
        """(H, 2) metres -> (H, 2) in [0, 1] of each predicted state's box, rolling `sequence` forward."""
        actions, states = self._rollout(model, state.lwh, sequence[None])
        before = np.concatenate([state.lwh.reshape(1, 3), states[0, :-1]])
        lo, hi = predicted_bounds(before, self.ell_max, self.delta_min, self.tip_clearance)
        width = hi - lo
        # a collapsed box (width 0) has one action; any u maps onto it, so take the middle.
        return np.where(width > 0, (actions[0] - lo) / np.where(width > 0, width, 1.0), 0.5)

    def _heuristic_sequence(self, model, state, goal) -> np.ndarray:
        """The heuristic's action at each state the model predicts it leads to."""
        s = state.lwh
        seq = np.empty((self.horizon, 2))
        for n in range(self.horizon):
            seq[n] = heuristic_actions(
                s.reshape(1, 3), goal.h, self.ell_max, self.delta_min, tip_clearance=self.tip_clearance
            )[0]
            s = self._rollout(model, s, seq[n].reshape(1, 1, 2))[1][0, 0]
        return seq

    def initial_point(self, state, goal, model, previous: list[RollAction] | None) -> tuple[np.ndarray, str]:
        """(H, 2) start in normalised coordinates, and which start it is."""
        if self.warm_start and previous:
            return self._to_unit(model, state, shift_plan(previous, self.horizon)), "warm"
        if self.start == "heuristic":
            return self._to_unit(model, state, self._heuristic_sequence(model, state, goal)), "heuristic"
        return np.full((self.horizon, 2), 0.5), "centre"

    def solve(self, state, goal, model, rng, previous=None) -> PlanResult:
        model = self._require_model(model)
        self._box(state, goal)
        x0, start = self.initial_point(state, goal, model, previous)
        x0 = x0.ravel()
        task = sequence_task(
            model, state.lwh, goal.lwh, discount_weights(self.gamma, self.horizon), self.ell_max,
            self.delta_min, self.tip_clearance,
        )  # fmt: skip
        initial_objective = -evaluate(task, x0)
        if math.isfinite(initial_objective):
            maxiter = 1000 * x0.size if self.maxiter is None else self.maxiter
            x, cost, sweeps, evaluations, converged = minimise_sequence(
                task, x0, self.xtol, self.ftol, maxiter
            )
            message = "converged" if converged else f"stopped after maxiter = {maxiter} sweeps"
        else:  # the model runs away from the start on: nothing to search, the start is the plan
            x, cost, sweeps, evaluations, message = x0, -initial_objective, 0, 0, "the model diverges"
        actions, states = self._rollout(model, state.lwh, x.reshape(1, self.horizon, 2), normalised=True)
        objective = float(self._objective(states, goal)[0])
        info = {
            "start": start, "iterations": int(sweeps), "message": message,
            "optimiser_objective": -float(cost),  # what the cost function said at x
        }  # fmt: skip
        return PlanResult(
            to_actions(actions[0]), states[0], objective, initial_objective, 1 + evaluations, info
        )
