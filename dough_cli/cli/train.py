"""`dough train`: fit the paper's degree-2 dynamics model on a dough's sessions (thin: parse, call)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..recording import check_name
from ..runs import build_manifest
from ..training import train
from .common import DataOption, err_console, handles_errors

DIVERGED_M = 1.0  # a mean error over a metre, on a table a third of that, means the chain ran away

HELP = (
    "Fit the dynamics model (paper Sec. IV-E: degree-2 polynomial features + linear regression on the "
    "change of (l, w, h) given (l, w, h, ell, delta)) on every session of a dough under DATA, and save it "
    "as JSON (DATA/models/<dough>.json, with a .report.json beside it).\n\n"
    "Prints the one-step error per output over k folds of whole initialisations (fewer folds when "
    "there are fewer initialisations) and the multi-step error on held-out trajectories (each "
    "initialisation left out in turn), in mm."
)


@handles_errors
def command(
    dough: Annotated[
        str, typer.Option("--dough", "-d", metavar="NAME", help="Dough whose sessions to fit (A, C).")
    ],
    data: DataOption = Path("data"),
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", "-o", metavar="PATH", help="Model file (default: DATA/models/<dough>.json)."
        ),
    ] = None,
    kfold: Annotated[
        int,
        typer.Option(
            "--kfold", min=2, max=1000, help="Folds of whole initialisations for the one-step error."
        ),
    ] = 5,
    degree: Annotated[int, typer.Option("--degree", min=1, max=4, help="Polynomial degree (paper: 2).")] = 2,
    seed: Annotated[
        int,
        typer.Option(
            "--seed", min=0, max=2**32 - 1, help="Seed of the shuffle of initialisations into folds (< 2^32)."
        ),
    ] = 0,
) -> None:
    check_name("dough", dough)
    with err_console.status(f"fitting dough {dough} ..."):
        report = train(
            dough, data, output, degree=degree, kfold=kfold, seed=seed, manifest=build_manifest(seed)
        )
    typer.echo(
        f"dough {dough}: {report.n_samples} transitions from {report.n_trajectories} trajectories -> "
        f"{report.model_path}"
    )
    typer.echo(f"{report.kfold}-fold one-step error by initialisation (change of state):")
    for name, rmse in report.one_step_rmse.items():
        r2 = report.one_step_r2[name]
        typer.echo(f"  {name}: RMSE {rmse * 1e3:6.2f} mm   R^2 {'undefined' if r2 is None else f'{r2:5.2f}'}")
    if report.multi_step_mae:
        typer.echo("held-out multi-step error (mean absolute, chaining predictions along recorded actions):")
        for horizon, errs in report.multi_step_mae.items():
            parts = "  ".join(f"{k[1:]} {_millimetres(v)}" for k, v in errs.items())
            typer.echo(f"  after {horizon:2d} steps: {parts}")
        if any(_ran_away(v) for errs in report.multi_step_mae.values() for v in errs.values()):
            typer.echo(
                "  (chained predictions ran away from the data: too few transitions, or too little "
                "variety, for this model; collect more)"
            )


def _ran_away(error: float | None) -> bool:
    return error is None or error > DIVERGED_M


def _millimetres(error: float | None) -> str:
    if error is None:
        return "diverged"
    if _ran_away(error):
        return f"{error * 1e3:.1e} mm"
    return f"{error * 1e3:6.2f} mm"
