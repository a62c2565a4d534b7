"""`dough roll`: one MPC episode towards a goal length, recorded as a session and drawn as a PNG."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .backends import make_backend
from .collect import frame_to_keep
from .config import ActionBounds, BackendConfig, DoughConfig, WorkspaceConfig
from .config.collect import FramePolicy
from .config.planning import RollConfig
from .dynamics import BlendedDynamics, PolynomialDynamics, Predictor, beta_from_stiffness
from .errors import ConfigError, DataError
from .geometry import goal_state
from .mpc import Episode, StepRecord, run_episode
from .perception.features import Perceiver
from .planning import make_planner
from .recording import EpisodeRecord, SessionWriter, TransitionRecord, check_name, session_path
from .runs import build_manifest
from .stiffness import estimated_stiffness
from .training import TrainingSet, load_training_set
from .units import to_inches


@dataclass(frozen=True, eq=False)
class InitialModel:
    """The model an episode starts from, and the offline data (with per-row weights, None = 1) that
    its refits add the episode's rows to."""

    label: str
    model: Predictor | None
    offline: TrainingSet | None
    offline_weight: np.ndarray | None = None


def model_path(ref: str, data_root: Path | str) -> Path:
    """`A` -> <data>/models/A.json; anything ending in .json is a path."""
    return Path(ref) if ref.endswith(".json") else Path(data_root) / "models" / f"{ref}.json"


def load_initial_model(ref: str, data_root: Path | str) -> InitialModel:
    """A trained model by name or path, with the training data of the dough it was named after (for
    refits). A model given by path refits on the data its JSON says it came from, if that dough has
    sessions under `data_root`, else on the episode's rows alone."""
    path = model_path(ref, data_root)
    if not path.is_file():
        name = path.stem
        raise DataError(f"{path}: no trained model; train it first: dough train --dough {name}")
    model = PolynomialDynamics.load(path)
    dough = path.stem
    try:
        offline = load_training_set(data_root, dough)
    except DataError:
        offline = None
    return InitialModel(label=dough, model=model, offline=offline)


def blended_initial_model(
    beta: float, data_root: Path | str, hydrated: str = "A", dry: str = "C"
) -> InitialModel:
    """Paper eq. 4.1: (1 - beta) f_hydrated + beta f_dry. Refits use both doughs' data, each row
    weighted by its model's share of the blend, so the first refit starts near the blend."""
    f_hyd = load_initial_model(hydrated, data_root)
    f_dry = load_initial_model(dry, data_root)
    model = BlendedDynamics(f_hyd.model, f_dry.model, beta)
    parts = [(f_hyd.offline, 1.0 - beta), (f_dry.offline, beta)]
    parts = [(data, w) for data, w in parts if data is not None and w > 0]
    offline, weights = None, None
    for data, w in parts:
        offline = data if offline is None else offline.concat(data)
        weights = (
            np.full(len(data), w) if weights is None else np.concatenate([weights, np.full(len(data), w)])
        )
    label = f"blend({hydrated},{dry};beta={beta:.2f})"
    return InitialModel(label=label, model=model, offline=offline, offline_weight=weights)


def stiffness_initial_model(
    sigma: float, data_root: Path | str, hydrated: str = "A", dry: str = "C"
) -> tuple[InitialModel, float]:
    """Blend the hydrated and dry models by a stiffness estimate `sigma` (N/mm) against the palpated
    stiffnesses of those two doughs (DATA/calibration/stiffness.json). Returns (model, beta)."""
    estimates = Path(data_root) / "calibration" / "stiffness.json"
    beta = beta_from_stiffness(
        sigma, estimated_stiffness(estimates, hydrated), estimated_stiffness(estimates, dry)
    )
    return blended_initial_model(beta, data_root, hydrated, dry), beta


@dataclass(frozen=True)
class RollJob:
    """Everything one `dough roll` depends on (lengths in metres)."""

    dough: DoughConfig
    roll: RollConfig
    backend: BackendConfig
    bounds: ActionBounds
    workspace: WorkspaceConfig
    goal_length: float
    seed: int = 0
    data_root: Path = Path("data")
    results_root: Path = Path("results/rolls")
    session: str | None = None
    frames: FramePolicy = FramePolicy()


