"""`dough roll`: one episode towards a goal length (MPC, or any planner), recorded as a session and
drawn as a PNG."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from . import __version__
from .backends.hardware.dry_run import load_backend
from .config import ActionBounds, BackendConfig, DoughConfig, SimBackendConfig, WorkspaceConfig
from .config.collect import FramePolicy
from .config.planning import RollConfig
from .config.project import available_names, load_named
from .env import SessionRecorder, TruthRecorder, make_env
from .env.setup import check_goal_length, check_rig
from .errors import ConfigError, DataError, DoughError, PerceptionError, with_note
from .interrupt import signal_name, signal_of, until_done
from .loop import Episode, StepRecord, raise_on_fault, run_episode
from .models.initial import ModelSpec, initial_model, model_path, palpated_ends, stiffness_spec
from .perception.features import extract_state
from .planning import planner_class
from .policies import InitialModel, PlannerPolicy, make_policy
from .recording import SessionWriter, check_name, session_path
from .recording.roll_records import RollRecords
from .recording.schema import given_session
from .recording.write import refuse_existing
from .runs import build_manifest, on_data
from .stiffness import ForceModel, load_calibration_config, palpate_dough
from .units import MAX_SEED, counted, short_repr, to_inches

# The configs a roll's config.yaml holds, in its order.
_CONFIG_PARTS = ("dough", "bounds", "workspace", "backend", "roll")


@dataclass(frozen=True)
class RollJob:
    """Everything one `dough roll` depends on (lengths in metres).

    init: "model" starts from `model` (a name in DATA/models/ or a .json path; default: the dough's
    own when the planner needs one); "stiffness" blends models A and C by the dough's stiffness,
    `stiffness` (N/mm) or palpated first on `backend` with CONFIGS/calibration.yaml's protocol."""

    dough: DoughConfig
    roll: RollConfig
    backend: BackendConfig
    bounds: ActionBounds
    workspace: WorkspaceConfig
    goal_length: float
    seed: int = 0
    data_root: Path = Path("data")
    results_root: Path = Path("results/rolls")
    configs_dir: Path = Path("configs")
    session: str | None = None
    init: Literal["model", "stiffness"] = "model"
    model: str | None = None
    stiffness: float | None = None
    frames: FramePolicy = field(default_factory=lambda: FramePolicy(every=0))

    def resolved(self, model_label: str) -> str:
        """The resolved config as YAML, for the session's config.yaml."""
        parts = {name: getattr(self, name).model_dump(mode="json") for name in _CONFIG_PARTS}
        resolved = {**parts, "goal_length_m": self.goal_length, "model": model_label, "seed": self.seed}
        return yaml.safe_dump(resolved, sort_keys=False)


def load_roll_job(
    *,
    goal_length: float,
    dough: str = "A",
    roll: RollConfig,
    backend: Path | None = None,
    dry_run: bool = False,
    configs_dir: Path = Path("configs"),
    **options,
) -> RollJob:
    """A RollJob from CONFIGS: the dough, the action bounds, the workspace and the backend (the
    simulator's defaults unless `backend` names a file: a name in CONFIGS/backends/ or a path; with
    `dry_run` it must be a rig file, run as a dry run); `options` are RollJob's other fields.
    ConfigError before any work when the goal cannot be rolled from a fresh ball in the workspace
    (`env.setup.check_goal_length`), the action bounds do not fit the workspace or the ball, or the
    seed does not fit the 64-bit seed column of the session, or the session name is empty."""
    given_session(options.get("session"))
    if options.get("model") == "":  # else it would quietly stand for the dough's own model
        raise ConfigError("--model: empty; give a model's name or .json path, or leave the option out")
    dough_cfg = load_named(DoughConfig, "doughs", dough, configs_dir)
    bounds = load_named(ActionBounds, "top", "actions", configs_dir)
    workspace = load_named(WorkspaceConfig, "top", "workspace", configs_dir)
    check_rig(bounds, workspace, dough_cfg)
    goal_length = check_goal_length(goal_length, dough_cfg, workspace)
    seed = options.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"--seed {short_repr(seed)}: must be an integer from 0 to {MAX_SEED}")
    if dry_run and backend is None:
        raise ConfigError("--dry-run needs --backend RIG_FILE (kind: hardware), e.g. --backend rig")
    return RollJob(
        dough=dough_cfg, roll=roll, bounds=bounds, workspace=workspace, goal_length=goal_length,
        backend=SimBackendConfig() if backend is None else load_backend(backend, configs_dir, dry_run),
        configs_dir=configs_dir, **options,
    )  # fmt: skip


