"""Planning an experiment: the conditions with their files read, and every trial as a spec.

A trial's spec holds the small resolved configs and the *names* of its models, never a model or
data set: the worker loads those itself. Trial t of goal g of condition c is seeded with
SeedSequence(experiment seed, spawn_key=(c, g, t)), so its result does not depend on which trials
ran before it, in which process, or in what order.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ActionBounds, DoughConfig, RollConfig, WorkspaceConfig
from ..config.backend import BackendConfig
from ..config.base import as_read_now, read_yaml, validate
from ..config.experiments import (
    MAX_PLANNED_TRIALS,
    MAX_TRIALS,
    NO_MODEL,
    STIFFNESS_INIT,
    AlternateInit,
    CompareExperiment,
    Condition,
)
from ..config.project import resolve_config
from ..env.setup import check_goal_length, check_rig
from ..errors import ConfigError, DataError
from ..models import beta_from_stiffness
from ..models.initial import ModelSpec, missing_model_error, model_path
from ..models.io import read_model_file
from ..planning import planner_class
from ..stiffness import estimated_stiffness
from ..units import METRES_PER, short_repr
from .store import TrialKey, format_value


# ------------------------------------------------------------------------------------------ specs
@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial depends on. Lengths in metres except `goal_in` (inches, as configured)."""

    experiment: str
    condition: str
    goal_index: int
    goal_in: float
    trial: int
    seed: int
    dough: DoughConfig
    roll: RollConfig
    backend: BackendConfig
    bounds: ActionBounds
    workspace: WorkspaceConfig
    model: ModelSpec
    data_root: str

    @property
    def key(self) -> TrialKey:
        return (self.condition, self.dough.name, format_value(float(self.goal_in)), str(self.trial))


def trial_seed(experiment_seed: int, condition_index: int, goal_index: int, trial: int) -> int:
    """The seed of one trial: 63 bits, so it fits a signed 64-bit column (pandas, JSON readers) and is
    what `dough roll --seed` takes."""
    seq = np.random.SeedSequence(experiment_seed, spawn_key=(condition_index, goal_index, trial))
    return int(seq.generate_state(1, np.uint64)[0] >> np.uint64(1))


