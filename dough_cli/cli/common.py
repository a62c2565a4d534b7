"""What every command shares: the common options, one-line error reporting, the console."""

from __future__ import annotations

import errno
import functools
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar

import typer
from rich import progress
from rich.console import Console

from ..errors import ConfigError, DataError, DoughError
from ..interrupt import by, exit_code
from ..units import MAX_SEED, short_text

if TYPE_CHECKING:
    from pydantic import BaseModel

    from ..config.backend import BackendConfig

F = TypeVar("F", bound=Callable[..., object])
C = TypeVar("C", bound="BaseModel")

# Progress and diagnostics go to stderr so stdout carries only results (summary lines, tables).
err_console = Console(stderr=True)


def progress_bar() -> progress.Progress:
    """The one progress bar every long command shows on stderr: label, bar, n/N, elapsed, remaining.
    Hidden when stderr is not a terminal (logs, CI, `make figures`), so output stays one line a result."""
    return progress.Progress(
        progress.TextColumn("{task.description}"),
        progress.BarColumn(),
        progress.MofNCompleteColumn(),
        progress.TimeElapsedColumn(),
        progress.TimeRemainingColumn(),
        console=err_console,
        disable=not err_console.is_terminal,
    )


def option(kind: Any, *names: str, **settings: Any) -> Any:
    """The type of a command's option, `Annotated[kind, typer.Option(*names, **settings)]`, so that
    a command's signature holds one line an option."""
    return Annotated[kind, typer.Option(*names, **settings)]


def configs_option(reads: str) -> Any:
    """The `--configs DIR` option of a command that reads `reads` (e.g. "DIR/roll/default.yaml")."""
    return option(Path, "--configs", metavar="DIR", help=f"Folder of the named config files: reads {reads}.")


def set_option(examples: str) -> Any:
    """The `--set` option of a command, with `examples` of fields of its own config."""
    return option(list[str] | None, "--set", metavar="KEY.PATH=VALUE", help=f"Override one config field, "
                  f"e.g. {examples}; the value is read as YAML. Repeat for more fields.")  # fmt: skip


ConfigsOption = option(Path, "--configs", metavar="DIR", help="Folder of the named config files: --dough A "
    "reads DIR/doughs/A.yaml and DIR/collect/A.yaml.")  # fmt: skip
DataOption = option(Path, "--data", metavar="DIR", help="Data folder; sessions are written to "
    "DIR/<backend>/<dough>/<session>/.")  # fmt: skip
SessionArgument = Annotated[str, typer.Argument(metavar="SESSION", help="A session folder, or its name "
    "under DATA.")]  # fmt: skip
SessionDataOption = option(Path, "--data", metavar="DIR", help="Data folder a SESSION name is looked up "
    "in (DIR/<backend>/<dough>/<session>/); read only.")  # fmt: skip
SetOption = set_option("--set protocol.rolls_per_init=50 or --set dough.water_g=10")
BackendOption = option(Path | None, "--backend", metavar="NAME|PATH", help="Backend file: a name in "
    "CONFIGS/backends/ (sim, replay, rig) or a path, in place of the config's (default: the "
    "simulator).")  # fmt: skip
DryRunOption = option(bool, "--dry-run", help="With a rig file as --backend: simulate the frames and print "
    "the rig commands of every step after the same checks; connects to nothing. What it writes goes under a "
    "dry-run/ folder.")  # fmt: skip
SeedOption = option(
    int | None, "--seed", min=0, max=MAX_SEED, help="The run's one seed (replaces the config's `seed`)."
)
ViewKind = Literal["live", "save", "off"]
ViewOption = option(ViewKind, "--view", help="Show the session in the Rerun viewer once the run ends: live "
    "(spawns a viewer, or saves where there is no display or it does not start), save (writes "
    "<session>/view.rrd; open it with `rerun FILE` or `dough view SESSION`), off. Live and save keep every "
    "frame (a resumed collect keeps the frames.every it was recorded with). Needs the viz extra: pip "
    "install -e '.\\[viz]'.")  # fmt: skip


def show_view(directory: Path, mode: str) -> None:
    """The `--view` of a finished run (`view.show_run`), and one line saying where it went."""
    from ..view import show_run

    shown = show_run(directory, mode, note=lambda line: typer.echo(line, err=True))
    if shown is not None:
        typer.echo(f"view: {shown.path}" if shown.path is not None else "view: sent to the Rerun viewer")


def on_backend(cfg: C, rig: BackendConfig | None, dry_run: bool) -> C:
    """`cfg` with the backend file of --backend (as `resolve_backend` read it) in place of its own;
    ConfigError for --dry-run without one."""
    if rig is None and dry_run:
        raise ConfigError("--dry-run needs --backend RIG_FILE (kind: hardware), e.g. --backend rig")
    return cfg if rig is None else cfg.model_copy(update={"backend": rig})


def interrupted(exc: BaseException, rest: str) -> typer.Exit:
    """Print `interrupted[ by SIG...]<rest>` on stderr and return the Exit carrying 128 + the
    signal's number (130, 143, 129)."""
    typer.echo(f"interrupted{by(exc)}{rest}", err=True)
    return typer.Exit(code=exit_code(exc))


# What to do about the file-system errors a run meets most (errno -> advice after the OS's reason).
_OS_ADVICE = {
    errno.ENOSPC: "free some space or write elsewhere (--data, --results, --output), and rerun",
    errno.EDQUOT: "free some space or write elsewhere (--data, --results, --output), and rerun",
    errno.EROFS: "write elsewhere (--data, --results, --output)",
    errno.EACCES: "check the permissions of the file and its folder",
    errno.EPERM: "check the permissions of the file and its folder",
    errno.EISDIR: "a folder is in the way; give the path of a file",
    errno.ENOTDIR: "a file is in the way where a folder is needed",
    errno.ENAMETOOLONG: "use a shorter path",
    errno.EIO: "the device reported an I/O error; check the disk",
    errno.EPIPE: "the program reading the output ended (e.g. head); send it to a file to keep all of it",
}


def os_error_message(exc: OSError) -> str:
    """One line for an error of the operating system: the path(s) it names, its reason, what to do.
    E.g. "data/sim/A/A-s0: Read-only file system; write elsewhere (--data, --results, --output)"."""
    paths = [short_text(os.fsdecode(p), 200) for p in (exc.filename, exc.filename2) if p is not None]
    where = " -> ".join(paths)
    reason = exc.strerror or short_text(str(exc) or type(exc).__name__, 200)
    advice = _OS_ADVICE.get(exc.errno)
    return (f"{where}: " if where else "") + reason + (f"; {advice}" if advice else "")


def handles_errors(command: F) -> F:
    """Wrap a command so that every error a user or the machine can cause ends it with one line on
    stderr and an exit code from `errors.py`, no traceback: a DoughError with its own code, an
    OSError (the file system's: permissions, full disk, read-only, ...) as data (3), running out of
    memory as other (1). Other exceptions are bugs and keep their traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except DoughError as exc:
            error = exc
        except OSError as exc:
            error = DataError(os_error_message(exc))
        except MemoryError:
            error = DoughError("out of memory; ask for less (fewer trials, rolls or frames)")
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(code=error.exit_code)

    return wrapper  # type: ignore[return-value]
