"""The identification targets: the paper's planner-free observations, measured on the simulator with
one set of parameters. Nothing here involves a learned model or a planner that uses one:

- palpation (Table I): each dough's mean palpated stiffness within `tolerance` of the paper's value,
  and the paper's value inside the mean's 95 % interval;
- random exploration (the paper's protocol, `configs/collect/<dough>.yaml`): the longest log passes
  `reach_in`, and each ball keeps lengthening to its last rolls, more slowly than at its first;
- the model-free policies (random sampling and the paper's heuristic) reach every Fig. 2 goal on at
  least `min_reached` of `trials` trials, on trial seeds disjoint from the figure's own.

Each target gives a residual: 0 when met, growing with how far it is missed, on a scale where 1 is
"missed by the target's own size" (a tolerance, a length, a share of trials). A study minimises their
sum of squares.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..collect import collect
from ..config.backend import SimBackendConfig
from ..config.base import apply_overrides, read_yaml, validate
from ..config.collect import load_collect_config
from ..config.dough import DoughConfig
from ..config.experiments import CompareExperiment, load_experiment
from ..config.identify import IdentifyConfig
from ..config.paper import Paper
from ..config.project import resolve_config
from ..errors import ConfigError, DataError
from ..experiments.plan import plan_trials, resolve_conditions
from ..experiments.runner import run_trial
from ..perception.features import extract_state
from ..recording import read_transitions
from ..stiffness import ForceModel, fit_force_model, load_calibration_config, palpate_dough
from ..units import METRES_PER

INCH = METRES_PER["in"]
Z95 = 1.96  # the normal quantile of a two-sided 95 % interval (20 palpations: close enough to t)
UNMEASURED = 10.0  # the residual of a target the simulation could not even measure


@dataclass(frozen=True)
class TargetResult:
    """One target at one parameter set: what was measured, against what, and the residual."""

    name: str
    measured: float
    wanted: str  # the target in words, e.g. "> 8 in", "0.49 N/mm +/- 5 %"
    residual: float
    detail: str = ""

    @property
    def met(self) -> bool:
        return self.residual == 0.0


@dataclass(frozen=True)
class World:
    """What one evaluation simulates: each dough with the candidate's material, the shared band."""

    doughs: dict[str, DoughConfig]
    backend: SimBackendConfig


def candidate_world(params: dict[str, float], doughs: list[str], configs: Path) -> World:
    """The committed doughs `doughs` and simulator, with `params` (`material.*` into every dough,
    `band.*` into the simulator) set."""
    material = [f"{k}={v!r}" for k, v in params.items() if k.startswith("material.")]
    band = [f"{k}={v!r}" for k, v in params.items() if k.startswith("band.")]
    out = {}
    for name in doughs:
        path = resolve_config("doughs", name, configs)
        out[name] = validate(DoughConfig, apply_overrides(read_yaml(path), material), f"{path} + identify")
    sim_path = resolve_config("top", "sim", configs)
    backend = validate(SimBackendConfig, apply_overrides(read_yaml(sim_path), band), f"{sim_path} + identify")
    return World(out, backend)


def palpation_targets(world: World, cfg: IdentifyConfig, paper: Paper, configs: Path, seed: int,
                      force_model: ForceModel) -> list[TargetResult]:  # fmt: skip
    t = cfg.palpation
    calibration = load_calibration_config(configs)
    calibration = calibration.model_copy(update={
        "backend": world.backend,
        "palpation": calibration.palpation.model_copy(update={"repeats": t.repeats, "seed": seed}),
    })  # fmt: skip
    out = []
    for name, dough in world.doughs.items():
        want = paper.palpation.doughs[name].stiffness_n_per_mm
        try:
            estimate = palpate_dough(calibration, dough, force_model, extract_state)
        except DataError as exc:  # no deflection within the press: a dough far stiffer than Table I's
            out.append(TargetResult(f"Table I {name}", math.nan, f"{want:g} N/mm", UNMEASURED, str(exc)))
            continue
        half = Z95 * estimate.std / math.sqrt(len(estimate.readings))
        error = estimate.mean / want - 1.0
        outside = max(0.0, abs(estimate.mean - want) - half) / (t.tolerance * want)
        residual = max(0.0, abs(error) / t.tolerance - 1.0) + outside
        out.append(TargetResult(
            f"Table I {name}", estimate.mean, f"{want:g} N/mm +/- {t.tolerance:.0%}, in the 95 % interval",
            residual, f"{estimate.mean:.3f} +/- {half:.3f} N/mm ({error:+.1%}, n = {len(estimate.readings)})",
        ))  # fmt: skip
    return out


def progress_shortfall(first: float, last: float) -> float:
    """Residual of "still lengthening (last > 0), more slowly than at first (last < first)" for the
    mean gains a roll (m) over a ball's first and last rolls: 0 when met, else how far each part is
    missed over the larger of the two rates, so at most 2 (a ball that never lengthened at first
    does not divide by zero)."""
    scale = max(abs(first), abs(last), 1e-12)
    return (max(0.0, -last) + max(0.0, last - first)) / scale


