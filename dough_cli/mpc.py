"""The MPC loop (paper Sec. IV-F): observe -> featurize -> plan -> execute the first action -> record,
refitting the model every T steps on the offline data plus this episode's, the latter weighted."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .backends.base import Backend, roll_motion, state_bounds
from .config import ActionBounds, WorkspaceConfig
from .config.planning import RollConfig
from .dynamics import Predictor
from .errors import PerceptionError, SafetyError
from .planning import BasePlanner, goal_distance, goal_reached, overshot
from .training import TrainingSet, fit_model
from .types import DepthFrame, DoughState, EpisodeResult, RollAction, Transition

REASONS = ("reached", "overshot", "no_action", "left_workspace", "unsafe", "lost_from_view", "step_cap")

# A degree-2 model of 5 inputs has 20 features and an intercept per output.
MIN_REFIT_ROWS = 21


@dataclass(frozen=True)
class StepRecord:
    """One executed step: the state it started from, what was done, and what came of it."""

    step: int
    transition: Transition
    distance_before: float
    distance_after: float
    plan_time_s: float
    refit_after: bool


@dataclass
class Episode:
    steps: list[StepRecord]
    result: EpisodeResult
    first_frame: DepthFrame
    last_frame: DepthFrame
    final_model: Predictor | None = None
    refits: int = 0


def refit(
    offline: TrainingSet | None,
    on_policy: list[Transition],
    weight: float,
    degree: int = 2,
    offline_weight: np.ndarray | None = None,
):
    """Fit a fresh model on offline rows (weight 1, or `offline_weight`) and on-policy rows (weight
    `weight`); None when the rows cannot determine a degree-2 model."""
    on = TrainingSet(
        states=np.array([t.state.lwh for t in on_policy]).reshape(-1, 3),
        actions=np.array([t.action.as_array() for t in on_policy]).reshape(-1, 2),
        next_states=np.array([t.next_state.lwh for t in on_policy]).reshape(-1, 3),
        groups=np.array(["on-policy"] * len(on_policy), dtype=object),
        steps=np.arange(len(on_policy)),
    )
    data = on if offline is None else offline.concat(on)
    if len(data) < MIN_REFIT_ROWS:
        return None
    n_off = 0 if offline is None else len(offline)
    off_w = np.ones(n_off) if offline_weight is None else np.asarray(offline_weight, float)
    weights = np.concatenate([off_w, np.full(len(on), float(weight))])
    return fit_model(data, degree, weights)


def run_episode(
    backend: Backend,
    planner: BasePlanner,
    model: Predictor | None,
    goal: DoughState,
    cfg: RollConfig,
    bounds: ActionBounds,
    workspace: WorkspaceConfig,
    *,
    seed: int,
    perceive: Callable[[DepthFrame], DoughState],
    offline: TrainingSet | None = None,
    offline_weight: np.ndarray | None = None,
    on_step: Callable[[StepRecord], None] | None = None,
) -> Episode:
    """Roll one fresh dough towards `goal` and return every step and the outcome.

    The episode ends with `result.reason` one of REASONS: reached (distance < epsilon), or failed:
    overshot (past the goal length; rolling only lengthens), no_action (`state_bounds` allows no roll),
    left_workspace (the highest point, where the hand must press, is out of its reach), unsafe (the
    backend's safety check refused the roll; nothing moved), lost_from_view (perception found no
    dough), step_cap (max_steps).
    """
    backend_seed, plan_seed = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(plan_seed)
    first = backend.reset(int(backend_seed.generate_state(1)[0]))
    frame = first
    state = perceive(frame)
    steps: list[StepRecord] = []
    on_policy: list[Transition] = []
    plan_times: list[float] = []
    previous: list[RollAction] | None = None
    refits, reason, detail = 0, "", ""
    current = model
    while True:
        distance = float(goal_distance(state.lwh, goal.lwh))
        if goal_reached(state, goal, cfg.epsilon):
            reason = "reached"
            break
        if cfg.stop_on_overshoot and overshot(state, goal, cfg.epsilon):
            reason = "overshot"  # longer than the goal, and rolling only lengthens
            break
        if len(steps) >= cfg.max_steps:
            reason = "step_cap"
            break
        if not state_bounds(state, bounds).feasible:
            reason = "no_action"  # w > ell_max or too thin to press: the dough became a slab
            break
        if not workspace.contains(state.x_h, state.y_h):
            reason = "left_workspace"  # a long log's highest point can lie past the arm's reach
            detail = (
                f"the highest point ({state.x_h:.3f}, {state.y_h:.3f}) m is outside the workspace "
                f"{workspace.describe()}; re-centre the dough"
            )
            break
        t0 = time.perf_counter()
        plan = planner.plan(state, goal, current, rng, previous)
        plan_times.append(time.perf_counter() - t0)
        action = plan[0]
        alpha = int(rng.choice((-1, 1)))
        motion = roll_motion(state, action, alpha, bounds, workspace)
        t_start = frame.timestamp
        try:
            frame = backend.execute(motion)
        except SafetyError as refused:
            reason, detail = "unsafe", str(refused)  # e.g. the roll's travel leaves the workspace
            break
        try:
            next_state = perceive(frame)
        except PerceptionError:
            reason = "lost_from_view"
            break
        transition = Transition(state, action, alpha, next_state, t_start, frame.timestamp)
        on_policy.append(transition)
        previous = plan
        refit_now = cfg.refit and len(on_policy) % cfg.refit_every == 0
        if refit_now:
            fitted = refit(offline, on_policy, cfg.on_policy_weight, offline_weight=offline_weight)
            if fitted is not None:
                current, refits = fitted, refits + 1
        record = StepRecord(
            step=len(steps),
            transition=transition,
            distance_before=distance,
            distance_after=float(goal_distance(next_state.lwh, goal.lwh)),
            plan_time_s=plan_times[-1],
            refit_after=refit_now,
        )
        steps.append(record)
        if on_step is not None:
            on_step(record)
        state = next_state
    result = EpisodeResult(
        steps=len(steps),
        reached=reason == "reached",
        final_state=state,
        goal=goal,
        final_distance=float(goal_distance(state.lwh, goal.lwh)),
        plan_times_s=tuple(plan_times),
        reason=reason,
        detail=detail,
    )
    return Episode(steps, result, first, frame, current, refits)
