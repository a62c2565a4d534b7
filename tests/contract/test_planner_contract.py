"""What every planner promises: actions inside the state's bounds, goals reached on a model that
allows them, optimisers that improve on where they started, and the same plan for the same seed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dough_cli.config import ActionBounds
from dough_cli.config.planning import (
    CEMPlannerConfig,
    HeuristicPlannerConfig,
    PowellPlannerConfig,
    RandomPlannerConfig,
    RollConfig,
)
from dough_cli.errors import ActionError, ConfigError
from dough_cli.geometry import goal_state
from dough_cli.planning import (
    Planner,
    action_box,
    discounted_objective,
    goal_distance,
    goal_reached,
    make_planner,
    overshot,
    rollout,
)
from dough_cli.types import DoughState, RollAction

BOUNDS = ActionBounds(ell_max=0.08, delta_min=0.005, tip_clearance=0.005)
EPSILON = 0.005


class VolumeKeepingToy:
    """Known dynamics: the length grows by k * ell * delta; width and height shrink alike so that
    l * w * h stays constant (m). Every goal on the curve w = h = sqrt(l0 w0 h0 / l) is reachable."""

    def __init__(self, k: float = 5.0):
        self.k = k

    def predict(self, states, actions):
        s = np.asarray(states, dtype=float)
        a = np.asarray(actions, dtype=float)
        grown = s[:, 0] + self.k * a[:, 0] * a[:, 1]
        shrink = np.sqrt(s[:, 0] / grown)
        return np.stack([grown, s[:, 1] * shrink, s[:, 2] * shrink], axis=1)

    def step(self, state: DoughState, action: RollAction) -> DoughState:
        nxt = self.predict(state.lwh.reshape(1, 3), action.as_array().reshape(1, 2))[0]
        return DoughState(*nxt, x_h=state.x_h, y_h=state.y_h)


TOY = VolumeKeepingToy()
BALL = DoughState(l=0.04, w=0.04, h=0.04, x_h=0.45, y_h=0.0)


def toy_goal(length: float, start: DoughState = BALL) -> DoughState:
    """The goal cylinder the toy can reach: its volume pi/4 d^2 l matches the toy's invariant l w h."""
    return goal_state(length, math.pi / 4 * start.l * start.w * start.h)


PLANNER_CONFIGS = {
    "random": RandomPlannerConfig(),
    "heuristic": HeuristicPlannerConfig(),
    "cem": CEMPlannerConfig(),
    "powell": PowellPlannerConfig(),
}
MODEL_BASED = ("cem", "powell")


def planner(kind: str, horizon: int = 10, **roll):
    return make_planner(RollConfig(planner=PLANNER_CONFIGS[kind], horizon=horizon, **roll), BOUNDS)


def box_of(state: DoughState):
    return action_box(state, BOUNDS.ell_max, BOUNDS.delta_min, BOUNDS.tip_clearance)


def state_bounds_ok(state: DoughState, action: RollAction) -> bool:
    return box_of(state).contains(action, tol=1e-12)


@pytest.mark.parametrize("kind", list(PLANNER_CONFIGS))
def test_planner_follows_the_protocol(kind):
    p = planner(kind)
    assert isinstance(p, Planner) and p.name == kind
    actions = p.plan(BALL, toy_goal(0.12), TOY, np.random.default_rng(0))
    assert actions and all(isinstance(a, RollAction) for a in actions)
    assert len(actions) == (10 if kind in MODEL_BASED else 1)


states = st.builds(
    lambda w, h, extra: DoughState(l=w + extra, w=w, h=h, x_h=0.45, y_h=0.0),
    w=st.floats(0.006, 0.08),
    h=st.floats(0.0105, 0.05),  # above delta_min + tip_clearance: some roll is allowed
    extra=st.floats(0.0, 0.2),
)


@pytest.mark.parametrize("kind", list(PLANNER_CONFIGS))
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(state=states, goal_length=st.floats(0.06, 0.30), seed=st.integers(0, 2**32 - 1))
def test_every_action_lies_inside_the_bounds_of_the_state_it_is_taken_from(kind, state, goal_length, seed):
    p = planner(kind, horizon=4)
    result = p.solve(state, toy_goal(goal_length), TOY, np.random.default_rng(seed))
    assert state_bounds_ok(state, result.actions[0])
    # later actions of the plan respect the bounds of the state the model predicts before them
    before = [state] + [DoughState(*s, x_h=0.0, y_h=0.0) for s in result.predicted[:-1]]
    for s, a in zip(before, result.actions, strict=True):
        if box_of(s).feasible:
            assert state_bounds_ok(s, a), (s, a)


@pytest.mark.parametrize("kind", list(PLANNER_CONFIGS))
@pytest.mark.parametrize(
    "state",
    [
        DoughState(l=0.09, w=0.085, h=0.02, x_h=0.0, y_h=0.0),  # wider than the band can stretch
        DoughState(l=0.20, w=0.015, h=0.004, x_h=0.0, y_h=0.0),  # flatter than the minimum press
        DoughState(l=0.20, w=0.015, h=0.009, x_h=0.0, y_h=0.0),  # the press would reach the tip clearance
    ],
)
def test_a_state_that_allows_no_roll_raises_action_error(kind, state):
    with pytest.raises(ActionError, match="no roll is allowed"):
        planner(kind).plan(state, toy_goal(0.25), TOY, np.random.default_rng(0))


