"""The `dough` command. Each subcommand lives in its own module; adding one is an import and an entry
of `COMMANDS`."""

from __future__ import annotations

import platform
import re
import sys

import typer
from typer.core import TyperGroup

from .. import __version__
from ..errors import EXIT_CODES
from . import calibrate, collect, compare, identify, replay, report, rig, roll, train, view
from .common import option

try:  # typer vendors click from 0.2x on; older typers use click itself
    from typer._click import exceptions as _usage
except ImportError:  # pragma: no cover - older typers, which pyproject allows
    from click import exceptions as _usage
_NO_ARGS = getattr(_usage, "NoArgsIsHelpError", ())


def _exit_codes() -> str:
    """'Exit codes: 0 ok, 1 other error, 2 config, ...' from the error classes themselves."""
    words: dict[int, str] = {}
    for name, code in EXIT_CODES.items():
        # A class that shares its code with DoughError (a misuse, code 1) is one of the "other errors".
        if code == EXIT_CODES["DoughError"]:
            words[code] = "other error"
        else:
            words.setdefault(code, re.sub(r"(?<!^)(?=[A-Z])", " ", name[: -len("Error")]).lower())
    listed = ", ".join(f"{code} {word}" for code, word in sorted(words.items()))
    return f"Exit codes: 0 ok, {listed}, 130 interrupted (Ctrl-C; SIGTERM 143, SIGHUP 129)."


class _OneLineUsage(TyperGroup):
    """The root command, with click's usage errors (an option's bad value or range, an unknown
    option, a missing argument) as the one `error:` line, exit 2, every other error has, instead of
    click's usage box."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _usage.ClickException as exc:
            if isinstance(exc, _NO_ARGS):  # `dough` alone: the help, as click shows it
                exc.show()
                sys.exit(exc.exit_code)
            ctx = getattr(exc, "ctx", None)
            where = f" (see {ctx.command_path} --help)" if ctx is not None else ""
            typer.echo(f"error: {' '.join(exc.format_message().split())}{where}", err=True)
            sys.exit(exc.exit_code)
        except typer.Abort:
            typer.echo("interrupted", err=True)
            sys.exit(130)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(
    cls=_OneLineUsage,
    name="dough",
    help="Roll elasto-plastic dough into a log of a goal length: simulator, data collection, learned "
    "dynamics and MPC (Matl & Bajcsy). Lengths are SI (metres) in configs and data.",
    epilog=_exit_codes(),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    """The version and what a bug report needs: the commit, the numerical libraries and the pinned
    CPU kernels (`cpu.pin_kernels`)."""
    if not value:
        return
    import numba
    import numpy
    import scipy

    from ..cpu import pinned_variables
    from ..runs import git_state

    commit, dirty = git_state()
    changes = ", with local changes" if dirty is True else ""
    state = "" if commit == "unknown" else f" (git {commit[:10]}{changes})"
    typer.echo(f"dough {__version__}{state}")
    typer.echo(f"Python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
               f"numba {numba.__version__}")  # fmt: skip
    pins = ", ".join(f"{k}={v}" for k, v in sorted(pinned_variables().items())) or "none"
    typer.echo(f"CPU kernels pinned: {pins}")
    raise typer.Exit()


VersionOption = option(
    bool, "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
)


@app.callback()
def _root(version: VersionOption = False) -> None:
    """Options that apply before any command."""


COMMANDS = {"collect": collect, "train": train, "roll": roll, "calibrate-stiffness": calibrate,
            "compare": compare, "replay": replay, "report": report, "identify": identify,
            "view": view}  # fmt: skip
for _name, _module in COMMANDS.items():
    app.command(_name, help=_module.HELP)(_module.command)
app.add_typer(rig.app, name="rig", help=rig.HELP)
