"""`dough compare`: run every trial of an experiment not yet on disk, on any executor.

`run_trial` is the pure function each executor calls: one spec in, one finished trial's rows out.
`run_experiments` plans the trials of one or more experiments (plan.py), skips those their results
folders already hold (store.py), runs the rest on one executor and puts every row on disk as its
trial finishes.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config.experiments import CompareExperiment
from ..env import make_env
from ..errors import ConfigError
from ..loop import raise_on_fault, run_episode
from ..models.initial import ModelSpec, initial_model, model_path
from ..policies import InitialModel, make_policy
from ..runs import build_manifest
from ..units import METRES_PER, counted
from .executors import check_executor, execute
from .plan import (
    TrialSpec,
    caps_of,
    fingerprint,
    fingerprint_as_read_now,
    plan_trials,
    resolve_conditions,
    sort_key_for,
)
from .store import ResultStore

INCH = METRES_PER["in"]


@dataclass(frozen=True)
class TrialResult:
    """A finished trial as the rows the store writes: trials.csv, steps.csv, endings.csv."""

    trial: dict[str, Any]
    steps: tuple[dict[str, Any], ...]
    ending: dict[str, Any]


# ------------------------------------------------------------------------------------------ worker
@functools.lru_cache(maxsize=16)
def _cached_initial_model(spec: ModelSpec, data_root: str, stamp: tuple[int, ...]) -> InitialModel:
    """Loading a model reads its dough's sessions too; a worker runs many trials of few models.
    `stamp` (the model files' mtimes) keys the cache so a retrained model is never served stale."""
    del stamp
    return initial_model(spec, data_root)


def trial_model(spec: ModelSpec, data_root: str) -> InitialModel:
    paths = [model_path(r, data_root) for r in spec.files]
    stamp = tuple(p.stat().st_mtime_ns if p.exists() else -1 for p in paths)
    return _cached_initial_model(spec, data_root, stamp)


def one_blas_thread():
    from threadpoolctl import threadpool_limits  # a dependency of scikit-learn

    return threadpool_limits(limits=1)


def run_trial(spec: TrialSpec) -> TrialResult:
    """Roll one fresh ball to the goal and return its rows (lengths in metres, times in seconds)."""
    policy = make_policy(spec.roll, spec.bounds, trial_model(spec.model, spec.data_root))
    env = make_env(
        spec.backend, spec.dough, spec.bounds, spec.workspace, goal_length=spec.goal_in * INCH, roll=spec.roll
    )
    # One BLAS thread in every executor: N workers x N BLAS threads would oversubscribe the cores,
    # and one setting everywhere keeps the arithmetic, and so the results, the same on each executor.
    with one_blas_thread(), env:
        episode = run_episode(env, policy, seed=spec.seed)
    raise_on_fault(episode, "the trials finished before it are in the results folder")
    r = episode.result
    ids = {"experiment": spec.experiment, "condition": spec.condition, "dough": spec.dough.name}
    ids_goal = {**ids, "goal_in": float(spec.goal_in), "trial": spec.trial}
    fs = r.final_state
    trial = {
        **ids_goal, "model_init": spec.model.label, "planner": spec.roll.planner.kind, "seed": spec.seed,
        "steps": r.steps, "reached": bool(r.reached), "final_l": fs.l, "final_w": fs.w, "final_h": fs.h,
        "final_distance": float(r.final_distance),
        "plan_time_mean_s": float(np.mean(r.plan_times_s)) if r.plan_times_s else 0.0,
    }  # fmt: skip
    steps = tuple(
        {
            **ids_goal, "step": s.step, "l": t.state.l, "w": t.state.w, "h": t.state.h, "ell": t.action.ell,
            "delta": t.action.delta, "alpha": t.alpha, "l_next": t.next_state.l, "w_next": t.next_state.w,
            "h_next": t.next_state.h, "plan_time_s": float(s.plan_time_s),
        }
        for s in episode.steps
        for t in (s.transition,)
    )  # fmt: skip
    ending = {**ids_goal, "reason": r.reason, "refits": policy.refits}
    return TrialResult(trial, steps, ending)


# ------------------------------------------------------------------------------------------ running
_PACKAGE = Path(__file__).resolve().parents[1]


def code_digest() -> str:
    """sha256 over the package's Python source: what a results folder records as "the code", since
    a git commit says nothing about uncommitted edits."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(path.relative_to(_PACKAGE).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


@dataclass(frozen=True)
class ExperimentRun:
    directory: Path
    total: int  # trials in the plan
    executed: int  # trials run by this call
    skipped: int  # trials already on disk
    warnings: tuple[str, ...] = ()  # e.g. the code changed since the folder's first trials


# Rough cost of one step relative to a random or heuristic one, for ordering the trials only
# (`make bench`: a simulated roll with its frame about 16 ms, a CEM plan about 2 ms, a Powell plan
# about 14 ms at H = 10). The weights are not fitted: they only have to put the long trials first.
_PLAN_COST = {"random": 1.0, "heuristic": 1.0, "cem": 1.1, "powell": 3.0}


def expected_cost(spec: TrialSpec) -> float:
    """A guess at a trial's run time, for scheduling only: plan cost x horizon share x step cap."""
    kind = spec.roll.planner.kind
    per_step = _PLAN_COST.get(kind, 1.0) * (spec.roll.horizon / 10.0 if kind == "powell" else 1.0)
    return per_step * spec.roll.max_steps * (1.0 + spec.goal_in / 10.0)


@dataclass
class _Pending:
    """One experiment of a run: its plan, its open results folder, and the trials still to do."""

    n_trials: int  # per goal
    specs: list[TrialSpec]
    store: ResultStore
    todo: list[TrialSpec]


def run_experiments(
    experiments: list[tuple[CompareExperiment, str]],
    *,
    configs_dir: Path | str = "configs",
    data_root: Path | str = "data",
    results_root: Path | str = "results",
    executor: str = "serial",
    workers: int | None = None,
    address: str | None = None,
    trials: int | None = None,
    progress: Callable[[int, int, TrialResult | None], None] | None = None,
    argv: list[str] | None = None,
) -> list[ExperimentRun]:
    """Run every trial not yet in RESULTS/<name>/trials.csv of each (experiment, source file), all on
    one executor: the trials of every experiment share one pool, so no core waits for the last trial
    of one experiment while another's are still to do. `progress(done, total, last)` counts over all
    of them. Every plan is made, and every config checked, before the first trial runs. Tables and
    figures are made by the caller (`write_outputs`)."""
    names = [cfg.name for cfg, _ in experiments]
    twice = next((name for name in names if names.count(name) > 1), None)
    if twice is not None:
        sources = ", ".join(source for cfg, source in experiments if cfg.name == twice)
        raise ConfigError(
            f"{sources}: each is experiment {twice}, whose results go to one folder "
            f"({Path(results_root) / twice}); give each file a name of its own, or name a file once"
        )
    check_executor(executor, workers, address)
    plans = []
    for cfg, source in experiments:
        n_trials = cfg.trials if trials is None else trials
        if n_trials < 1:
            raise ConfigError(f"--trials {n_trials}: must be at least 1")
        if cfg.backend.kind == "hardware" and executor != "serial":
            raise ConfigError(
                f"{source}: backend hardware: one rig runs one trial at a time; use --executor serial"
            )
        conditions = resolve_conditions(cfg, source=source, configs_dir=configs_dir, data_root=data_root)
        plans.append((cfg, n_trials, conditions, plan_trials(cfg, conditions, data_root, n_trials)))
    # Every store holds its folder's lock from here until the runs are counted, and lets go of it
    # however this ends (a failed open of a later store included).
    with contextlib.ExitStack() as stores:
        pending: dict[str, _Pending] = {}
        for cfg, n_trials, conditions, specs in plans:
            manifest = {**build_manifest(cfg.seed, argv), "executor": executor, "trials": n_trials}
            fp = {**fingerprint(cfg, conditions), "caps": caps_of(conditions)}
            store = stores.enter_context(
                ResultStore.open(Path(results_root) / cfg.name, fp, manifest, sort_key_for(conditions),
                                 code=code_digest(), read_now=fingerprint_as_read_now)
            )  # fmt: skip
            todo = [s for s in specs if not store.done(s.key)]
            pending[cfg.name] = _Pending(n_trials, specs, store, todo)
        return _run_pending(pending, executor, workers, address, progress)


def _run_pending(pending, executor, workers, address, progress) -> list[ExperimentRun]:
    """Run every pending experiment's remaining trials in one pool, each row to its store as its
    trial finishes, and count what each run did."""
    todo = [spec for p in pending.values() for spec in p.todo]
    if executor != "serial":
        # Workers take trials in submission order: the long ones first, so none is left running
        # alone at the end. trials.csv is written in plan order whatever the completion order.
        todo.sort(key=expected_cost, reverse=True)
    total = sum(len(p.specs) for p in pending.values())
    done = total - len(todo)
    if progress is not None:
        progress(done, total, None)
    try:
        for result in execute(todo, run_trial, executor=executor, workers=workers, address=address):
            pending[result.trial["experiment"]].store.append(result.trial, result.steps, result.ending)
            done += 1
            if progress is not None:
                progress(done, total, result)
    finally:
        for p in pending.values():
            p.store.rewrite()
    runs = []
    for p in pending.values():
        warnings = list(p.store.warnings)
        beyond = len(set(p.store.trials) - {s.key for s in p.specs})
        if beyond > 0:
            warnings.append(
                f"{p.store.directory} also holds {counted(beyond, 'trial')} beyond the {p.n_trials} per goal "
                "asked for; the tables and figures use every trial in it"
            )
        executed = sum(1 for s in p.todo if p.store.done(s.key))
        runs.append(
            ExperimentRun(directory=p.store.directory, total=len(p.specs), executed=executed,
                          skipped=len(p.specs) - len(p.todo), warnings=tuple(warnings))
        )  # fmt: skip
    return runs


def write_outputs(cfg: CompareExperiment, directory: Path | str):
    """summary.csv, README.md and the figure from what `directory` holds; (summary path, summary,
    figure path or None when no trial has finished yet)."""
    from ..plots import save_figure
    from .figures import compare_figure
    from .tables import read_steps, read_trials, write_summary

    directory = Path(directory)
    summary_path, summary = write_summary(directory, cfg.name, cfg.description)
    if summary.empty:
        return summary_path, summary, None
    fig = compare_figure(cfg, summary, read_trials(directory), read_steps(directory))
    return summary_path, summary, save_figure(fig, directory / f"{cfg.name}.png")
