"""What every command shares: the common options, one-line error reporting, the console."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, TypeVar

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from ..errors import DoughError

F = TypeVar("F", bound=Callable[..., object])

# Progress and diagnostics go to stderr so stdout carries only results (summary lines, tables).
err_console = Console(stderr=True)


def progress_bar() -> Progress:
    """The one progress bar every long command shows on stderr: label, bar, n/N, elapsed, remaining.
    Hidden when stderr is not a terminal (logs, CI, `make figures`), so output stays one line a result."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=not err_console.is_terminal,
    )

ConfigsOption = Annotated[
    Path,
    typer.Option(
        "--configs",
        metavar="DIR",
        help="Folder of the named config files: --dough A reads DIR/doughs/A.yaml and DIR/collect/A.yaml.",
    ),
]
DataOption = Annotated[
    Path,
    typer.Option(
        "--data", metavar="DIR", help="Data folder; sessions are written to DIR/<backend>/<dough>/<session>/."
    ),
]
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY.PATH=VALUE",
        help=(
            "Override one config field, e.g. --set protocol.rolls_per_init=50 or --set dough.water_g=10; "
            "the value is read as YAML. Repeat for more fields."
        ),
    ),
]
SeedOption = Annotated[
    int | None,
    typer.Option("--seed", min=0, help="The run's one seed (replaces the config's `seed`)."),
]


def fail(exc: DoughError) -> typer.Exit:
    """Print `error: <message>` on stderr and return the Exit carrying the error's exit code."""
    typer.echo(f"error: {exc}", err=True)
    return typer.Exit(code=exc.exit_code)


def handles_errors(command: F) -> F:
    """Wrap a command so a DoughError ends it with one line and its exit code, no traceback.
    Other exceptions are bugs and keep their traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except DoughError as exc:
            raise fail(exc) from None

    return wrapper  # type: ignore[return-value]