@dataclass(frozen=True)
class RollOutcome:
    episode: Episode
    directory: Path
    figure: Path
    session: str


def _free_session_name(root: Path, base: str) -> str:
    """`base`, or `base-2`, `base-3`... : a rerun never overwrites an earlier run."""
    name, k = base, 1
    while root.joinpath(name).exists():
        k += 1
        name = f"{base}-{k}"
    return name


def roll(
    job: RollJob,
    initial: InitialModel,
    *,
    on_step: Callable[[StepRecord], None] | None = None,
    argv: list[str] | None = None,
    config_yaml: str | None = None,
) -> RollOutcome:
    """Run the episode, write `<results>/<backend>/<dough>/<session>/` (meta.json, transitions.csv,
    episodes.csv, frames/, episode.png) and return what happened."""
    from .plots import plot_episode  # here, not at the top: `dough compare` workers never draw

    planner = make_planner(job.roll, job.bounds)
    if planner.needs_model and initial.model is None:
        raise ConfigError(f"planner {planner.name} needs a model: pass --model NAME (e.g. --model A)")
    goal = goal_state(job.goal_length, job.dough.volume_m3)
    backend_kind = job.backend.kind
    parent = session_path(job.results_root, backend_kind, job.dough.name, "x").parent
    if job.session is not None:
        session = check_name("session", job.session)
    else:
        base = f"{job.dough.name}-{job.roll.planner.kind}-{job.goal_length * 1e3:.0f}mm-s{job.seed}"
        session = _free_session_name(parent, base)
    directory = parent / session
    meta = {
        "kind": "roll",
        "session": session,
        "dough": job.dough.name,
        "backend": backend_kind,
        "seed": job.seed,
        "goal_length_m": job.goal_length,
        "goal": {"l": goal.l, "w": goal.w, "h": goal.h},
        "model": initial.label,
        "planner": job.roll.planner.kind,
        "manifest": build_manifest(job.seed, argv),
        "version": __version__,
    }
    writer = SessionWriter.create(directory, meta, config_yaml)
    backend = make_backend(job.backend, job.dough, job.bounds, job.workspace)
    states, actions = [], []

    def record(step: StepRecord) -> None:
        t = step.transition
        writer.append(TransitionRecord(session, 0, step.step, job.dough.name, backend_kind, job.seed, t))
        states.append(t.state)
        actions.append((t.action.ell, t.action.delta))
        if on_step is not None:
            on_step(step)

    with writer, backend:
        episode = run_episode(
            backend, planner, initial.model, goal, job.roll, job.bounds, job.workspace,
            seed=job.seed, perceive=Perceiver(), offline=initial.offline,
            offline_weight=initial.offline_weight, on_step=record,
        )  # fmt: skip
        result = episode.result
        first_state = episode.steps[0].transition.state if episode.steps else result.final_state
        writer.save_frame(0, 0, frame_to_keep(episode.first_frame, job.frames))
        writer.save_frame(0, result.steps, frame_to_keep(episode.last_frame, job.frames))
        writer.append_episode(
            EpisodeRecord(0, job.seed, result.steps, result.reason, first_state.l, result.final_state.l)
        )
        writer.update_meta(
            status="complete",
            result={
                "steps": result.steps,
                "reached": result.reached,
                "reason": result.reason,
                "final_distance_m": result.final_distance,
                "final_state": result.final_state.as_array().tolist(),
                "refits": episode.refits,
                "plan_time_mean_s": (
                    sum(result.plan_times_s) / len(result.plan_times_s) if result.plan_times_s else 0.0
                ),
            },
        )
    states.append(result.final_state)
    figure = plot_episode(
        directory / "episode.png",
        states,
        actions,
        goal,
        job.roll.epsilon,
        episode.first_frame,
        episode.last_frame,
        title=(
            f"dough {job.dough.name}, model {initial.label}, {job.roll.planner.kind}, goal "
            f"{to_inches(job.goal_length):.1f} in: {'reached' if result.reached else 'not reached'} "
            f"after {result.steps} steps"
        ),
    )
    return RollOutcome(episode=episode, directory=directory, figure=figure, session=session)
