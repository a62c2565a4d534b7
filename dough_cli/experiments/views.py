"""`dough compare --view`: one trial of each condition recorded as a roll session and shown in the
Rerun viewer.

A trial keeps no session (its rows go to trials.csv and steps.csv, without frames), so the trial
to be seen, trial 0 of each condition at its first goal, is rolled again as `dough roll` rolls:
the same dough, settings, model and seed, with every frame and the plans, refits and true states
beside them, into RESULTS/<experiment>/views/<backend>/<dough>/<condition>-<goal>in-t0/. A simulated
trial is deterministic, so the session is that trial step for step: its steps and final state are
checked against the trial's row of trials.csv. An existing session of a complete earlier view is
shown again, not rolled again.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..config.collect import FramePolicy
from ..config.experiments import CompareExperiment
from ..errors import ConfigError, DataError
from ..recording import META_FILE, check_name, read_meta
from ..units import METRES_PER
from .plan import TrialSpec, plan_trials, resolve_conditions
from .tables import read_trials

VIEWS_FOLDER = "views"


@dataclass(frozen=True)
class TrialView:
    """The session of one viewed trial and where its recording went (None: sent to a viewer)."""

    condition: str
    dough: str
    session: Path
    recording: Path | None


def view_specs(
    cfg: CompareExperiment, *, source: str, configs_dir: Path | str, data_root: Path | str
) -> list[TrialSpec]:
    """The trial each condition is viewed by: trial 0 at its first goal. ConfigError for a backend
    other than the simulator: viewing rolls the trial again, which on a rig means another ball."""
    if cfg.backend.kind != "sim":
        raise ConfigError(
            f"{source}: backend {cfg.backend.kind}: --view rolls trial 0 of each condition again, which only "
            "the simulator repeats exactly; drop --view (a rig's roll is viewed with dough roll --view save)"
        )
    conditions = resolve_conditions(cfg, source=source, configs_dir=configs_dir, data_root=data_root)
    specs = [s for s in plan_trials(cfg, conditions, data_root, 1) if s.goal_index == 0]
    for spec in specs:  # a label near its length limit leaves no room for the session name's suffix
        check_name(f"{source}: condition {spec.condition}: the view's session", view_session(spec))
    return specs


def view_session(spec: TrialSpec) -> str:
    """The name of the session a viewed trial is rolled into: <condition>-<goal>in-t<trial>."""
    return f"{spec.condition}-{spec.goal_in:g}in-t{spec.trial}"


def _result(directory: Path) -> dict | None:
    """The `result` of a complete session's meta.json; None for no session or an incomplete one
    (DataError for a damaged meta.json)."""
    if not (directory / META_FILE).is_file():
        return None
    meta = read_meta(directory)
    return meta.get("result") if meta.get("status") == "complete" else None


def _check_against_trial(spec: TrialSpec, directory: Path, result: dict, trials, trials_csv: Path) -> None:
    """DataError unless the session rolled as the trial's row of trials.csv says it did."""
    steps, final_l = int(result["steps"]), float(result["final_state"][0])
    row = trials[
        (trials["condition"] == spec.condition) & (trials["dough"] == spec.dough.name)
        & (trials["goal_in"] == float(spec.goal_in)) & (trials["trial"] == spec.trial)
    ]  # fmt: skip
    if row.empty:
        raise DataError(
            f"{trials_csv}: no row of {spec.condition} (dough {spec.dough.name}, "
            f"{spec.goal_in:g} in, trial {spec.trial}) to check its view against; run "
            "compare again without --view to finish its trials"
        )
    want_steps, want_l = int(row["steps"].iloc[0]), float(row["final_l"].iloc[0])
    if steps != want_steps or not math.isclose(final_l, want_l, rel_tol=1e-9, abs_tol=1e-12):
        raise DataError(
            f"{directory}: the viewed trial took {steps} steps to l = {final_l!r} m, but trials.csv of "
            f"{spec.experiment} says {want_steps} steps to {want_l!r} m: the results were made with "
            "other code or data; remove the views folder and run compare again"
        )


def view_trials(
    cfg: CompareExperiment,
    mode: str,
    *,
    source: str,
    configs_dir: Path | str = "configs",
    data_root: Path | str = "data",
    results_root: Path | str = "results",
    note: Callable[[str], None] = lambda _: None,
) -> list[TrialView]:
    """Roll (or find) the viewed trial of each condition of `cfg` and show it (`view.show_run`:
    `mode` save writes each session's view.rrd, live sends it to a viewer)."""
    from ..rolling import RollJob, roll
    from ..view import check_view_mode, show_run
    from .runner import one_blas_thread, trial_model

    check_view_mode(mode)
    if mode == "off":
        return []
    results_dir = Path(results_root) / cfg.name
    trials_csv = results_dir / "trials.csv"
    if not trials_csv.is_file():
        raise DataError(
            f"{trials_csv}: not found; --view checks each viewed trial against it, so the "
            "experiment's trials must run first"
        )
    trials = read_trials(results_dir)
    views = []
    for spec in view_specs(cfg, source=source, configs_dir=configs_dir, data_root=data_root):
        session = view_session(spec)
        job = RollJob(
            dough=spec.dough, roll=spec.roll, backend=spec.backend, bounds=spec.bounds,
            workspace=spec.workspace, goal_length=spec.goal_in * METRES_PER["in"], seed=spec.seed,
            data_root=Path(spec.data_root), results_root=results_dir / VIEWS_FOLDER,
            configs_dir=Path(configs_dir), session=session, frames=FramePolicy(every=1),
        )  # fmt: skip
        directory = results_dir / VIEWS_FOLDER / spec.backend.kind / spec.dough.name / session
        result = _result(directory)
        if result is None:
            if directory.exists():
                raise DataError(
                    f"{directory}: an incomplete view of an interrupted run; remove that folder and run "
                    "compare --view again"
                )
            note(f"{cfg.name}: rolling {spec.condition} (dough {spec.dough.name}, {spec.goal_in:g} in, "
                 f"trial {spec.trial}) again to view it")  # fmt: skip
            # one BLAS thread, as every trial runs: the same arithmetic, so the same trial
            with one_blas_thread():
                roll(job, trial_model(spec.model, spec.data_root))
            result = _result(directory)
        _check_against_trial(spec, directory, result, trials, trials_csv)
        shown = show_run(directory, mode, note=note)
        recording = shown.path if shown is not None else None
        views.append(TrialView(spec.condition, spec.dough.name, directory, recording))
    return views