def choose_initial_model(job: RollJob, note: Callable[[str], None] = lambda _: None) -> InitialModel:
    """The model the episode starts from (see RollJob.init); `note` hears what was palpated."""
    if job.stiffness is not None and job.init != "stiffness":
        raise ConfigError("--stiffness is the known stiffness for --init stiffness; add --init stiffness or "
                          "drop --stiffness")  # fmt: skip
    if job.init == "stiffness":
        if job.model is not None:
            raise ConfigError("--init stiffness blends models A and C itself; drop --model")
        sigma = job.stiffness
        if sigma is not None and not 0 < sigma < np.inf:  # --stiffness takes 0 and inf; no dough is so
            raise ConfigError(
                f"--stiffness {sigma:g}: a stiffness must be a finite number above 0 N/mm, e.g. "
                "--stiffness 0.8"
            )
        if sigma is None:
            force = ForceModel.load(job.data_root / "calibration" / "force_model.json")
            palpated_ends(job.data_root)  # a blend end never palpated fails before the balls, not after
            # The dough rolled is the one palpated: on the roll's backend, not the calibration file's.
            calibration = load_calibration_config(job.configs_dir).model_copy(update={"backend": job.backend})
            est = palpate_dough(calibration, job.dough, force, extract_state)
            sigma = est.mean
            n = len(est.readings)
            spread = "one ball: no spread" if n == 1 else f"+/- {est.std:.3f} N/mm, {n} balls"
            note(f"palpated dough {job.dough.name}: {est.mean:.3f} N/mm ({spread})")
        spec, clipped = stiffness_spec(sigma, job.data_root)
        if clipped:
            note(f"warning: stiffness {clipped}")
        note(f"stiffness {sigma:.3f} N/mm -> beta = {spec.beta:.2f} (0: model A, 1: model C)")
    elif planner_class(job.roll).needs_model or job.model is not None:
        ref = job.model or job.dough.name
        own = model_path(ref, job.data_root)
        collectable = ref in available_names("collect", job.configs_dir)
        if job.model is None and not own.exists() and not collectable:  # B: no sessions to train it on
            raise DataError(
                f"{own}: dough {ref} has no trained model of its own; pass --model NAME (a model in "
                f"{own.parent}/, e.g. --model A), --init stiffness (blend models A and C by its "
                f"stiffness) or a planner without a model, or collect and train it: "
                f"{on_data(f'dough train --dough {ref}', job.data_root)}"
            )
        spec = ModelSpec("trained", ref, ref=ref)
    else:
        spec = ModelSpec("none", "none")
    return initial_model(spec, job.data_root)


@dataclass(frozen=True)
class RollOutcome:
    episode: Episode
    initial: InitialModel
    refits: int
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


def _recording_steps(
    records: RollRecords | None, policy: PlannerPolicy, on_step: Callable[[StepRecord, bool], None] | None
) -> Callable[[StepRecord], None]:
    """`on_step`, told whether the model was refitted after the step (a refit that was due is
    skipped while there are too few rows to fit), after the step's plan (a planner with a model) and
    a refit due after it have gone to `records` (None: they are not recorded)."""
    offline = 0 if policy.initial.offline is None else len(policy.initial.offline)
    refits = [policy.refits]

    def recorded(step: StepRecord) -> None:
        refitted, refits[0] = policy.refits > refits[0], policy.refits
        plan = policy.last_plan  # the plan this step executed the first action of
        if records is not None and policy.planner.needs_model and plan is not None:
            records.plan(step.step, plan.actions, plan.predicted)
        if records is not None and step.refit_after and policy.schedule is not None:
            # the refit's on-policy rows are every roll so far: the first step + 1 of transitions.csv
            records.refit(step.step, refitted, offline, step.step + 1, policy.schedule.weight)
        if on_step is not None:
            on_step(step, refitted)

    return recorded


