"""`dough roll`: one MPC episode towards a goal length (thin: parse, load configs, call `rolling.roll`)."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import typer

from ..interrupt import interruptible
from ..units import counted, parse_length, to_inches
from . import common

if TYPE_CHECKING:
    from ..loop import StepRecord

HELP = (
    "Roll a fresh dough ball towards a log of --goal length with MPC (paper Sec. IV-F): observe, "
    "plan with the model, execute the first action, record; refit the model every T steps on its "
    "training data plus this episode's rows (weighted 10x) unless --no-refit.\n\n"
    "Prints one line per step and a summary; writes the episode as a session under "
    "RESULTS/<backend>/<dough>/<session>/ (transitions.csv, meta.json, first/last frames; for `dough view` "
    "the plans, refits and, on the simulator, true states in plans.csv, refits.csv, truth.csv, on the "
    "rig its moves and gripper in rig.csv; every frame and view.rrd with --view save) and episode.png. "
    "Defaults: dough A, model A, the simulator, "
    "planner and settings from CONFIGS/roll/default.yaml.\n\n"
    "Ctrl-C stops the episode (exit 130; SIGTERM 143, SIGHUP 129; on the rig the arm is stopped first) "
    "with every executed step in the session's transitions.csv; a roll is not resumed: run it again."
)

PlannerKind = Literal["random", "heuristic", "cem", "powell"]
InitKind = Literal["model", "stiffness"]

GoalOption = common.option(str, "--goal", "-g", help="Goal log length with a unit: 6in, 15cm, 150mm, 0.15m.")
DoughOption = common.option(str, "--dough", "-d", metavar="NAME", help="Dough to roll (CONFIGS/doughs/).")
ModelOption = common.option(str | None, "--model", "-m", metavar="NAME|PATH", help="Initial model: a name in "
    "DATA/models/ or a .json path (default: the dough's own). Not needed by the random and heuristic "
    "planners.")  # fmt: skip
PlannerOption = common.option(PlannerKind | None, "--planner", "-p", help="Planner; another kind than the "
    "config's starts from its defaults, as --set planner.kind=KIND does.")  # fmt: skip
InitOption = common.option(InitKind, "--init", help="model: start from --model; stiffness: blend models A "
    "and C by the dough's stiffness (paper eq. 4.1), palpated first unless --stiffness is "
    "given.")  # fmt: skip
StiffnessOption = common.option(float | None, "--stiffness", min=0.0, metavar="N/MM", help="Known stiffness "
    "for --init stiffness.")  # fmt: skip
RefitOption = common.option(bool | None, "--refit/--no-refit", help="Refit the model every T steps (default: "
    "the config's).")  # fmt: skip
ConfigOption = common.option(Path | None, "--config", "-c", metavar="PATH", help="Roll config (default: "
    "CONFIGS/roll/default.yaml), or a roll session's config.yaml (its roll: part).")  # fmt: skip
SeedOption = common.option(int, "--seed", min=0, help="The episode's one seed.")
SessionOption = common.option(str | None, "--session", metavar="NAME", help="Session name (default: derived, "
    "never reused).")  # fmt: skip
ResultsOption = common.option(Path, "--results", metavar="DIR", help="Where roll sessions go.")
DataOption = common.option(Path, "--data", metavar="DIR", help="Data folder: the models in DIR/models/, "
    "the sessions a refit reads (DIR/<backend>/<dough>/), and for --init stiffness DIR/calibration/ (the "
    "force model, stiffness.json); roll sessions go to --results.")  # fmt: skip


def _print_step(step: StepRecord, refitted: bool) -> None:
    t = step.transition
    s, n, a = t.state, t.next_state, t.action
    # A due refit keeps the model while the offline and on-policy rows are too few to fit one.
    refit = "  [refit]" if refitted else "  [refit skipped: too few rows, model kept]"
    typer.echo(
        f"step {step.step + 1:3d}  l {to_inches(s.l):5.2f} -> {to_inches(n.l):5.2f} in  "
        f"w {to_inches(n.w):4.2f} in  h {to_inches(n.h):4.2f} in | ell {a.ell * 1e3:5.1f} mm  "
        f"delta {a.delta * 1e3:5.1f} mm  alpha {t.alpha:+d} | "
        f"to goal {to_inches(step.distance_after):5.2f} in | plan {step.plan_time_s * 1e3:7.1f} ms"
        + (refit if step.refit_after else "")
    )


def _interrupted_after(exc: BaseException, directory: Path, n: int) -> typer.Exit:
    """The line for an interrupt after the session was made: during the episode, or once it had
    ended and was recorded complete, while its figure was drawn."""
    from ..errors import DoughError
    from ..recording.read import read_meta

    try:
        meta = read_meta(directory)
    except DoughError:  # a folder not yet given its meta.json
        meta = {}
    result = meta.get("result") if meta.get("status") == "complete" else None
    if not isinstance(result, dict):
        kept = f"every completed step is in {directory / 'transitions.csv'} (a roll is one episode and is " \
            "not resumed: run it again)"  # fmt: skip
        return common.interrupted(exc, f" after {counted(n, 'step')}; {kept}")
    outcome = "reached" if result.get("reached") else f"NOT reached: {result.get('reason')}"
    return common.interrupted(
        exc, f" after the episode ended ({counted(n, 'step')}, {outcome}), while drawing "
        f"{directory / 'episode.png'}; the session {directory} is complete but for that figure",
    )  # fmt: skip


SetOption = common.set_option("--set horizon=5 or --set planner.xtol=0.001")
ConfigsOption = common.configs_option(
    "DIR/roll/default.yaml (without --config), DIR/doughs/<--dough>.yaml, DIR/actions.yaml and "
    "DIR/workspace.yaml"
)


@common.handles_errors
@interruptible
def command(
    goal: GoalOption,
    dough: DoughOption = "A",
    model: ModelOption = None,
    planner: PlannerOption = None,
    init: InitOption = "model",
    stiffness: StiffnessOption = None,
    refit: RefitOption = None,
    config: ConfigOption = None,
    backend: common.BackendOption = None,
    dry_run: common.DryRunOption = False,
    seed: SeedOption = 0,
    session: SessionOption = None,
    overrides: SetOption = None,
    configs: ConfigsOption = Path("configs"),
    data: DataOption = Path("data"),
    results: ResultsOption = Path("results/rolls"),
    view: common.ViewOption = "off",
) -> None:
    from ..backends.hardware.dry_run import output_root, resolve_backend
    from ..config.collect import FramePolicy
    from ..config.planning import RollConfig, load_roll_config
    from ..config.project import resolve_config
    from ..planning import planner_class
    from ..recording.lock import report_to
    from ..rolling import load_roll_job, roll
    from ..view import check_view_mode

    goal_length = parse_length(goal, "--goal")
    check_view_mode(view)  # before the episode: a missing viz extra must not cost a roll
    # The view shows every step's frame, so a viewed roll keeps them all, not the first and last only.
    kept = {} if view == "off" else {"frames": FramePolicy(every=1)}
    rig, overrides = resolve_backend(backend, overrides, configs, dry_run, RollConfig)
    roll_path = config if config is not None else resolve_config("roll", "default", configs)
    job = load_roll_job(
        goal_length=goal_length, dough=dough, roll=load_roll_config(roll_path, planner, refit, overrides),
        backend=rig, dry_run=dry_run, configs_dir=configs, seed=seed, data_root=data,
        session=session, init=init, model=model, stiffness=stiffness, **kept,
    )  # fmt: skip
    job = replace(job, results_root=output_root(results, job.backend, dry_run))
    r_cfg = job.roll
    every = "step" if r_cfg.refit_every == 1 else f"{r_cfg.refit_every} steps"
    mode = f"refit every {every}" if r_cfg.refit else "fixed model"
    mode = mode if planner_class(r_cfg).needs_model else "it plans without a model"
    steps = []
    made: list[Path] = []  # the folder `roll` records into, once it has one

    def on_start(label: str, directory: Path) -> None:
        made.append(directory)
        typer.echo(
            f"rolling dough {dough} to {to_inches(goal_length):.2f} in with {r_cfg.planner.kind}, model "
            f"{label}, {mode}"
        )

    def on_step(step: StepRecord, refitted: bool) -> None:
        steps.append(step)
        _print_step(step, refitted)

    try:
        with report_to(lambda line: typer.echo(line, err=True)):
            outcome = roll(job, on_step=on_step, note=typer.echo, argv=sys.argv, on_start=on_start)
    except KeyboardInterrupt as exc:
        # before the session was made, or while it was, which takes a cut folder away again
        if not made or not made[0].is_dir():
            raise common.interrupted(exc, " before the first roll; nothing was written") from None
        raise _interrupted_after(exc, made[0], len(steps)) from None
    r = outcome.episode.result
    fs, g = r.final_state, r.goal
    typer.echo(
        f"{'reached' if r.reached else 'NOT reached'} ({r.reason}{': ' + r.detail if r.detail else ''}) "
        f"after {counted(r.steps, 'step')}; final "
        f"l {to_inches(fs.l):.2f} w {to_inches(fs.w):.2f} h {to_inches(fs.h):.2f} in vs goal "
        f"l {to_inches(g.l):.2f} w {to_inches(g.w):.2f} h {to_inches(g.h):.2f} in, distance "
        f"{to_inches(r.final_distance):.2f} in (epsilon {to_inches(r_cfg.epsilon):.2f} in)"
    )
    typer.echo(f"session: {outcome.directory}  figure: {outcome.figure}")
    common.show_view(outcome.directory, view)
