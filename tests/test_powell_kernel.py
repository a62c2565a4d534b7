"""Powell's compiled path (planning/powell_kernel.py) against scipy's Powell: the same plans, bit for
bit, on polynomial models of any degree and their stiffness blends; scipy wherever the kernel cannot
follow it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dough_cli.dynamics import BlendedDynamics, PolynomialDynamics
from dough_cli.errors import ConfigError
from dough_cli.geometry import goal_state
from dough_cli.planning import PowellPlanner
from dough_cli.planning import powell_kernel as pk
from dough_cli.planning.powell import SequenceCost
from dough_cli.types import DoughState

ELL_MAX, DELTA_MIN, TIP = 0.0875, 0.005, 0.004
VOLUME = math.pi / 6 * 0.045**3


def fitted(degree: int, seed: int, growth: float = 5.0) -> PolynomialDynamics:
    """A polynomial fitted to noisy rolls of a log that lengthens by growth ell delta at constant volume."""
    rng = np.random.default_rng(seed)
    n = 400
    states = np.column_stack(
        [rng.uniform(0.04, 0.2, n), rng.uniform(0.015, 0.05, n), rng.uniform(0.01, 0.04, n)]
    )
    actions = np.column_stack([rng.uniform(0.02, ELL_MAX, n), rng.uniform(DELTA_MIN, 0.03, n)])
    grown = states[:, 0] + growth * actions[:, 0] * actions[:, 1]
    shrink = np.sqrt(states[:, 0] / grown)
    nxt = np.column_stack([grown, states[:, 1] * shrink, states[:, 2] * shrink])
    nxt = nxt * (1.0 + rng.normal(0.0, 0.02, nxt.shape))
    return PolynomialDynamics(degree).fit(states, actions, nxt)


MODELS = {
    "poly2": fitted(2, 0),
    "poly3": fitted(3, 1),
    "blend": BlendedDynamics(fitted(2, 2), fitted(2, 3, growth=2.0), 0.37),
}


def same(a, b) -> bool:
    """Two PlanResults alike in every field, NaN included (repr keeps every bit of a float)."""
    return (
        repr(a.actions) == repr(b.actions)
        and repr(a.objective) == repr(b.objective)
        and repr(a.initial_objective) == repr(b.initial_objective)
        and a.evaluations == b.evaluations
        and repr(a.info) == repr(b.info)
        and np.array_equal(a.predicted, b.predicted, equal_nan=True)
    )


def states_and_goals(seed: int, count: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        l = rng.uniform(0.04, 0.14)
        w = rng.uniform(0.02, min(l, 0.05))
        h = rng.uniform(0.012, w)
        yield DoughState(l=l, w=w, h=h, x_h=0.0, y_h=0.0), goal_state(rng.uniform(0.05, 0.26), VOLUME)


def both_paths(planner, state, goal, model, previous=None):
    with pk.plan_path("scipy"):
        reference = planner.solve(state, goal, model, np.random.default_rng(0), previous)
    with pk.plan_path("compiled"):
        compiled = planner.solve(state, goal, model, np.random.default_rng(0), previous)
    return reference, compiled


@pytest.fixture
def kernel_runs(monkeypatch):
    """How many plans the kernel itself made (not handed back to scipy)."""
    runs = []
    kernel = pk.minimize_powell

    def counted(*args, **kwargs):
        result = kernel(*args, **kwargs)
        runs.append(result[4] != pk.FALLBACK)
        return result

    monkeypatch.setattr(pk, "minimize_powell", counted)
    return runs


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("horizon", [1, 5, 10])
def test_compiled_powell_plans_exactly_as_scipy(name, horizon, kernel_runs):
    model = MODELS[name]
    planner = PowellPlanner(ELL_MAX, DELTA_MIN, horizon=horizon, gamma=0.9, tip_clearance=TIP)
    previous = None
    for k, (state, goal) in enumerate(states_and_goals(horizon, 12)):
        reference, compiled = both_paths(planner, state, goal, model, previous)
        assert same(reference, compiled), (name, horizon, k, reference.info, compiled.info)
        previous = list(compiled.actions) if k % 2 else None  # the warm start too
    assert len(kernel_runs) == 12 and all(kernel_runs)


def test_the_compiled_cost_is_sequence_cost_bit_for_bit():
    """Inside and outside the unit box (the clipping), on every model kind: == on floats, not approx.
    Many sequences: d * d for Python's d ** 2 changes about one cost in 4000 (a last bit that the
    sum of the three squares mostly rounds away)."""
    rng = np.random.default_rng(5)
    z, out = np.empty(5), np.empty(3)
    for model in MODELS.values():
        planner = PowellPlanner(ELL_MAX, DELTA_MIN, horizon=10, gamma=0.9, tip_clearance=TIP)
        packed = pk.pack_model(model)
        for state, goal in states_and_goals(7, 40):
            cost = SequenceCost(model, state, goal, planner)
            problem = pk.problem_for(cost)
            for _ in range(200):
                u = rng.uniform(-0.2, 1.2, 20)
                fresh = SequenceCost(model, state, goal, planner)
                assert pk._sequence_cost(u, problem, packed, z, out) == fresh(u)


def test_iteration_limits_and_models_that_run_past_any_float_end_as_in_scipy():
    state, goal = next(states_and_goals(3, 1))
    for maxiter in (1, 2):
        planner = PowellPlanner(ELL_MAX, DELTA_MIN, horizon=5, tip_clearance=TIP, maxiter=maxiter)
        reference, compiled = both_paths(planner, state, goal, MODELS["poly2"])
        assert same(reference, compiled)
        assert compiled.info["message"] == "Maximum number of iterations has been exceeded."
    wild = fitted(2, 4)
    wild.coef_ = wild.coef_ * 1e150  # squares of its predictions overflow: the cost's OverflowError branch
    wild._scalar = None
    planner = PowellPlanner(ELL_MAX, DELTA_MIN, horizon=4, tip_clearance=TIP, start="centre")
    with np.errstate(all="ignore"):
        for state, goal in states_and_goals(9, 4):
            reference, compiled = both_paths(planner, state, goal, wild)
            assert same(reference, compiled)


def test_the_kernel_hands_a_plan_back_to_scipy_where_scipy_would_leave_its_path(monkeypatch):
    """The function budget (maxfev) spent: scipy raises inside a line search; the kernel reports
    FALLBACK, and the planner then runs scipy itself, so the plan is scipy's."""
    packed = pk.pack_model(MODELS["poly2"])
    state, goal = next(states_and_goals(11, 1))
    planner = PowellPlanner(ELL_MAX, DELTA_MIN, horizon=5, tip_clearance=TIP)
    cost = SequenceCost(MODELS["poly2"], state, goal, planner)
    problem = pk.problem_for(cost)
    x0 = np.full(10, 0.5)
    assert pk._powell(x0, 1e-2, 1e-4, 10_000, 15, problem, packed)[4] == pk.FALLBACK
    assert pk._powell(x0, 1e-2, 1e-4, 10_000, 10_000, problem, packed)[4] == 0
    calls = []

    def handed_back(*args, **kwargs):
        calls.append(1)
        return x0, 0.0, 0, 0, pk.FALLBACK

    monkeypatch.setattr(pk, "minimize_powell", handed_back)
    with pk.plan_path("compiled"):
        fallen_back = planner.solve(state, goal, MODELS["poly2"], np.random.default_rng(0))
    with pk.plan_path("scipy"):
        reference = planner.solve(state, goal, MODELS["poly2"], np.random.default_rng(0))
    assert calls and same(reference, fallen_back)


