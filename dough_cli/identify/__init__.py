"""`dough identify`: system identification of the simulator against the paper's planner-free
observations (`targets`), searched by Optuna (`study`), written into the configs when asked (`write`)."""

from __future__ import annotations

from pathlib import Path

from ..config.experiments import CompareExperiment, load_experiment
from ..config.identify import IdentifyConfig, load_identify_config
from ..config.paper import load_paper
from ..config.project import resolve_config
from ..errors import ConfigError
from .study import STUDY_DIR, StudySettings

__all__ = ["settings_for"]


def settings_for(study: str, configs: Path | str, data_root: Path | str, overrides=()) -> StudySettings:
    """The study `study` of CONFIGS/identify.yaml, stored at DATA/identify/<study>.db."""
    configs, data_root = Path(configs), Path(data_root).resolve()
    cfg = load_identify_config(configs, overrides)
    if study not in cfg.studies:
        known = ", ".join(cfg.studies)
        raise ConfigError(f"{configs / 'identify.yaml'}: no study {study!r}; studies: {known}")
    space = cfg.studies[study]
    storage = f"sqlite:///{data_root / STUDY_DIR / f'{study}.db'}"
    paper = load_paper(configs)
    # Every dough of a study is palpated against its Table I value: one without would fail in each trial.
    unlisted = [name for name in space.doughs if name not in paper.palpation.doughs]
    if unlisted:
        raise ConfigError(
            f"{configs / 'identify.yaml'}: studies.{study}.doughs names {', '.join(unlisted)}, for which "
            f"{configs / 'paper.yaml'}'s palpation.doughs has no stiffness; add it there or leave the dough "
            "out"
        )
    _check_free_names(study, space.free, space.doughs, configs)
    if cfg.trials.dough in space.doughs:
        _check_trial_conditions(cfg, configs)
    return StudySettings(study, storage, list(space.doughs), space, cfg, paper, configs, data_root)


def _check_free_names(study: str, free, doughs, configs: Path) -> None:
    """Each free parameter names a field of the study's doughs or of the simulator, as the trials set
    it (`targets.candidate_world`): a misspelt one would fail every trial, so it is refused first."""
    from .targets import candidate_world

    world = candidate_world({}, list(doughs), configs)
    for name in free:
        owner = world.backend if name.startswith("band.") else world.doughs[doughs[0]]
        node, parts = owner.model_dump(), name.split(".")
        for i, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                where = "the simulator (sim.yaml)" if name.startswith("band.") else f"dough {doughs[0]}"
                fields = ", ".join(sorted(node)) if isinstance(node, dict) else "none"
                raise ConfigError(
                    f"{configs / 'identify.yaml'}: studies.{study}.free: {name} is no field of {where}; "
                    f"the fields of {'.'.join(parts[:i]) or 'it'}: {fields}"
                )
            node = node[part]


def _check_trial_conditions(cfg: IdentifyConfig, configs: Path) -> None:
    """The trial targets keep the experiment's conditions that `trials.conditions` names: a label it
    lacks would drop its targets without a word (and a study takes a trial that fails for a config's
    fault as a failed trial, so this is checked before any runs)."""
    t = cfg.trials
    source = configs / "identify.yaml"
    path = resolve_config("experiments", t.experiment, configs, where=f"{source}: trials.experiment")
    experiment = load_experiment(path, configs_dir=configs)
    if not isinstance(experiment, CompareExperiment):
        raise ConfigError(f"{source}: trials.experiment {t.experiment}: not a compare experiment")
    labels = list(dict.fromkeys(c.label for c in experiment.conditions))
    unknown = [label for label in t.conditions if label not in labels]
    if unknown:
        raise ConfigError(
            f"{source}: trials.conditions names {', '.join(unknown)}, which {path} has no "
            f"condition of; its conditions: {', '.join(labels)}"
        )