# ------------------------------------------------------------------------------------------ resolving
@dataclass(frozen=True)
class ResolvedCondition:
    """A condition with its files read: the dough, the roll config, the model(s) per trial parity."""

    index: int
    condition: Condition
    dough: DoughConfig
    roll: RollConfig
    models: tuple[ModelSpec, ...]  # trial t uses models[t % len(models)]
    model_files: dict[str, str]  # model name -> sha256 of its JSON, for the fingerprint

    @property
    def label(self) -> str:
        return self.condition.label


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Nested update of a roll config's fields; a planner of another kind replaces the planner
    (its fields would not fit the new kind) instead of being edited."""
    out = dict(base)
    for key, value in over.items():
        old = out.get(key)
        nested = isinstance(value, dict) and isinstance(old, dict)
        if nested and key == "planner" and value.get("kind", old.get("kind")) != old.get("kind"):
            nested = False
        out[key] = _merge(old, value) if nested else value
    return out


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _trained(ref: str, data_root: Path, files: dict[str, str], where: str) -> ModelSpec:
    path = model_path(ref, data_root)
    if not path.is_file():
        raise DataError(f"{where}: model_init: {missing_model_error(ref, data_root)}")
    files[ref] = _sha256(path)
    return ModelSpec(kind="trained", label=ref, ref=ref)


def _trained_on(ref: str, data_root: Path) -> str:
    """The dough the model `ref` was fitted to: its file's training record's, else its name's (also
    for a file not there, which `_trained` then reports)."""
    path = model_path(ref, data_root)
    if not path.is_file():
        return path.stem
    record = read_model_file(path)
    trained = record.get("training") if isinstance(record, dict) else None
    dough = trained.get("dough") if isinstance(trained, dict) else None
    return dough if isinstance(dough, str) and dough else path.stem


def _model_specs(
    cfg: CompareExperiment, cond: Condition, where: str, data_root: Path, files: dict[str, str]
) -> tuple[ModelSpec, ...]:
    init = cond.model_init
    if isinstance(init, AlternateInit):
        return tuple(_trained(ref, data_root, files, where) for ref in init.alternate)
    if init == NO_MODEL:
        return (ModelSpec(kind="none", label=NO_MODEL),)
    if init != STIFFNESS_INIT:
        return (_trained(init, data_root, files, where),)
    s = cfg.stiffness
    estimates = Path(s.estimates) if Path(s.estimates).is_absolute() else data_root / s.estimates
    # An end stands for the dough its model was trained on (A-gp.json: A), as its refits' data does.
    doughs = (cond.dough, *(_trained_on(ref, data_root) for ref in (s.hydrated, s.dry)))
    if doughs[1] == doughs[2]:
        raise ConfigError(
            f"{where}: model_init stiffness: stiffness.hydrated ({s.hydrated}) and stiffness.dry ({s.dry}) "
            f"were both trained on dough {doughs[1]}; the blend needs models of two doughs of different "
            "stiffness, e.g. hydrated: A, dry: C"
        )
    try:
        sigma = [estimated_stiffness(estimates, d) for d in doughs]
    except DataError as exc:
        raise DataError(f"{where}: model_init stiffness: {exc}") from None
    beta = beta_from_stiffness(*sigma)
    files[f"stiffness:{estimates.name}"] = _sha256(estimates)
    for ref in (s.hydrated, s.dry):
        _trained(ref, data_root, files, where)
    return (ModelSpec("blend", STIFFNESS_INIT, beta=beta, hydrated=s.hydrated, dry=s.dry),)


def resolve_conditions(
    cfg: CompareExperiment, *, source: str, configs_dir: Path | str, data_root: Path | str
) -> list[ResolvedCondition]:
    """Read every file the conditions name; errors name the experiment file and the condition."""
    data_root = Path(data_root)
    roll_file = resolve_config("roll", cfg.roll.config, configs_dir, where=f"{source}: roll.config")
    base = _merge(read_yaml(roll_file), cfg.roll.overrides)
    out = []
    for i, cond in enumerate(cfg.conditions):
        where = f"{source}: conditions.{i} ({cond.label}, dough {cond.dough})"
        dough_file = resolve_config("doughs", cond.dough, configs_dir, where=f"{where}: dough")
        dough = validate(DoughConfig, read_yaml(dough_file), str(dough_file))
        check_rig(cfg.bounds, cfg.workspace, dough)
        for j, goal in enumerate(cond.goals_in):
            check_goal_length(
                goal * METRES_PER["in"], dough, cfg.workspace, f"{where}: goals_in.{j} ({goal:g} in)"
            )
        data = dict(base)
        if cond.planner is not None:
            data["planner"] = cond.planner.model_dump(mode="json")
        if cond.refit is not None:
            data["refit"] = cond.refit
        data = _merge(data, cond.overrides)
        roll = validate(RollConfig, data, f"{where}: roll ({roll_file} + roll.overrides + overrides)")
        files: dict[str, str] = {}
        models = _model_specs(cfg, cond, where, data_root, files)
        if planner_class(roll).needs_model and models[0].kind == "none":
            raise ConfigError(
                f"{where}: planner {roll.planner.kind} plans with a model; set model_init (e.g. A, "
                "stiffness, or {alternate: [A, C]})"
            )
        out.append(ResolvedCondition(i, cond, dough, roll, models, files))
    return out


def plan_trials(
    cfg: CompareExperiment, conditions: list[ResolvedCondition], data_root: Path | str, trials: int
) -> list[TrialSpec]:
    """Every trial of the experiment in canonical order (condition, goal, trial). ConfigError when
    `trials` (the file's, or --trials) exceeds MAX_TRIALS or the plan MAX_PLANNED_TRIALS."""
    if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= MAX_TRIALS:
        raise ConfigError(
            f"{cfg.name}: trials {short_repr(trials)}: must be an integer from 1 to {MAX_TRIALS}"
        )
    planned = trials * sum(len(c.condition.goals_in) for c in conditions)
    if planned > MAX_PLANNED_TRIALS:
        raise ConfigError(
            f"{cfg.name}: conditions x goals x trials = {planned} trials; at most {MAX_PLANNED_TRIALS}"
        )
    root = str(Path(data_root).resolve())
    return [
        TrialSpec(
            experiment=cfg.name, condition=c.label, goal_index=g, goal_in=goal, trial=t,
            seed=trial_seed(cfg.seed, c.index, g, t), dough=c.dough, roll=c.roll, backend=cfg.backend,
            bounds=cfg.bounds, workspace=cfg.workspace, model=c.models[t % len(c.models)], data_root=root,
        )
        for c in conditions
        for g, goal in enumerate(c.condition.goals_in)
        for t in range(trials)
    ]  # fmt: skip


def fingerprint(cfg: CompareExperiment, conditions: list[ResolvedCondition]) -> dict[str, Any]:
    """What results depend on, as JSON: a rerun into the same folder must match it. The trial count
    is left out on purpose: more trials extend a results folder, they do not invalidate it."""
    return {
        "experiment": cfg.name,
        "seed": cfg.seed,
        "backend": cfg.backend.model_dump(mode="json"),
        "bounds": cfg.bounds.model_dump(mode="json"),
        "workspace": cfg.workspace.model_dump(mode="json"),
        "conditions": [
            {
                "label": c.label,
                "dough": c.dough.model_dump(mode="json"),
                "goals_in": [float(g) for g in c.condition.goals_in],
                "roll": c.roll.model_dump(mode="json"),
                "models": [m.__dict__ for m in c.models],
                "model_files_sha256": c.model_files,
            }
            for c in conditions
        ],
    }


def fingerprint_as_read_now(recorded: Any) -> Any:
    """A fingerprint as a results folder recorded it, with each config in it read by the current
    models (`config.base.as_read_now`): what `fingerprint` would write for the same settings."""
    if not isinstance(recorded, dict):
        return recorded
    out = dict(recorded)
    for key, model in (("backend", BackendConfig), ("bounds", ActionBounds), ("workspace", WorkspaceConfig)):
        if key in out:
            out[key] = as_read_now(model, out[key])
    if isinstance(out.get("conditions"), list):
        per_condition = {"dough": DoughConfig, "roll": RollConfig}
        out["conditions"] = [
            {**c, **{key: as_read_now(model, c.get(key)) for key, model in per_condition.items()}}
            if isinstance(c, dict)
            else c
            for c in out["conditions"]
        ]
    return out


def sort_key_for(conditions: list[ResolvedCondition]) -> Callable[[TrialKey], tuple[int, int, int]]:
    """(condition index, goal index, trial) of a stored row's key; a row this config cannot place is
    a DataError (the folder holds results of another experiment)."""
    index = {
        (c.label, c.dough.name, format_value(float(g))): (c.index, gi)
        for c in conditions
        for gi, g in enumerate(c.condition.goals_in)
    }

    def key(k: TrialKey) -> tuple[int, int, int]:
        try:
            return (*index[k[:3]], int(k[3]))
        except (KeyError, ValueError):
            raise DataError(
                f"results row (condition {k[0]}, dough {k[1]}, goal {k[2]} in, trial {k[3]}) is not "
                "part of this experiment; move the folder away"
            ) from None

    return key


def caps_of(conditions: list[ResolvedCondition] | tuple[ResolvedCondition, ...]) -> dict[str, int]:
    """`<label>/<dough>` -> max_steps: the count a failed trial enters the mean steps with."""
    return {f"{c.label}/{c.dough.name}": c.roll.max_steps for c in conditions}