@pytest.mark.parametrize("kind", MODEL_BASED)
def test_model_based_planners_need_a_model(kind):
    with pytest.raises(ConfigError, match="needs a dynamics model"):
        planner(kind).plan(BALL, toy_goal(0.12), None, np.random.default_rng(0))


@pytest.mark.parametrize("kind", ["random", "heuristic"])
def test_model_free_planners_plan_without_a_model(kind):
    result = planner(kind).solve(BALL, toy_goal(0.12), None, np.random.default_rng(0))
    assert state_bounds_ok(BALL, result.actions[0]) and np.isnan(result.objective)


@pytest.mark.parametrize("kind", MODEL_BASED)
@pytest.mark.parametrize("horizon", [5, 10])
@pytest.mark.parametrize("goal_length", [0.08, 0.15])
def test_model_based_planners_reach_a_goal_the_toy_allows(kind, horizon, goal_length):
    p = planner(kind, horizon=horizon)
    goal = toy_goal(goal_length)
    rng = np.random.default_rng(11)
    state, previous = BALL, None
    # the fastest possible roll at the start adds k * ell_max * h = 16 mm; the goals lie 40-110 mm away
    for _ in range(15):
        previous = p.plan(state, goal, TOY, rng, previous)
        state = TOY.step(state, previous[0])
        assert not overshot(state, goal, EPSILON), f"{kind} rolled past the goal: l = {state.l:.4f} m"
        if goal_reached(state, goal, EPSILON):
            break
    assert goal_reached(state, goal, EPSILON), f"{kind}: distance {goal_distance(state.lwh, goal.lwh):.4f} m"


START_STATES = [BALL, DoughState(l=0.09, w=0.025, h=0.022, x_h=0.45, y_h=0.0)]


def random_sequence_scores(start: DoughState, goal: DoughState, horizon: int, gamma: float) -> np.ndarray:
    """Objectives of 100 sequences drawn uniformly from the state-following boxes (the random sampler
    planning H steps ahead)."""
    unit = np.random.default_rng(6).random((100, horizon, 2))
    _, predicted = rollout(TOY, start.lwh, unit, BOUNDS.ell_max, BOUNDS.delta_min, normalised=True)
    return discounted_objective(predicted, goal.lwh, gamma)


@pytest.mark.parametrize("start", START_STATES)
def test_powell_improves_on_its_start_and_beats_every_random_sequence(start):
    p = planner("powell", horizon=5)
    goal = toy_goal(0.20)
    result = p.solve(start, goal, TOY, np.random.default_rng(5))
    assert result.objective > result.initial_objective
    assert result.objective > random_sequence_scores(start, goal, 5, p.gamma).max()


@pytest.mark.parametrize("start", START_STATES)
def test_cem_mean_improves_on_its_first_sample(start):
    p = planner("cem", horizon=5)
    goal = toy_goal(0.20)
    result = p.solve(start, goal, TOY, np.random.default_rng(5))
    # the executed mean beats the average of the first K samples and of uniform random sequences;
    # from a cold start it need not beat the single best of them (docs/method.md, "execute")
    assert result.objective > result.initial_objective
    assert result.objective > np.median(random_sequence_scores(start, goal, 5, p.gamma))
    assert result.info["best_sample_objective"] >= result.info["best_first_sample_objective"]


@pytest.mark.parametrize("start", START_STATES)
def test_cem_executing_the_best_sample_beats_its_first_sample(start):
    cfg = RollConfig(planner=CEMPlannerConfig(execute="best"), horizon=5)
    result = make_planner(cfg, BOUNDS).solve(start, toy_goal(0.20), TOY, np.random.default_rng(5))
    assert result.objective >= result.info["best_first_sample_objective"]
    info = result.info
    assert result.objective == max(info["best_sample_objective"], info["mean_objective"])


@pytest.mark.parametrize("kind", list(PLANNER_CONFIGS))
def test_the_same_seed_gives_the_same_plan_byte_for_byte(kind):
    goal = toy_goal(0.15)
    state = DoughState(l=0.06, w=0.035, h=0.03, x_h=0.45, y_h=0.0)
    first = planner(kind).plan(state, goal, TOY, np.random.default_rng(123))
    again = planner(kind).plan(state, goal, TOY, np.random.default_rng(123))
    as_bytes = [np.array([a.ell, a.delta]).tobytes() for a in first]
    assert as_bytes == [np.array([a.ell, a.delta]).tobytes() for a in again]


@pytest.mark.parametrize("kind", ["random", "cem"])
def test_sampling_planners_use_the_generator(kind):
    goal = toy_goal(0.15)
    a = planner(kind).plan(BALL, goal, TOY, np.random.default_rng(1))
    b = planner(kind).plan(BALL, goal, TOY, np.random.default_rng(2))
    assert a != b
