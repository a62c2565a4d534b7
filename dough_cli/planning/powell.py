"""Numerical optimisation of the whole H-step sequence with Powell's method (paper Sec. IV-F-2).

The 2H variables are normalised per step: u in [0, 1] maps to [lo, hi] of the box of the state the
model predicts before that step, so every point scipy tries is a feasible sequence and the bounds
(0, 1) are the same for every variable. Powell's method uses no randomness; the plan is
deterministic given the state, the goal, the model and the warm start.

Start (docs/method.md): the previous step's plan shifted by one (its last action repeated) when
one is given and `warm_start` is on; otherwise the heuristic sequence (the paper's fixed policy,
rolled forward through the model) or, with start="centre", the middle of every box.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from ..dynamics import one_step
from ..errors import ConfigError
from ..types import RollAction
from .base import (
    MIN_DIMENSION,
    BasePlanner,
    PlanResult,
    project_states,
    shift_plan,
    to_actions,
)
from .heuristic import heuristic_actions


def roll_on(
    step, state: tuple[float, float, float], u, ell_max: float, delta_min: float, tip_clearance: float = 0.0
) -> list[tuple[float, float, float]]:
    """`rollout(..., normalised=True)` of one sequence in Python floats, for Powell, which evaluates
    one sequence at a time: the H states after the actions u (2H numbers in [0, 1], (ell, delta) of
    each step in turn) from `state` (l, w, h), through `step`, the model's `one_step`. Same bounds,
    clipping and projection as `rollout`; agrees with it to rounding (tests/test_planning.py)."""
    l, w, h = state
    states = []
    # Comparisons, not min()/max() calls: Powell runs this loop millions of times an experiment; the values
    # are the same (ties keep the same number, NaN passes through as before).
    for n in range(0, len(u), 2):
        ell_lo = w if w < ell_max else ell_max
        delta_hi = h - tip_clearance
        if delta_hi < delta_min:
            delta_hi = delta_min
        a, b = u[n], u[n + 1]
        a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
        b = 0.0 if b < 0.0 else (1.0 if b > 1.0 else b)
        l, w, h = step((l, w, h), (ell_lo + a * (ell_max - ell_lo), delta_min + b * (delta_hi - delta_min)))
        if l < MIN_DIMENSION:
            l = MIN_DIMENSION
        if w < MIN_DIMENSION:
            w = MIN_DIMENSION
        if h < MIN_DIMENSION:
            h = MIN_DIMENSION
        if w > l:
            l, w = w, l
        states.append((l, w, h))
    return states


class SequenceCost:
    """-J of a normalised 2H-vector (Powell minimises), rolled out in Python floats (`roll_on`).

    A line search along one step's coordinates leaves every earlier step as it was, so each call
    rolls on from the first step whose (ell, delta) changed since the previous call, and the
    discounted sum goes on from its value after the last unchanged step. The operations and their
    order are those of rolling and summing the whole vector, so the numbers are too, bit for bit:
    a call returns what a fresh SequenceCost returns for the same vector (tests/test_planning.py)."""

    def __init__(self, model, state, goal, planner: BasePlanner):
        self.planner = planner
        self.start = tuple(state.lwh.tolist())
        self.goal = tuple(goal.lwh.tolist())
        self.evaluations = 0
        self._step = one_step(model)
        self._weights = [1.0]  # gamma^n, multiplied up step by step
        for _ in range(planner.horizon - 1):
            self._weights.append(self._weights[-1] * planner.gamma)
        self.discount = tuple(self._weights)
        self._u: list[float] = []
        self._states: list[tuple[float, float, float]] = []
        self._sums: list[float] = []  # the discounted sum after each step

    def __call__(self, x: np.ndarray) -> float:
        self.evaluations += 1
        u = np.asarray(x, dtype=float).tolist()
        old, n, known = self._u, 0, len(self._states)
        while n < known and u[2 * n] == old[2 * n] and u[2 * n + 1] == old[2 * n + 1]:
            n += 1
        p = self.planner
        start = self._states[n - 1] if n else self.start
        tail = roll_on(self._step, start, u[2 * n :], p.ell_max, p.delta_min, p.tip_clearance)
        states = self._states[:n] + tail
        sums = self._sums[:n]
        total = sums[-1] if n else 0.0
        gl, gw, gh = self.goal
        for i in range(n, len(states)):
            l, w, h = states[i]
            try:
                total -= self._weights[i] * math.sqrt((l - gl) ** 2 + (w - gw) ** 2 + (h - gh) ** 2)
            except OverflowError:  # a refitted model ran away past any float: as far as can be
                total = -math.inf if self._weights[i] else total
            sums.append(total)
        self._u, self._states, self._sums = u, states, sums
        return -total


def _compiled_powell(model, cost: SequenceCost, x0: np.ndarray, options: dict):
    """scipy's Powell on `cost`, run by powell_kernel (the same plan, bit for bit), as an
    OptimizeResult; None where it is switched off, the model has no compiled form, or the kernel
    hands the plan back to scipy."""
    from . import powell_kernel

    if powell_kernel.plan_mode() != "compiled":
        return None
    packed = powell_kernel.pack_model(model)
    if packed is None:
        return None
    x, fun, nit, nfev, status = powell_kernel.minimize_powell(
        x0, packed, powell_kernel.problem_for(cost), options["xtol"], options["ftol"], options.get("maxiter")
    )
    if status == powell_kernel.FALLBACK:
        return None
    from scipy.optimize import OptimizeResult

    message = powell_kernel.MESSAGES[status]
    return OptimizeResult(x=x, fun=float(fun), nit=int(nit), message=message, nfev_compiled=nfev)


class PowellPlanner(BasePlanner):
    name = "powell"

    def __init__(
        self,
        ell_max: float,
        delta_min: float,
        horizon: int = 10,
        gamma: float = 0.9,
        start: Literal["heuristic", "centre"] = "heuristic",
        warm_start: bool = True,
        xtol: float = 1e-2,
        ftol: float = 1e-4,
        maxiter: int | None = None,
        tip_clearance: float = 0.0,
    ):
        super().__init__(ell_max, delta_min, horizon, gamma, tip_clearance)
        if start not in ("heuristic", "centre"):
            raise ConfigError(f"powell: start = {start!r}; use heuristic or centre")
        if xtol <= 0 or ftol <= 0:
            raise ConfigError(f"powell: xtol = {xtol} and ftol = {ftol} must be positive")
        if maxiter is not None and maxiter < 1:
            raise ConfigError(f"powell: maxiter = {maxiter} must be at least 1 (or null for scipy's default)")
        self.start = start
        self.warm_start = bool(warm_start)
        self.xtol = float(xtol)
        self.ftol = float(ftol)
        self.maxiter = maxiter

    def _to_unit(self, model, state, sequence: np.ndarray) -> np.ndarray:
        """(H, 2) metres -> (H, 2) in [0, 1] of each predicted state's box, rolling `sequence` forward."""
        actions, states = self._rollout(model, state, sequence[None])
        lo, hi = self._bounds(np.concatenate([state.lwh.reshape(1, 3), states[0, :-1]]))
        width = hi - lo
        # a collapsed box (width 0) has one action; any u maps onto it, so take the middle.
        return np.where(width > 0, (actions[0] - lo) / np.where(width > 0, width, 1.0), 0.5)

    def _heuristic_sequence(self, model, state, goal) -> np.ndarray:
        s = state.lwh.reshape(1, 3)
        seq = np.empty((self.horizon, 2))
        for n in range(self.horizon):
            seq[n] = heuristic_actions(
                s, goal.h, self.ell_max, self.delta_min, tip_clearance=self.tip_clearance
            )[0]
            s = project_states(model.predict(s, seq[n].reshape(1, 2)))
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
        self._box(state)
        x0, start = self.initial_point(state, goal, model, previous)
        shape = (1, self.horizon, 2)
        cost = SequenceCost(model, state, goal, self)

        initial_objective = -cost(x0.ravel())
        options = {"xtol": self.xtol, "ftol": self.ftol}
        if self.maxiter is not None:
            options["maxiter"] = self.maxiter
        from scipy.optimize import OptimizeResult, minimize  # slow to import; others do without

        finite = math.isfinite(initial_objective)
        compiled = _compiled_powell(model, cost, x0.ravel(), options) if finite else None
        if compiled is not None:
            res = compiled
        elif finite:
            res = minimize(cost, x0.ravel(), method="Powell", bounds=[(0.0, 1.0)] * x0.size, options=options)
        else:  # the model runs away from the start on: nothing to search, the start is the plan
            res = OptimizeResult(x=x0.ravel(), nit=0, message="the model diverges", fun=-initial_objective)
        x = np.clip(res.x, 0.0, 1.0)
        # Powell returns its best point; keep the start if rounding ever made it worse.
        if -cost(x) < initial_objective:
            x = x0.ravel()
        actions, states = self._rollout(model, state, x.reshape(shape), normalised=True)
        objective = float(self._objective(states, goal)[0])
        evaluations = cost.evaluations + int(getattr(res, "nfev_compiled", 0))
        info = {
            "start": start, "iterations": int(res.nit), "message": str(res.message),
            "optimiser_objective": -float(res.fun),  # what the cost function said at res.x
        }  # fmt: skip
        return PlanResult(to_actions(actions[0]), states[0], objective, initial_objective, evaluations, info)