def roll(
    job: RollJob,
    initial: InitialModel | None = None,
    *,
    on_step: Callable[[StepRecord, bool], None] | None = None,
    note: Callable[[str], None] = lambda _: None,
    on_start: Callable[[str, Path], None] = lambda label, directory: None,
    argv: list[str] | None = None,
    records: bool = True,
) -> RollOutcome:
    """Run the episode (the initial model from `choose_initial_model` unless given), write
    `<results>/<backend>/<dough>/<session>/` (meta.json, config.yaml, transitions.csv as it goes,
    episodes.csv, first and last frames, episode.png; with `records`, also what the viewer shows of
    the plans, refits and true states: recording.roll_records) and return what happened. The
    session's other files are the same bytes with or without `records`. `on_start` hears the
    initial model's label and the session's folder before the first roll, `on_step` each executed
    step and whether the model was refitted after it."""
    from .plots import plot_episode  # here, not at the top: `dough compare` workers never draw

    if initial is None:
        initial = choose_initial_model(job, note)
    policy = make_policy(job.roll, job.bounds, initial)  # ConfigError first: a planner without its model
    backend_kind = job.backend.kind
    parent = session_path(job.results_root, backend_kind, job.dough.name, "x").parent
    base = f"{job.dough.name}-{job.roll.planner.kind}-{job.goal_length * 1e3:.0f}mm-s{job.seed}"
    if given_session(job.session) is None:
        session = _free_session_name(parent, base)
    else:
        session = check_name("session", job.session)
        refuse_existing(parent / session, "roll")  # before the world is built: nothing is rolled
    env = make_env(
        job.backend, job.dough, job.bounds, job.workspace, goal_length=job.goal_length, roll=job.roll,
        true_state=records,
    )  # fmt: skip
    goal = env.goal
    meta = {
        "kind": "roll", "session": session, "dough": job.dough.name, "backend": backend_kind,
        "seed": job.seed, "goal_length_m": job.goal_length, "goal": {"l": goal.l, "w": goal.w, "h": goal.h},
        "model": initial.label, "planner": job.roll.planner.kind,
        "manifest": build_manifest(job.seed, argv), "version": __version__,
    }  # fmt: skip
    directory = parent / session
    on_start(initial.label, directory)
    with (
        env,
        SessionWriter.create(directory, meta, job.resolved(initial.label)) as writer,
        RollRecords(directory) as extra,  # it makes no file until it is given a row
    ):
        recorder = SessionRecorder(
            env, writer, session=session, dough=job.dough.name, backend=backend_kind, frames=job.frames,
            ends=True,
        )  # fmt: skip
        world = TruthRecorder(recorder, extra.state, extra.rig) if records else recorder
        stepped = _recording_steps(extra if records else None, policy, on_step)
        try:
            episode = run_episode(world, policy, seed=job.seed, on_step=stepped)
            if episode.first_frame is None:  # lost before the first step: no frame to roll or draw
                raise PerceptionError(
                    "the camera finds no dough in the first frame of the fresh ball "
                    f"(dough {job.dough.name} at workspace.center): check that the camera sees the workspace "
                    "(the simulator's backend.camera position, look_at, min_range and max_range; a rig's "
                    "camera.world_from_camera)"
                )
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP: the session says which
            stopped_by = signal_name(signal_of(exc))
            until_done(lambda: writer.update_meta(status="interrupted", interrupted=stopped_by))
            raise
        # e.g. a replay asked for a roll it did not record, a full disk, output piped into `head`:
        # the session says so
        except (DoughError, OSError) as exc:
            writer.update_meta(status="failed", error=str(exc))
            n = len(writer.recorded_lines())
            kept = f"session {directory} kept ({counted(n, 'step')}; meta.json says why it stopped)"
            raise with_note(exc, kept) from exc
        result = episode.result
        writer.update_meta(
            status="complete",
            result={
                "steps": result.steps, "reached": result.reached, "reason": result.reason,
                "final_distance_m": result.final_distance,
                "final_state": result.final_state.as_array().tolist(),
                "refits": policy.refits,
                "plan_time_mean_s": float(np.mean(result.plan_times_s)) if result.plan_times_s else 0.0,
            },
        )  # fmt: skip
    raise_on_fault(episode, f"every completed step is in {directory / 'transitions.csv'}")
    actions = [(s.transition.action.ell, s.transition.action.delta) for s in episode.steps]
    figure = plot_episode(
        directory / "episode.png", episode.states, actions, goal, job.roll.epsilon, episode.first_frame,
        episode.last_frame, first_features=episode.first_features, last_features=episode.last_features,
        title=(
            f"dough {job.dough.name}, model {initial.label}, {job.roll.planner.kind}, goal "
            f"{to_inches(job.goal_length):.1f} in: {'reached' if result.reached else 'not reached'} "
            f"after {counted(result.steps, 'step')}"
        ),
    )  # fmt: skip
    return RollOutcome(episode, initial, policy.refits, directory, figure, session)
