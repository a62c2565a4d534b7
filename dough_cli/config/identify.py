"""`dough identify`: which of the simulator's least-known parameters a study may move, within which
bounds, and how its targets (the paper's planner-free observations, `configs/paper.yaml`) are
measured (`configs/identify.yaml`)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator

from .base import Count, Frozen, Seed, Share, load_config, not_above

# What a free parameter may name: a field of the dough's material or of the simulator's band.
PARAMETER_PREFIXES = ("material.", "band.")


class FreeParameter(Frozen):
    """One parameter a study moves: uniformly in [low, high], or in log space with `log`."""

    low: float
    high: float
    log: bool = False
    why: str = Field("", description="why these bounds (shown with the study's table)")

    @model_validator(mode="after")
    def _ordered(self) -> FreeParameter:
        if not self.low < self.high or (self.log and self.low <= 0):
            raise ValueError(f"need low < high (and low > 0 with log), got [{self.low}, {self.high}]")
        return self


class StudyConfig(Frozen):
    """One study: the doughs whose targets it scores and the parameters it moves. Material
    parameters apply to each of `doughs`; band parameters to the one simulator they all share."""

    doughs: list[str] = Field(..., min_length=1)
    free: dict[str, FreeParameter] = Field(..., min_length=1)

    @model_validator(mode="after")
    def _known_prefixes(self) -> StudyConfig:
        for name in self.free:
            if not name.startswith(PARAMETER_PREFIXES):
                prefixes = ", ".join(PARAMETER_PREFIXES)
                raise ValueError(f"free parameter {name!r}: must start with one of {prefixes}")
        return self


class PalpationTarget(Frozen):
    repeats: Count = Field(20, le=1000, description="fresh balls palpated per dough and evaluation")
    fit_seed: Seed = Field(100, description="the palpation seed a study fits on")
    check_seed: Seed = Field(200, description="a disjoint seed, for --check and the report")
    tolerance: Share = Field(0.05, description="the mean's largest relative error to the paper's value")


class ExplorationTarget(Frozen):
    reach_in: dict[str, float] = Field(..., description="per dough: the l its random rolls must pass (in)")
    tail_share: Share = Field(0.2, description="share of a ball's rolls compared first against last")
    collect_overrides: list[str] = Field([], description="--set overrides of the collect configs (a test's)")


class TrialsTarget(Frozen):
    experiment: str = Field("fig2_planners", description="whose model-free conditions and goals")
    conditions: list[str] = Field(["random", "heuristic"], min_length=1)
    dough: str = "A"
    seed: Seed = Field(1002, description="trial seeds from this experiment seed: disjoint from the figure's")
    trials: Count = Field(6, le=100)
    min_reached: Count = Field(5, le=100, description="trials per goal that must reach it")
    goals_in: list[float] | None = Field(None, description="a subset of the experiment's goals; null: all")

    @model_validator(mode="after")
    def _reachable(self) -> TrialsTarget:
        not_above(self, "min_reached", "trials", "no study meets it; lower it or raise trials")
        return self


class Between(Frozen):
    """Doughs no study fits: their material follows from two identified doughs, linear in water."""

    doughs: list[str] = Field(..., min_length=1)
    ends: tuple[str, str] = Field(..., description="the identified doughs on either side, by water")
    fields: list[str] = Field(..., min_length=1, description="the material fields interpolated")


class IdentifyConfig(Frozen):
    seed: Seed = Field(0, description="the sampler's seed (Optuna's TPE)")
    palpation: PalpationTarget = Field(default_factory=PalpationTarget)
    exploration: ExplorationTarget
    trials: TrialsTarget = Field(default_factory=TrialsTarget)
    studies: dict[str, StudyConfig] = Field(..., min_length=1)
    between: Between | None = None


def load_identify_config(configs_dir: Path | str, overrides=()) -> IdentifyConfig:
    """`<configs_dir>/identify.yaml` with `--set` overrides."""
    return load_config(IdentifyConfig, Path(configs_dir) / "identify.yaml", overrides)
