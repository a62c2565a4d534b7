"""Action selection: the paper's random sampler and heuristic, and the model-based CEM and Powell.

`make_planner(cfg, bounds)` builds the planner a RollConfig asks for. Planners see states, goals and
a dynamics model, never a backend.
"""

from __future__ import annotations

from ..config.planning import RollConfig
from ..config.rig import ActionBounds
from ..errors import ConfigError
from .base import BasePlanner, Planner, PlanResult, action_box, goal_distance, goal_reached, overshot
from .cem import CEMPlanner
from .heuristic import HeuristicPlanner
from .powell import PowellPlanner
from .random_sampler import RandomPlanner
from .rollout import MIN_DIMENSION, discounted_objective, rollout

PLANNERS: dict[str, type[BasePlanner]] = {
    "random": RandomPlanner,
    "heuristic": HeuristicPlanner,
    "cem": CEMPlanner,
    "powell": PowellPlanner,
}


def warm_up() -> None:
    """Load (or compile) the planners' kernels now, so that the first plan is not the slow one: a
    Powell and a CEM plan on a model with a kernel form, and a Powell plan on a clipped one known
    only by its predict (as a blend of two GPs is: the interpreted rollout calls the compiled box
    and projection on array views, the clip calls the kernel's mixture)."""
    from types import SimpleNamespace

    import numpy as np

    from ..models import BoundedPredictor, PolynomialDynamics
    from ..types import DoughState

    model = PolynomialDynamics(2)  # the identity: the next state is the state
    model.input_mean_, model.input_scale_ = np.full(5, 0.05), np.ones(5)
    model.coef_, model.intercept_ = np.zeros((3, 20)), np.zeros(3)
    state = DoughState(l=0.06, w=0.04, h=0.03, x_h=0.0, y_h=0.0)
    goal = DoughState(l=0.15, w=0.02, h=0.02, x_h=0.0, y_h=0.0)
    rng = np.random.default_rng(0)
    PowellPlanner(0.08, 0.005, horizon=2).solve(state, goal, model, rng)
    CEMPlanner(0.08, 0.005, horizon=2, n_samples=10, n_elites=2).solve(state, goal, model, rng)
    predict_only = SimpleNamespace(predict=BoundedPredictor(model).predict)
    PowellPlanner(0.08, 0.005, horizon=2).solve(state, goal, predict_only, rng)


def planner_class(cfg: RollConfig) -> type[BasePlanner]:
    """The class of the planner `cfg.planner` names, without building one."""
    kind = getattr(cfg.planner, "kind", cfg.planner)
    if kind not in PLANNERS:
        raise ConfigError(f"planner.kind: unknown kind {kind!r}; use random, heuristic, cem or powell")
    return PLANNERS[kind]


def make_planner(cfg: RollConfig, bounds: ActionBounds) -> BasePlanner:
    """The planner `cfg.planner` names, with the loop's horizon H and discount gamma and the rig's bounds."""
    cls = planner_class(cfg)
    common = {"ell_max": bounds.ell_max, "delta_min": bounds.delta_min, "tip_clearance": bounds.tip_clearance}
    # Each planner's constructor takes its config's fields by name; the planners that need a model
    # are the ones that look ahead, and they take the loop's horizon and discount.
    if cls.needs_model:
        common.update(horizon=cfg.horizon, gamma=cfg.gamma)
    return cls(**common, **cfg.planner.model_dump(exclude={"kind"}))


__all__ = [
    "MIN_DIMENSION",
    "BasePlanner",
    "CEMPlanner",
    "HeuristicPlanner",
    "PlanResult",
    "Planner",
    "PowellPlanner",
    "RandomPlanner",
    "action_box",
    "discounted_objective",
    "goal_distance",
    "goal_reached",
    "make_planner",
    "overshot",
    "planner_class",
    "rollout",
    "warm_up",
]
