"""`dough view`: a recorded session in the Rerun viewer, or as an .rrd file (thin: parse, call
`view.view_session`)."""

from __future__ import annotations

from pathlib import Path

import typer

from ..units import counted
from .common import SessionArgument, SessionDataOption, err_console, handles_errors, option

HELP = (
    "Show a recorded session (of collect or roll) in the Rerun viewer, step by "
    "step: the depth frame, the dough's points in the world frame with the table removed, the "
    "perceived minimum-area rectangle and highest point, the roll's path, the state l, w, h beside the "
    "goal, and the action ell, delta, alpha.\n\n"
    "Without --save it spawns a viewer (or sends to one already running); on a machine without a "
    "display it says so and stops: write the recording with --save FILE and open it with `rerun FILE` "
    "where there is one. Needs the viz extra: pip install -e '.\\[viz]'."
)

SaveOption = option(Path | None, "--save", metavar="FILE", help="Write the recording to FILE (.rrd) instead "
    "of opening a viewer.")  # fmt: skip


@handles_errors
def command(
    session: SessionArgument, save: SaveOption = None, data: SessionDataOption = Path("data")
) -> None:
    from ..view import view_session

    with err_console.status(f"recording {session} ..."):
        shown = view_session(session, data, save)
    v = shown.view
    what = f"{counted(len(v.steps), 'step')} ({v.frames} with a frame) of session {v.name}"
    if shown.path is None:
        typer.echo(f"sent {what} to the Rerun viewer")
    else:
        typer.echo(f"{shown.path}: {what}; open it with: rerun {shown.path}")
