"""The `dough` command. Each subcommand lives in its own module; adding one is an import and an entry
of `COMMANDS`."""

from __future__ import annotations

import re

import typer

from .. import __version__
from ..errors import EXIT_CODES
from . import calibrate, collect, compare, identify, replay, report, rig, roll, train
from .common import option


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


app = typer.Typer(
    name="dough",
    help="Roll elasto-plastic dough into a log of a goal length: simulator, data collection, learned "
    "dynamics and MPC (Matl & Bajcsy). Lengths are SI (metres) in configs and data.",
    epilog=_exit_codes(),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"dough {__version__}")
        raise typer.Exit()


VersionOption = option(
    bool, "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
)


@app.callback()
def _root(version: VersionOption = False) -> None:
    """Options that apply before any command."""


COMMANDS = {"collect": collect, "train": train, "roll": roll, "calibrate-stiffness": calibrate,
            "compare": compare, "replay": replay, "report": report, "identify": identify}  # fmt: skip
for _name, _module in COMMANDS.items():
    app.command(_name, help=_module.HELP)(_module.command)
app.add_typer(rig.app, name="rig", help=rig.HELP)


def main() -> None:
    """Console-script entry point (`dough`)."""
    app(prog_name="dough")
