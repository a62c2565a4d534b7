"""What every planner shares: the action box a state allows, the vectorised model rollout whose bounds
follow the predicted state, and the paper's discounted objective (eq. 3.1).

Objective, as scored here: J = sum_{n=0}^{H-1} gamma^n r(s_{t+n+1}), r(s) = -||(l, w, h) - goal||,
where s_{t+n+1} is the state the model predicts after the n-th planned action. The paper writes
r(s_{t+n}, a_{t+n}); scoring the state an action leads to is the reading under which the first
action matters at all (r(s_t) is the same for every plan).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ..dynamics import Predictor
from ..errors import ActionError, ConfigError
from ..types import ActionBoundsBox, DoughState, RollAction

# Predicted sizes are clipped to at least this (m): a model extrapolating past its data can predict a
# negative width, and the bounds ell >= w, delta <= h - tip_clearance would then mean nothing.
MIN_DIMENSION = 1e-4


def action_box(
    state: DoughState, ell_max: float, delta_min: float, tip_clearance: float = 0.0
) -> ActionBoundsBox:
    """The action box `state` allows: ell in [w, ell_max], delta in [delta_min, h - tip_clearance] (m).

    tip_clearance = 0 is the paper's delta <= h, which lets the fingertips reach the table; the
    configured rig keeps them `ActionBounds.tip_clearance` above it (docs/method.md). Pure, so
    backends (which check executed actions) and planners (which choose them) share it."""
    return ActionBoundsBox(
        ell_lo=state.w, ell_hi=ell_max, delta_lo=delta_min, delta_hi=state.h - tip_clearance
    )


def feasible_box(
    state: DoughState, ell_max: float, delta_min: float, tip_clearance: float = 0.0
) -> ActionBoundsBox:
    """`action_box`, or ActionError when the state allows no roll (w > ell_max or h - tip_clearance
    < delta_min)."""
    box = action_box(state, ell_max, delta_min, tip_clearance)
    if not box.feasible:
        top = "h" if tip_clearance == 0 else f"h - {tip_clearance * 1e3:.1f} mm"
        raise ActionError(
            f"no roll is allowed in this state: w = {state.w * 1e3:.1f} mm, h = {state.h * 1e3:.1f} mm, but "
            f"ell must lie in [w, {ell_max * 1e3:.1f} mm] and delta in [{delta_min * 1e3:.1f} mm, {top}]; "
            "restart the dough"
        )
    return box


def predicted_bounds(
    states: np.ndarray, ell_max: float, delta_min: float, tip_clearance: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """lo, hi of shape (K, 2) for predicted states (K, 3): ell in [w, ell_max], delta in
    [delta_min, h - tip_clearance].

    A predicted state can fall outside what the real dough allows (w > ell_max, h < delta_min); there
    the box collapses onto the nearest feasible edge instead of failing, because the prediction is a
    guess and only the observed state decides whether a roll is possible."""
    lo = np.empty((states.shape[0], 2))
    hi = np.empty((states.shape[0], 2))
    lo[:, 0] = np.minimum(states[:, 1], ell_max)
    hi[:, 0] = ell_max
    lo[:, 1] = delta_min
    hi[:, 1] = np.maximum(states[:, 2] - tip_clearance, delta_min)
    return lo, hi


def project_states(states: np.ndarray) -> np.ndarray:
    """Keep predicted states physical: sizes >= MIN_DIMENSION and l >= w, as perception reports them
    (l and w are the long and short side of the bounding rectangle). Shape (K, 3) -> (K, 3)."""
    s = np.maximum(states, MIN_DIMENSION)
    longer = np.maximum(s[:, 0], s[:, 1])
    s[:, 1] = np.minimum(s[:, 0], s[:, 1])
    s[:, 0] = longer
    return s


def rollout(
    model: Predictor,
    state: np.ndarray,
    raw: np.ndarray,
    ell_max: float,
    delta_min: float,
    normalised: bool = False,
    tip_clearance: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Roll K candidate sequences of H actions through the model from one state, vectorised over K.

    state: (3,) observed (l, w, h) in metres. raw: (K, H, 2) actions, in metres (clipped to each
    predicted state's box) or, with `normalised`, in [0, 1] per step (0 = the box's low edge, 1 =
    its high edge). Returns the executed actions (K, H, 2) in metres and the states after each
    action (K, H, 3) in metres. Step n's box comes from the state predicted after step n - 1.
    """
    raw = np.asarray(raw, dtype=float)
    k, horizon, _ = raw.shape
    s = np.broadcast_to(np.asarray(state, dtype=float), (k, 3)).copy()
    actions = np.empty((k, horizon, 2))
    states = np.empty((k, horizon, 3))
    for n in range(horizon):
        lo, hi = predicted_bounds(s, ell_max, delta_min, tip_clearance)
        if normalised:
            a = lo + np.clip(raw[:, n], 0.0, 1.0) * (hi - lo)
        else:
            a = np.clip(raw[:, n], lo, hi)
        s = project_states(model.predict(s, a))
        actions[:, n] = a
        states[:, n] = s
    return actions, states


