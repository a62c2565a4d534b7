"""Policies for the episode loop: any planner, and with a model the paper's MPC with refit
(Sec. IV-F): plan from the observed state, execute the first action, and every T steps refit the
model on the offline data plus this episode's rows, the latter weighted (paper: 10x).

The random sampler is the exploration policy of `dough collect` and the random baseline of
`dough compare`; the heuristic needs no model; CEM and Powell do. `make_policy` is the one place
that decides whether a planner needs a model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config.planning import RollConfig
from .config.rig import ActionBounds
from .errors import ConfigError
from .models import Predictor
from .planning import BasePlanner, PlanResult, make_planner
from .training import TrainingSet, fit_model
from .types import DoughState, RollAction, Transition

# A degree-2 model of 5 inputs has 20 features and an intercept per output.
MIN_REFIT_ROWS = 21


@dataclass(frozen=True, eq=False)
class InitialModel:
    """The model an episode starts from, and the offline data (with per-row weights, None = 1) that
    its refits add the episode's rows to."""

    label: str
    model: Predictor | None
    offline: TrainingSet | None
    offline_weight: np.ndarray | None = None


NO_MODEL = InitialModel(label="none", model=None, offline=None)


@dataclass(frozen=True)
class RefitSchedule:
    """Refit every `every` steps (T), the episode's rows weighted `weight` against offline rows."""

    every: int
    weight: float


def refit(
    offline: TrainingSet | None,
    on_policy: list[Transition],
    weight: float,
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
    off_w = np.ones(len(data) - len(on)) if offline_weight is None else np.asarray(offline_weight, float)
    weights = np.concatenate([off_w, np.full(len(on), float(weight))])
    return fit_model(data, sample_weight=weights)


class PlannerPolicy:
    """A planner as a policy. With `refit`, the paper's iterative model: after every T executed
    rolls the model is refitted on `initial.offline` (weights `initial.offline_weight`, or 1) and
    the episode's rolls (weight `refit.weight`). `model` is the model in use now, `refits` how many
    refits this episode made, `last_plan` the planner's last result (its actions and the states its
    model predicts after them; None before the first `act`)."""

    def __init__(
        self, planner: BasePlanner, initial: InitialModel = NO_MODEL, refit: RefitSchedule | None = None
    ):
        self.planner, self.initial, self.schedule = planner, initial, refit
        self.reset(None, np.random.default_rng(0))

    def reset(self, goal: DoughState | None, rng: np.random.Generator) -> None:
        self.goal, self.rng = goal, rng
        self.model = self.initial.model
        self.refits = 0
        self._previous: list[RollAction] | None = None
        self.last_plan: PlanResult | None = None
        self._on_policy: list[Transition] = []

    def act(self, state: DoughState) -> RollAction:
        # solve, not plan: plan is solve's actions, and the rest of the result (the predicted states)
        # is what a roll records of the plan
        self.last_plan = self.planner.solve(state, self.goal, self.model, self.rng, self._previous)
        self._previous = list(self.last_plan.actions)
        return self._previous[0]

    def observe(self, transition: Transition) -> bool:
        self._on_policy.append(transition)
        due = self.schedule is not None and len(self._on_policy) % self.schedule.every == 0
        if due:
            i = self.initial
            fitted = refit(i.offline, self._on_policy, self.schedule.weight, offline_weight=i.offline_weight)
            if fitted is not None:
                self.model, self.refits = fitted, self.refits + 1
        return due


def make_policy(cfg: RollConfig, bounds: ActionBounds, initial: InitialModel = NO_MODEL) -> PlannerPolicy:
    """The policy `cfg` describes: its planner, refitting every T steps when `cfg.refit` and the
    planner uses a model. ConfigError when the planner needs a model and `initial` has none."""
    planner = make_planner(cfg, bounds)
    if planner.needs_model and initial.model is None:
        raise ConfigError(f"planner {planner.name} needs a model: pass --model NAME (e.g. --model A)")
    # A planner without a model would ignore the refitted one: no refit, and no time spent on it.
    refits = cfg.refit and planner.needs_model
    schedule = RefitSchedule(cfg.refit_every, cfg.on_policy_weight) if refits else None
    return PlannerPolicy(planner, initial, schedule)
