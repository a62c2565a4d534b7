"""`dough identify`: fit the simulator's least-known parameters to the paper's planner-free
observations (thin: parse, call `identify`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from ..interrupt import interruptible
from ..units import counted
from .common import configs_option, err_console, handles_errors, interrupted, option, progress_bar, set_option

if TYPE_CHECKING:
    from ..identify.targets import TargetResult

HELP = (
    "System identification of the simulator: an Optuna study (TPE, seeded) over the free parameters of "
    "one study of CONFIGS/identify.yaml (A and C: the dough's material; band: the band shared by all), "
    "each trial scoring the paper's planner-free observations (CONFIGS/paper.yaml): Table I by "
    "palpation, the reach and progress of the paper's random exploration, and the model-free policies "
    "reaching every Fig. 2 goal on trial seeds of their own. No learned planner is in the objective.\n\n"
    "The study is kept in DATA/identify/<study>.db: the same command resumes it. Prints the best trial's "
    "parameters and every target's residual; --show does that for a finished study without simulating "
    "(and draws DATA/identify/<study>.png); --check measures every target at the committed parameters "
    "on palpation seeds disjoint from the study's; --write-configs writes the best parameters into "
    "CONFIGS/doughs/*.yaml or CONFIGS/sim.yaml (--force for committed files). Only --workers 1 "
    "reproduces a study trial for trial."
)

StudyOption = option(str, "--dough", "-d", metavar="STUDY", help="The study of CONFIGS/identify.yaml to "
    "run: A, C or band.")  # fmt: skip
TrialsOption = option(int, "--trials", "-n", min=1, max=10_000, help="Trials to add to the study.")
WorkersOption = option(int, "--workers", "-w", min=1, max=256, help="Processes running trials at once.")
ShowOption = option(bool, "--show", help="Print (and draw) the study as it is; run no trial.")
CheckOption = option(bool, "--check", help="Measure every target at the committed parameters; no study.")
WriteOption = option(bool, "--write-configs", help="Write the best parameters into the dough/band configs, "
    "after this run's --trials; with --show, of the study as it is, running none.")  # fmt: skip
ForceOption = option(bool, "--force", help="With --write-configs: also into committed config files.")
DataOption = option(Path, "--data", metavar="DIR", help="Data folder: the study is kept in "
    "DIR/identify/<study>.db, with its figure and --check's measurements beside it.")  # fmt: skip


SetOption = set_option("--set palpation.repeats=5 or --set trials.min_reached=4")
ConfigsOption = configs_option(
    "DIR/identify.yaml, DIR/paper.yaml, DIR/doughs/, DIR/collect/, DIR/experiments/ and DIR/sim.yaml"
)


def print_targets(results: list[TargetResult]) -> None:
    from ..identify.targets import objective

    typer.echo(f"  {'target':30s} {'measured':>9s}  {'wanted':44s} {'residual':>8s}  detail")
    for r in results:
        mark = "met" if r.met else "MISSED"
        typer.echo(f"  {r.name:30s} {r.measured:9.3f}  {r.wanted:44s} {r.residual:8.3f}  {mark}  {r.detail}")
    met = sum(r.met for r in results)
    typer.echo(f"  {met} of {len(results)} targets met; objective {objective(results):.4g}")


@handles_errors
@interruptible
def command(
    study: StudyOption = "A",
    trials: TrialsOption = 50,
    workers: WorkersOption = 1,
    show: ShowOption = False,
    check: CheckOption = False,
    write_configs: WriteOption = False,
    force: ForceOption = False,
    configs: ConfigsOption = Path("configs"),
    data: DataOption = Path("data"),
    overrides: SetOption = None,
) -> None:
    from ..identify import settings_for
    from ..identify.study import run_study, summarise
    from ..identify.targets import evaluate
    from ..identify.write import plot_search, write_check, write_identified

    settings = settings_for(study, configs, data, overrides or ())
    if check:
        seed = settings.cfg.palpation.check_seed
        with err_console.status(f"measuring the targets of study {study} at the committed parameters ..."):
            results = evaluate({}, settings.doughs, settings.cfg, settings.paper, settings.configs,
                               settings.data_root, seed)  # fmt: skip
        typer.echo(f"study {study} at the committed parameters (palpation seed {seed}):")
        print_targets(results)
        typer.echo(f"wrote {write_check(settings.data_root, study, seed, results)}")
        return
    if not show:
        with progress_bar() as bar:
            task = bar.add_task(f"identify {study}", total=trials)
            try:
                run_study(settings, trials, workers, lambda done, total: bar.update(task, completed=done))
            except KeyboardInterrupt as exc:
                kept = f"; every finished trial is in {settings.database}: the same command resumes the study"
                raise interrupted(exc, kept) from None
    summary = summarise(settings)
    database = settings.database
    typer.echo(f"study {study}: {counted(summary.trials, 'trial')} in {database}")
    typer.echo("best parameters:")
    for name, value in summary.best_params.items():
        p = settings.space.free[name]
        bounds = f"[{p.low:g}, {p.high:g}]{' log' if p.log else ''}"
        typer.echo(f"  {name:34s} {value:10.5g}   in {bounds}  {p.why}")
    print_targets(summary.targets)
    figure = plot_search(summary, f"dough identify --dough {study}", database.with_suffix(".png"))
    typer.echo(f"figure: {figure}")
    if write_configs:
        between = settings.cfg.between
        if between is not None and not set(between.ends) & set(settings.doughs):
            between = None
        for path in write_identified(summary.best_params, settings.doughs, between, settings.configs, force):
            typer.echo(f"wrote {path}")
