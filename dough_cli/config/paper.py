"""The paper's own numbers (`configs/paper.yaml`): what identification aims at and what the report
compares with. Each group keeps the sentence it is read from, so a reader can check every number
against the paper's text."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from .base import Frozen, load_config


class PalpatedDough(Frozen):
    water_g: float = Field(gt=0)
    stiffness_n_per_mm: float = Field(gt=0)


class Palpation(Frozen):
    sentence: str
    dough_mass_g: float = Field(gt=0)
    doughs: dict[str, PalpatedDough]
    too_sticky_water_g: float = Field(gt=0)
    indenter_diameter_mm: float = Field(gt=0)


class ExploredDough(Frozen):
    initialisations: int = Field(ge=1)
    rolls_per_init: int = Field(ge=1)


class Exploration(Frozen):
    sentence: str
    doughs: dict[str, ExploredDough]
    sparse_sentence: str
    slower_sentence: str


class Workspace(Frozen):
    sentence: str
    side_in: float = Field(gt=0)


class CemSettings(Frozen):
    samples: int = Field(ge=1)
    iterations: int = Field(ge=1)
    smoothing: float = Field(ge=0, le=1)


class Experiment(Frozen):
    sentence: str
    goals_in: list[float] | dict[str, float]
    trials: int = Field(ge=1)
    dough: str | None = None
    horizon: int | None = Field(None, ge=1)
    refit_every: int | None = Field(None, ge=1)
    cem: CemSettings | None = None
    on_policy_weight: float | None = Field(None, gt=0)


class Claim(Frozen):
    """One comparison the paper states: `percent` fewer steps (with its +/- where the paper gives
    one), or, for `every_goal`, that the first condition took fewer steps at every goal."""

    sentence: str
    percent: float | None = None
    plus_minus: float | None = Field(None, ge=0)
    every_goal: bool = False


Action = Literal["ell", "delta"]
# Where an action sits in the state's action box (dough_cli/experiments/trends.py gives the thresholds).
Level = Literal["low", "high", "max"]


class ActionMode(Frozen):
    """One kind of action the paper names, as the level of each of its two parts."""

    ell: Level
    delta: Level


class HigherAction(Frozen):
    """`condition` chose higher `action` than `than`, whose `action` sat at `than_level`."""

    action: Action
    condition: str
    than: str
    than_level: Level


class ActionModes(Frozen):
    """`condition`'s rollouts each kept to one of the modes `of`."""

    condition: str
    of: list[ActionMode] = Field(min_length=1)


class Fig4Trend(Frozen):
    """What one dough's sentence of Fig. 4 says: a `higher` action or a set of `modes` (one of the two)."""

    sentence: str
    higher: HigherAction | None = None
    modes: ActionModes | None = None

    @model_validator(mode="after")
    def _one_trend(self) -> Fig4Trend:
        if (self.higher is None) == (self.modes is None):
            raise ValueError("give exactly one of higher and modes")
        return self


class Fig4Trends(Frozen):
    """Fig. 4's trends: the rollouts of `experiment` per dough."""

    experiment: str
    doughs: dict[str, Fig4Trend] = Field(min_length=1)


class ReportSettings(Frozen):
    """Not the paper's: how the report judges our numbers against it."""

    as_the_paper_share: float = Field(gt=0.5, le=1)  # of the data sets run; above 1/2, so that a
    # dough cannot both keep the paper's sign and the opposite one


class Paper(Frozen):
    palpation: Palpation
    exploration: Exploration
    workspace: Workspace
    experiments: dict[str, Experiment]
    claims: dict[str, Claim]
    fig4_trends: Fig4Trends
    report: ReportSettings


def load_paper(configs_dir: Path | str) -> Paper:
    """`<configs_dir>/paper.yaml`, checked (ConfigError naming the file and field otherwise)."""
    return load_config(Paper, Path(configs_dir) / "paper.yaml")
