"""Action selection: the paper's random sampler and heuristic, and the model-based CEM and Powell.

`make_planner(cfg, bounds)` builds the planner a RollConfig asks for. Planners see states, goals and
a dynamics model, never a backend.
"""

from __future__ import annotations

from ..config.planning import (
    CEMPlannerConfig,
    HeuristicPlannerConfig,
    PowellPlannerConfig,
    RandomPlannerConfig,
    RollConfig,
)
from ..config.rig import ActionBounds
from ..errors import ConfigError
from .base import (
    MIN_DIMENSION,
    BasePlanner,
    Planner,
    PlanResult,
    action_box,
    discounted_objective,
    feasible_box,
    goal_distance,
    goal_reached,
    overshot,
    rollout,
)
from .cem import CEMPlanner
from .heuristic import HeuristicPlanner, heuristic_actions
from .powell import PowellPlanner
from .random_sampler import RandomPlanner


def make_planner(cfg: RollConfig, bounds: ActionBounds) -> BasePlanner:
    """The planner `cfg.planner` names, with the loop's horizon H and discount gamma and the rig's bounds."""
    p = cfg.planner
    common = {"ell_max": bounds.ell_max, "delta_min": bounds.delta_min, "tip_clearance": bounds.tip_clearance}
    if isinstance(p, RandomPlannerConfig):
        return RandomPlanner(**common)
    if isinstance(p, HeuristicPlannerConfig):
        return HeuristicPlanner(
            **common, ell_fraction=p.ell_fraction, goal_height_fraction=p.goal_height_fraction
        )
    if isinstance(p, CEMPlannerConfig):
        return CEMPlanner(
            **common,
            horizon=cfg.horizon,
            gamma=cfg.gamma,
            n_samples=p.n_samples,
            n_iterations=p.n_iterations,
            n_elites=p.n_elites,
            smoothing=p.smoothing,
            init_std=p.init_std,
            execute=p.execute,
            warm_start=p.warm_start,
        )
    if isinstance(p, PowellPlannerConfig):
        return PowellPlanner(
            **common,
            horizon=cfg.horizon,
            gamma=cfg.gamma,
            start=p.start,
            warm_start=p.warm_start,
            xtol=p.xtol,
            ftol=p.ftol,
            maxiter=p.maxiter,
        )
    kind = getattr(p, "kind", p)
    raise ConfigError(f"planner.kind: unknown kind {kind!r}; use random, heuristic, cem or powell")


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
    "feasible_box",
    "goal_distance",
    "goal_reached",
    "heuristic_actions",
    "make_planner",
    "overshot",
    "rollout",
]
