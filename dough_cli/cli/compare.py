"""`dough compare`: run an experiment file (thin: parse, load, call `experiments`)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from ..errors import ConfigError
from ..experiments import FAILED_TRIALS_RULE
from ..interrupt import interruptible
from ..units import counted
from .common import ViewKind, handles_errors, interrupted, option, progress_bar

if TYPE_CHECKING:
    from ..experiments.runner import TrialResult

HELP = (
    "Run an experiment of the paper (Sec. VI): every condition x goal x trial of an experiment file "
    "(a name in CONFIGS/experiments/, e.g. fig2_planners, or a path), each trial an MPC episode on a "
    "fresh ball with its own seed, derived from the experiment's seed and its (condition, goal, "
    "trial) index. Several files run their trials together on one executor (`dough compare "
    "fig2_planners fig3a_fixed_vs_iterative -x process`), which keeps every core busy to the end; "
    "each still gets its own folder and the same files as when run alone.\n\n"
    "Writes RESULTS/<experiment>/: trials.csv (one row per trial), steps.csv (every step), "
    "endings.csv (why each trial ended), summary.csv (mean steps with a 95 % CI and success rate per "
    "condition and goal), README.md, experiment.json and <experiment>.png. "
    + FAILED_TRIALS_RULE
    + "\n\nResumable: a rerun skips the trials already in trials.csv; a killed run loses only the "
    "trials in flight. All executors write the same files, except the wall-clock plan-time columns. "
    "An experiment of kind `actions` (fig4_actions) runs nothing: it draws the actions recorded by "
    "the experiments it names."
)

ExecutorKind = Literal["serial", "process", "ray"]

SetOption = option(list[str] | None, "--set", metavar="KEY.PATH=VALUE", help="Override one field of every "
    "experiment file given, e.g. --set roll.overrides.max_steps=30 or --set seed=5; the value is read as "
    "YAML. Repeat for more fields. Results made with other settings are refused: use another "
    "--results.")  # fmt: skip
ConfigsOption = option(Path, "--configs", metavar="DIR", help="Folder of the named config files: "
    "experiments/, roll/, doughs/, actions.yaml, workspace.yaml.")  # fmt: skip
ConfigArgument = Annotated[list[str], typer.Argument(metavar="CONFIG", help="Experiments: names in "
    "CONFIGS/experiments/ (fig2_planners) or YAML paths. Actions experiments (fig4_actions) run after the "
    "others.")]  # fmt: skip
ExecutorOption = option(ExecutorKind, "--executor", "-x", help="Where trials run: serial (this process), "
    "process (a local process pool), ray (a Ray cluster; needs the `distributed` extra).")  # fmt: skip
WorkersOption = option(int | None, "--workers", "-j", min=1, help="Processes for --executor process "
    "(default: all CPUs), CPUs of a local Ray cluster.")  # fmt: skip
AddressOption = option(str | None, "--address", metavar="ADDR", help="Ray cluster to connect to (e.g. "
    "ray://host:10001 or auto); default: start a local one. The cluster's nodes need dough-cli installed and "
    "DATA readable.")  # fmt: skip
TrialsOption = option(int | None, "--trials", "-n", min=1, help="Trials per condition and goal instead of "
    "the file's (quick runs); a later run with more trials adds to the same results.")  # fmt: skip
DataOption = option(Path, "--data", metavar="DIR", help="Data folder: trained models in DIR/models/, the "
    "collected sessions refits use, DIR/calibration/stiffness.json.")  # fmt: skip
ResultsOption = option(Path, "--results", metavar="DIR", help="Results go to DIR/<experiment>/.")
CompareViewOption = option(ViewKind, "--view", help="Once the trials are done, roll trial 0 of each "
    "condition at its first goal again as a session of its own, with every frame, in "
    "RESULTS/<experiment>/views/, and show it in the Rerun viewer: live (a viewer, or saved where there "
    "is no display), save (each session's view.rrd), off. The simulator only. Needs the viz extra: "
    "pip install -e '.\\[viz]'.")  # fmt: skip


def _print_summary(summary) -> None:
    for r in summary.itertuples():
        ci = "" if r.ci95_steps != r.ci95_steps else f" +- {r.ci95_steps:.1f}"
        only = "" if r.reached in (0, r.n) else f"  (reached only: {r.mean_steps_reached:.1f})"
        typer.echo(
            f"{r.condition:>12s}  dough {r.dough}  goal {r.goal_in:4g} in  reached {r.reached:2d}/{r.n:<2d}  "
            f"steps {r.mean_steps:5.1f}{ci}{only}"
        )


@handles_errors
@interruptible
def command(
    config: ConfigArgument,
    executor: ExecutorOption = "serial",
    workers: WorkersOption = None,
    address: AddressOption = None,
    trials: TrialsOption = None,
    overrides: SetOption = None,
    configs: ConfigsOption = Path("configs"),
    data: DataOption = Path("data"),
    results: ResultsOption = Path("results"),
    view: CompareViewOption = "off",
) -> None:
    from ..config.experiments import ActionsExperiment, load_experiment
    from ..config.project import resolve_config
    from ..recording.lock import report_to

    loaded = []
    for name in config:
        path = resolve_config("experiments", name, configs)
        loaded.append((path, load_experiment(path, configs_dir=configs, overrides=overrides or [])))
    runs = [(cfg, str(path)) for path, cfg in loaded if not isinstance(cfg, ActionsExperiment)]
    if view != "off":  # before any trial: a missing viz extra or a rig must not cost a run
        from ..experiments.views import view_specs
        from ..view import check_view_mode

        check_view_mode(view)
        for cfg, source in runs:
            view_specs(cfg, source=source, configs_dir=configs, data_root=data)
    drawings = [(path, cfg) for path, cfg in loaded if isinstance(cfg, ActionsExperiment)]
    if not runs:
        given = {"--executor": executor != "serial", "--workers": workers, "--address": address,
                 "--trials": trials, "--view": view != "off"}  # fmt: skip
        used = [flag for flag, value in given.items() if value]
        if used:
            paths = ", ".join(str(path) for path, _ in drawings)
            raise ConfigError(f"{paths}: an actions experiment runs no trials; drop {', '.join(used)}")
    # Every folder this command writes stays locked to the end, tables and figures included; a
    # second writer is refused before anything runs.
    folders = [results / cfg.name for _, cfg in loaded]
    with report_to(lambda line: typer.echo(line, err=True)), _holding(folders):
        if runs:
            _run_trials(runs, configs, data, results, executor, workers, address, trials)
            _show_views(runs, view, configs, data, results)
        if drawings:
            from ..experiments.actions import run_actions  # pandas tables: only where they are drawn

            for _, cfg in drawings:
                out = run_actions(cfg, results)
                bins = counted(len(out.trends), "bin")
                typer.echo(f"{cfg.name}: {bins} -> {out.table}  figure: {out.figure}")


def _show_views(runs, mode, configs, data, results) -> None:
    if mode == "off":
        return
    from ..experiments.views import view_trials

    for cfg, source in runs:
        shown = view_trials(
            cfg, mode, source=source, configs_dir=configs, data_root=data, results_root=results,
            note=lambda line: typer.echo(line, err=True),
        )  # fmt: skip
        for v in shown:
            where = v.recording if v.recording is not None else "sent to the Rerun viewer"
            typer.echo(f"view: {cfg.name} {v.condition} (dough {v.dough}): {where}")


@contextlib.contextmanager
def _holding(folders: Iterable[Path]) -> Iterator[None]:
    """Lock each folder (made if missing, removed again with the parents made for it if it is still
    empty at the end) until the block ends; the results store inside takes the same locks again
    (re-entrant in one process)."""
    from ..recording.lock import acquire

    with contextlib.ExitStack() as stack:
        for folder in folders:
            if not folder.exists():
                made = [p for p in folder.parents if not p.exists()]
                folder.mkdir(parents=True)
                stack.callback(_remove_if_empty, folder, made)
            stack.enter_context(acquire(folder))
        yield


def _remove_if_empty(folder: Path, parents: list[Path]) -> None:
    """Remove `folder` if it holds nothing but its (released) lock file, then each of `parents` (the
    nearest first) that is left empty."""
    from ..recording.lock import LOCK_FILE

    with contextlib.suppress(OSError):
        if {p.name for p in folder.iterdir()} <= {LOCK_FILE}:
            (folder / LOCK_FILE).unlink(missing_ok=True)
            folder.rmdir()
            for parent in parents:
                parent.rmdir()


def _run_trials(runs, configs, data, results, executor, workers, address, trials) -> None:
    from ..experiments.runner import run_experiments, write_outputs

    names = ", ".join(cfg.name for cfg, _ in runs)
    with progress_bar() as bar:
        task = bar.add_task(names, total=None)

        def show(done: int, total: int, last: TrialResult | None) -> None:
            what = names
            if last is not None:
                t = last.trial
                what = f"{t['experiment']} {t['condition']}/{t['dough']} {t['goal_in']:g} in #{t['trial']}"
            bar.update(task, completed=done, total=total, description=what)

        try:
            finished = run_experiments(
                runs, configs_dir=configs, data_root=data, results_root=results, executor=executor,
                workers=workers, address=address, trials=trials, progress=show, argv=sys.argv,
            )  # fmt: skip
        except KeyboardInterrupt as exc:
            folders = ", ".join(str(results / cfg.name) for cfg, _ in runs)
            kept = f"every finished trial is in trials.csv of {folders}: rerun the same command to continue"
            raise interrupted(exc, f"; {kept}") from None

    for (cfg, _), run in zip(runs, finished, strict=True):
        for warning in run.warnings:
            typer.echo(f"warning: {warning}", err=True)
        summary_path, summary, figure = write_outputs(cfg, run.directory)
        typer.echo(
            f"{cfg.name}: {counted(run.executed, 'trial')} run, {run.skipped} already done ({executor}) -> "
            f"{run.directory}"
        )
        _print_summary(summary)
        typer.echo(f"summary: {summary_path}" + (f"  figure: {figure}" if figure else ""))