def test_models_without_a_compiled_form_plan_through_scipy():
    class Doubling:
        def predict(self, states, actions):
            return np.asarray(states, dtype=float) * 1.01

    assert pk.pack_model(Doubling()) is None
    assert pk.pack_model(BlendedDynamics(MODELS["poly2"], MODELS["poly3"], 0.5)) is None  # two degrees
    assert pk.pack_model(BlendedDynamics(MODELS["poly2"], Doubling(), 0.5)) is None
    assert pk.pack_model(PolynomialDynamics(2)) is None  # not fitted
    state, goal = next(states_and_goals(13, 1))
    planner = PowellPlanner(ELL_MAX, DELTA_MIN, horizon=3, tip_clearance=TIP)
    reference, compiled = both_paths(planner, state, goal, Doubling())
    assert same(reference, compiled)


def test_the_plan_path_switch(monkeypatch):
    monkeypatch.delenv(pk.ENV_VAR, raising=False)
    assert pk.plan_mode() == "compiled"
    monkeypatch.setenv(pk.ENV_VAR, "scipy")
    assert pk.plan_mode() == "scipy"
    with pk.plan_path("compiled"):
        assert pk.plan_mode() == "compiled"
    assert pk.plan_mode() == "scipy"
    monkeypatch.setenv(pk.ENV_VAR, "fortran")
    with pytest.raises(ConfigError, match=pk.ENV_VAR):
        pk.plan_mode()
    with pytest.raises(ValueError):
        pk.plan_path("fortran").__enter__()