def exploration_targets(world: World, cfg: IdentifyConfig, configs: Path) -> list[TargetResult]:
    """The paper's random exploration of each dough, as `dough collect` runs it (frames off), and A's
    and C's mean gains in l per roll (m) compared."""
    out, rates = [], {}
    for name, dough in world.doughs.items():
        if name not in cfg.exploration.reach_in:
            continue
        overrides = ["frames.every=0", *cfg.exploration.collect_overrides]
        path = resolve_config("collect", name, configs)
        collect_cfg = load_collect_config(path, configs_dir=configs, overrides=overrides)
        collect_cfg = collect_cfg.model_copy(update={"dough": dough, "backend": world.backend})
        with tempfile.TemporaryDirectory() as root:
            session = collect(collect_cfg, data_root=root, session="identify").directory
            rows = read_transitions(session / "transitions.csv")
        reach = cfg.exploration.reach_in[name]
        longest = float(rows["l_next"].max())
        out.append(TargetResult(
            f"exploration {name} reach", longest / INCH, f"> {reach:g} in",
            max(0.0, reach * INCH - longest) / (reach * INCH), f"{len(rows)} rolls",
        ))  # fmt: skip
        gains = rows["l_next"] - rows["l"]
        rates[name] = float(gains.mean())
        early, late = [], []
        for _, ball in gains.groupby(rows["episode"]):
            k = max(1, int(round(cfg.exploration.tail_share * len(ball))))
            early.append(float(ball.iloc[:k].mean()))
            late.append(float(ball.iloc[-k:].mean()))
        first, last = float(np.mean(early)), float(np.mean(late))
        out.append(TargetResult(
            f"exploration {name} progress", last * 1e3, "0 < last < first (mm a roll)",
            progress_shortfall(first, last),
            f"first {first * 1e3:.2f}, last {last * 1e3:.2f} mm a roll",
        ))  # fmt: skip
    if {"A", "C"} <= rates.keys():
        a, c = rates["A"], rates["C"]
        out.append(TargetResult(
            "C slower to roll than A", c * 1e3, f"< {a * 1e3:.2f} mm a roll (A's)",
            max(0.0, c - a) / max(a, 1e-9),
        ))  # fmt: skip
    return out


def trial_targets(world: World, cfg: IdentifyConfig, configs: Path, data_root: Path) -> list[TargetResult]:
    """The model-free conditions of `trials.experiment` on its goals, seeded by `trials.seed`."""
    t = cfg.trials
    if t.dough not in world.doughs:
        return []
    path = resolve_config("experiments", t.experiment, configs)
    experiment = load_experiment(path, configs_dir=configs)
    if not isinstance(experiment, CompareExperiment):
        raise ConfigError(
            f"trials.experiment: {path} is an actions experiment, which runs no trials; name a compare one"
        )
    goals = {} if t.goals_in is None else {"goals_in": t.goals_in}
    kept = [c.model_copy(update=goals) for c in experiment.conditions if c.label in t.conditions]
    experiment = experiment.model_copy(update={"seed": t.seed, "conditions": kept})
    conditions = resolve_conditions(experiment, source=str(path), configs_dir=configs, data_root=data_root)
    specs = [
        dataclasses.replace(spec, dough=world.doughs[t.dough], backend=world.backend)
        for spec in plan_trials(experiment, conditions, data_root, t.trials)
    ]
    reached: dict[tuple[str, float], int] = {}
    for spec in specs:
        key = (spec.condition, float(spec.goal_in))
        reached[key] = reached.get(key, 0) + bool(run_trial(spec).trial["reached"])
    wanted = f">= {t.min_reached} of {t.trials}"
    return [
        TargetResult(f"{condition} reaches {goal:g} in", n, wanted, max(0, t.min_reached - n) / t.min_reached)
        for (condition, goal), n in reached.items()
    ]


def moves_band(names) -> bool:
    """Whether parameters of these names move the band, so that palpation needs its force model
    measured again instead of the committed DATA/calibration/force_model.json."""
    return any(name.startswith("band.") for name in names)


def evaluate(params: dict[str, float], doughs: list[str], cfg: IdentifyConfig, paper: Paper, configs: Path,
             data_root: Path, palpation_seed: int) -> list[TargetResult]:  # fmt: skip
    """Every target of `doughs` with `params` set. The band's force model is measured again when the
    band moves (palpation reads force through it), else the committed one is used."""
    world = candidate_world(params, doughs, configs)
    if moves_band(params):
        calibration = load_calibration_config(configs).model_copy(update={"backend": world.backend})
        with tempfile.TemporaryDirectory() as out:
            force_model = fit_force_model(calibration, None, out)[0]  # no dough pressed
    else:
        force_model = ForceModel.load(data_root / "calibration" / "force_model.json")
    results = palpation_targets(world, cfg, paper, configs, palpation_seed, force_model)
    results += exploration_targets(world, cfg, configs)
    return results + trial_targets(world, cfg, configs, data_root)


def objective(results: list[TargetResult]) -> float:
    """What a study minimises: the sum of the squared residuals."""
    return float(sum(r.residual**2 for r in results))