def goal_distance(states: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Euclidean distance (m) over (l, w, h): states (..., 3) or (..., 5), goal (3,) -> shape (...)."""
    s = np.asarray(states, dtype=float)[..., :3]
    return np.linalg.norm(s - np.asarray(goal, dtype=float)[:3], axis=-1)


def goal_reached(state: DoughState, goal: DoughState, epsilon: float) -> bool:
    """The paper's stopping rule: ||(l, w, h) - goal|| < epsilon."""
    return bool(goal_distance(state.lwh, goal.lwh) < epsilon)


def overshot(state: DoughState, goal: DoughState, epsilon: float) -> bool:
    """True once l > goal l + epsilon: rolling only lengthens, so the goal can no longer be reached."""
    return state.l > goal.l + epsilon


def discounted_objective(states: np.ndarray, goal: np.ndarray, gamma: float) -> np.ndarray:
    """J (K,) = -sum_n gamma^n ||s_{t+n+1} - goal|| for predicted states (K, H, 3), in metres (higher is
    better)."""
    horizon = states.shape[1]
    weights = gamma ** np.arange(horizon)
    return -(goal_distance(states, goal) @ weights)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A plan and what the planner knows about it.

    actions: the planned sequence (the first is executed). predicted: (len(actions), 3) states the
    model predicts after each action (NaN without a model). objective: J of the plan.
    initial_objective: J where the planner started, so a test can check the optimiser improved on it:
    CEM, the mean J of its first K samples (drawn around the box centre, or around the shifted
    previous plan when warm-started); Powell, J of its start point (info["start"]: the shifted
    previous plan, the heuristic sequence or the box centre); random and heuristic, their action's J.
    evaluations: sequences rolled through the model. info: the planner's own diagnostics.
    """

    actions: tuple[RollAction, ...]
    predicted: np.ndarray
    objective: float
    initial_objective: float
    evaluations: int
    info: dict = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """plan(state, goal, model, rng) -> actions, the first to execute. `previous` is the plan returned
    at the previous step (planners that warm-start use it; others ignore it)."""

    name: str

    def plan(
        self,
        state: DoughState,
        goal: DoughState,
        model: Predictor | None,
        rng: np.random.Generator,
        previous: list[RollAction] | None = None,
    ) -> list[RollAction]: ...

    def solve(
        self,
        state: DoughState,
        goal: DoughState,
        model: Predictor | None,
        rng: np.random.Generator,
        previous: list[RollAction] | None = None,
    ) -> PlanResult: ...


class BasePlanner(ABC):
    """Shared plumbing: the global bounds, the horizon and discount, and plan() = solve().actions."""

    name = "base"
    needs_model = True

    def __init__(
        self,
        ell_max: float,
        delta_min: float,
        horizon: int = 1,
        gamma: float = 1.0,
        tip_clearance: float = 0.0,
    ):
        if not (ell_max > 0 and 0 < delta_min < ell_max):
            raise ConfigError(f"action bounds: need 0 < delta_min < ell_max, got {delta_min}, {ell_max}")
        if not 0.0 <= tip_clearance < ell_max:
            raise ConfigError(f"action bounds: tip_clearance = {tip_clearance} must lie in [0, ell_max)")
        if horizon < 1:
            raise ConfigError(f"planning horizon H = {horizon} must be at least 1")
        if not 0.0 <= gamma <= 1.0:
            raise ConfigError(f"discount gamma = {gamma} must lie in [0, 1]")
        self.ell_max = float(ell_max)
        self.delta_min = float(delta_min)
        self.horizon = int(horizon)
        self.gamma = float(gamma)
        self.tip_clearance = float(tip_clearance)

    def plan(self, state, goal, model, rng, previous=None) -> list[RollAction]:
        return list(self.solve(state, goal, model, rng, previous).actions)

    @abstractmethod
    def solve(self, state, goal, model, rng, previous=None) -> PlanResult:
        """The plan and its diagnostics; see PlanResult."""

    def _require_model(self, model: Predictor | None) -> Predictor:
        if model is None:
            raise ConfigError(f"planner {self.name} needs a dynamics model; pass one (--model FILE.json)")
        return model

    def _box(self, state: DoughState) -> ActionBoundsBox:
        """The state's action box, or ActionError when it allows no roll."""
        return feasible_box(state, self.ell_max, self.delta_min, self.tip_clearance)

    def _bounds(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """lo, hi (K, 2) of predicted states (K, 3)."""
        return predicted_bounds(states, self.ell_max, self.delta_min, self.tip_clearance)

    def _rollout(self, model, state: DoughState, raw: np.ndarray, normalised: bool = False):
        return rollout(
            model, state.lwh, raw, self.ell_max, self.delta_min, normalised=normalised,
            tip_clearance=self.tip_clearance,
        )  # fmt: skip

    def _objective(self, states: np.ndarray, goal: DoughState) -> np.ndarray:
        return discounted_objective(states, goal.lwh, self.gamma)

    def _single_action_result(
        self, state: DoughState, goal: DoughState, model: Predictor | None, action: np.ndarray
    ) -> PlanResult:
        """PlanResult for a one-action plan (random, heuristic): scored by the model when there is one."""
        act = RollAction(ell=float(action[0]), delta=float(action[1]))
        if model is None:
            predicted = np.full((1, 3), np.nan)
            objective = float("nan")
        else:
            _, states = self._rollout(model, state, action.reshape(1, 1, 2))
            predicted = states[0]
            objective = float(self._objective(states, goal)[0])
        return PlanResult((act,), predicted, objective, objective, 0 if model is None else 1)


def shift_plan(previous: list[RollAction], horizon: int) -> np.ndarray:
    """(horizon, 2) metres: the previous plan without its executed first action, padded with its last
    action (the plan beyond it is unknown; carrying on is the guess) or cut to `horizon`."""
    prev = np.array([a.as_array() for a in previous], dtype=float).reshape(-1, 2)
    shifted = prev[1:] if len(prev) > 1 else prev
    pad = np.repeat(shifted[-1:], max(0, horizon - len(shifted)), axis=0)
    return np.concatenate([shifted, pad])[:horizon]


def to_actions(seq: np.ndarray) -> tuple[RollAction, ...]:
    """(H, 2) metres -> tuple of RollAction."""
    return tuple(RollAction(ell=float(a[0]), delta=float(a[1])) for a in seq)
