"""Experiment files (`configs/experiments/*.yaml`): one per paper figure.

Two kinds, told apart by `kind`:
- `compare` (the default): conditions x goals x trials of MPC episodes on the simulator, run by
  `dough compare` (paper Sec. VI-A to VI-C, Figs. 2 and 3).
- `actions`: no episodes; it reads the per-step logs that earlier `compare` experiments wrote and
  draws the chosen actions against task progress (paper Fig. 4).

Goals are in inches (the paper's unit, and what a person types); everything else is SI.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, model_validator

from ..errors import ConfigError
from ..units import short_repr
from .backend import BackendConfig, SimBackendConfig
from .base import Count, Frozen, Seed, apply_overrides, read_yaml, validate
from .planning import PlannerConfig
from .project import load_composed, split_overrides
from .rig import RIG_REFERENCES, ActionBounds, WorkspaceConfig, rig_problem

# Caps on one experiment (a typo such as trials=1000000000 must be refused, not planned). Each trial
# is an MPC episode of seconds to a minute; the paper ran 6 to 15 per goal.
MAX_TRIALS = 1000  # per condition and goal
MAX_CONDITIONS = 100
MAX_GOALS = 20  # per condition
MAX_PLANNED_TRIALS = 100_000  # conditions x goals x trials of one experiment
MAX_SERIES = 8  # conditions one bar panel of the figure shows, in colours a reader still tells apart

# Labels and names end up in folder names and CSV fields: keep them plain.
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$"

# Words `model_init` gives a meaning to; any other string names a trained model (DATA/models/<x>.json)
# or is a path to one (ending in .json).
NO_MODEL = "none"
STIFFNESS_INIT = "stiffness"


class RollBase(Frozen):
    """The roll config every condition starts from: a file in configs/roll/ plus field overrides."""

    config: str = Field("default", description="a name in CONFIGS/roll/ or a path to a roll YAML")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="RollConfig fields to replace, e.g. {horizon: 5, max_steps: 60}"
    )


class AlternateInit(Frozen):
    """Half the trials with each model, by trial parity (trial t uses alternate[t % len]); the paper's
    incorrect initialisation of dough B (5 rollouts with f_A, 5 with f_C)."""

    alternate: list[str] = Field(
        ..., min_length=2, max_length=MAX_CONDITIONS, description="model names, e.g. [A, C]"
    )

    @model_validator(mode="after")
    def _plain_models(self) -> AlternateInit:
        for ref in self.alternate:
            if ref in (NO_MODEL, STIFFNESS_INIT):
                raise ValueError(f"alternate lists trained models (e.g. [A, C]), not {short_repr(ref)}")
        return self


class Condition(Frozen):
    """One arm of an experiment: a dough, an initial model, a planner, and the goals to roll it to.

    (label, dough) identifies a condition: one label may recur for several doughs (`fixed` for dough
    A and for dough C), which is how the bars of one method line up across doughs."""

    label: str = Field(..., pattern=NAME_PATTERN, description="the method's name in tables and figures")
    dough: str = Field(..., pattern=NAME_PATTERN, description="a dough name in CONFIGS/doughs/")
    model_init: str | AlternateInit = Field(
        NO_MODEL,
        description="none | stiffness | a model name (A, C) or .json path | {alternate: [A, C]}",
    )
    planner: PlannerConfig | None = Field(None, description="replaces the base roll config's planner")
    refit: bool | None = Field(None, description="refit every T steps (false: fixed model); null: base's")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="RollConfig fields for this condition only (after the base's)"
    )
    goals_in: list[float] = Field(
        ...,
        min_length=1,
        max_length=MAX_GOALS,
        description="goal log lengths in inches, each longer than a fresh ball of the dough and at most "
        "the workspace's longest side (checked when the experiment is planned)",
    )

    @model_validator(mode="after")
    def _goals(self) -> Condition:
        if any(not (g > 0) for g in self.goals_in):
            raise ValueError(f"goals_in must be positive lengths in inches, got {short_repr(self.goals_in)}")
        if len(set(self.goals_in)) != len(self.goals_in):
            raise ValueError(f"goals_in lists a goal twice: {short_repr(self.goals_in)}")
        return self


class StiffnessInit(Frozen):
    """How `model_init: stiffness` blends (paper eq. 4.1): beta from the palpated stiffness of the
    condition's dough against the hydrated and dry doughs' (dough_cli.models.beta_from_stiffness)."""

    estimates: str = Field(
        "calibration/stiffness.json", description="palpation estimates, relative to --data (or absolute)"
    )
    hydrated: str = Field("A", pattern=NAME_PATTERN, description="the soft dough's model (beta = 0); its "
                          "stiffness is that of the dough the model was trained on (A-gp: A)")  # fmt: skip
    dry: str = Field("C", pattern=NAME_PATTERN, description="the stiff dough's model (beta = 1), as hydrated")

    @model_validator(mode="after")
    def _two_ends(self) -> StiffnessInit:
        if self.hydrated == self.dry:
            raise ValueError(
                f"hydrated and dry are both {self.hydrated}: the blend needs the models of two doughs of "
                "different stiffness, e.g. hydrated: A, dry: C"
            )
        return self


class CompareFigure(Frozen):
    title: str | None = Field(None, description="figure title (default: the experiment's description)")
    progression_goal_in: float | None = Field(
        None, description="add a panel of l per step for this goal, trial 0 of every method (paper Fig. 2)"
    )
    colors: dict[str, str] = Field(
        default_factory=dict, description="condition label -> matplotlib colour (default: tab10 in order)"
    )


class CompareExperiment(Frozen):
    """Conditions x goals x trials; trial seeds are SeedSequence(seed, spawn_key=(condition, goal, trial))."""

    kind: Literal["compare"] = "compare"
    name: str = Field(..., pattern=NAME_PATTERN, description="results go to RESULTS/<name>/")
    description: str = ""
    seed: Seed = Field(..., description="the experiment's one seed")
    trials: Count = Field(
        ...,
        le=MAX_TRIALS,
        description=f"trials per condition and goal (at most {MAX_TRIALS}; the paper ran 6 to 15)",
    )
    roll: RollBase = Field(default_factory=RollBase)
    backend: BackendConfig = Field(default_factory=SimBackendConfig)
    bounds: ActionBounds = Field(default_factory=ActionBounds)
    workspace: WorkspaceConfig = Field(default_factory=WorkspaceConfig)
    stiffness: StiffnessInit = Field(default_factory=StiffnessInit)
    conditions: list[Condition] = Field(..., min_length=1, max_length=MAX_CONDITIONS)
    figure: CompareFigure = Field(default_factory=CompareFigure)

    @model_validator(mode="after")
    def _conditions_distinct(self) -> CompareExperiment:
        seen: set[tuple[str, str]] = set()
        for c in self.conditions:
            key = (c.label, c.dough)
            if key in seen:
                raise ValueError(f"two conditions are labelled {c.label!r} for dough {c.dough}")
            seen.add(key)
        problem = rig_problem(self.bounds, self.workspace)
        if problem is not None:
            raise ValueError(problem)
        planned = self.trials * sum(len(c.goals_in) for c in self.conditions)
        if planned > MAX_PLANNED_TRIALS:
            raise ValueError(f"conditions x goals x trials = {planned} trials; at most {MAX_PLANNED_TRIALS}")
        goal = self.figure.progression_goal_in
        if goal is not None and not any(goal in c.goals_in for c in self.conditions):
            raise ValueError(f"figure.progression_goal_in {goal} is not a goal of any condition")
        if goal is not None and len(self.conditions) > MAX_SERIES:
            # More conditions than one panel holds are drawn as a grid of panels (one per dough,
            # goal and planner), which has no place for the progression beside it.
            raise ValueError(
                f"figure.progression_goal_in: the progression panel goes beside a figure of one bar "
                f"panel, at most {MAX_SERIES} conditions, and this experiment has {len(self.conditions)}; "
                "leave progression_goal_in out or split the conditions into two experiments"
            )
        return self


class ActionSeries(Frozen):
    """One line of the actions figure: a condition of an earlier compare experiment."""

    source: str = Field(..., pattern=NAME_PATTERN, description="a compare experiment's name")
    condition: str = Field(..., pattern=NAME_PATTERN, description="its condition label")
    label: str | None = Field(None, description="legend text (default: source/condition)")
    color: str | None = Field(None, description="a matplotlib colour")


class ActionsExperiment(Frozen):
    """Mean ell and delta (+- 1 std over trials) against progress, the percent of each trial's steps
    (paper Fig. 4); every trial, reached and not reached apart."""

    kind: Literal["actions"]
    name: str = Field(..., pattern=NAME_PATTERN)
    description: str = ""
    doughs: list[str] = Field(
        ..., min_length=1, max_length=MAX_CONDITIONS, description="one column of panels per dough"
    )
    series: list[ActionSeries] = Field(..., min_length=1, max_length=MAX_CONDITIONS)
    bins: int = Field(10, ge=2, le=100, description="bins of progress (percent of each trial's steps)")
    title: str | None = None


ExperimentConfig = CompareExperiment | ActionsExperiment

# The rig files of an experiment that names none: the project's own, so a run matches `dough roll`.
_RIG_DEFAULTS = {"bounds": "actions", "workspace": "workspace"}


def load_experiment(
    path: Path | str, *, configs_dir: Path | str = "configs", overrides: list[str] | tuple[str, ...] = ()
) -> ExperimentConfig:
    """Load an experiment file with `--set key.path=value` overrides; `bounds` and `workspace` may name
    files (default: CONFIGS/actions.yaml and CONFIGS/workspace.yaml) or hold the fields inline, and
    `--set bounds.ell_max=...` edits the file named. Errors name the file and the field."""
    path = Path(path)
    whole, _, own = split_overrides(overrides, RIG_REFERENCES)
    data = apply_overrides(read_yaml(path), whole + own)
    source = f"{path} after --set" if overrides else str(path)
    kind = data.get("kind", "compare")
    if kind == "actions":
        return validate(ActionsExperiment, apply_overrides(read_yaml(path), overrides), source)
    if kind != "compare":
        raise ConfigError(
            f"{source}: kind: unknown experiment kind {short_repr(kind)}; use compare or actions"
        )
    return load_composed(
        CompareExperiment,
        path,
        configs_dir=configs_dir,
        references=RIG_REFERENCES,
        overrides=overrides,
        absent=_RIG_DEFAULTS,
    )
