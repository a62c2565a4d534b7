"""`dough replay`: re-perceive every frame of a recorded session (thin: parse, call `replaying`)."""

from __future__ import annotations

from pathlib import Path

import typer

from ..errors import ReplayDivergenceError
from .common import SessionArgument, SessionDataOption, err_console, handles_errors, option

HELP = (
    "Check perception on a recorded session: run each of its episodes again on the replay backend "
    "with the recorded actions, perceive every recorded frame again, and compare each state with the "
    "one recorded beside it.\n\n"
    "Prints the largest deviation per field (mm) and where it happened, and draws that frame (its "
    "height map with both readings) to --figure. Each recorded frame carries the table plane it was "
    "read with, so a replay reads the recorded states exactly. Exits with code 8 when l, w or h deviate "
    "by more than --tolerance-mm, when x_h or y_h deviate by more than --position-tolerance-mm, or when "
    "an episode ends before its recorded rolls do. Needs every frame (collect with frames.every=1)."
)

ToleranceOption = option(float, "--tolerance-mm", min=0.0, help="Largest deviation of l, w or h allowed "
    "(mm); the default is the printed precision.")  # fmt: skip
PositionToleranceOption = option(float | None, "--position-tolerance-mm", min=0.0, help="Largest deviation "
    "of the highest point x_h, y_h allowed (mm; default: --tolerance-mm). On frames stored without their "
    "table plane, a flat-topped log's highest point may move centimetres along its ridge.")  # fmt: skip
FigureOption = option(Path | None, "--figure", metavar="PATH", help="Where to draw the frame of the largest "
    "deviation, as PNG: a path ending in .png (default: results/replay/<session>.png).")  # fmt: skip


@handles_errors
def command(
    session: SessionArgument,
    tolerance_mm: ToleranceOption = 0.0005,
    position_tolerance_mm: PositionToleranceOption = None,
    figure: FigureOption = None,
    data: SessionDataOption = Path("data"),
) -> None:
    from ..replaying import replay_session
    from ..runs import check_output_path
    from ..types import STATE_FIELDS
    from ..units import counted

    if figure is not None:  # before the replay, which takes a while
        check_output_path(figure, "--figure", "a .png file", ".png")
    with err_console.status(f"replaying {session} ..."):
        report = replay_session(session, data, action_slack=tolerance_mm * 1e-3)
    frames, episodes = counted(report.frames, "frame"), counted(report.episodes, "episode")
    typer.echo(f"{report.directory}: {frames} of {episodes} re-perceived")
    position = tolerance_mm if position_tolerance_mm is None else position_tolerance_mm
    limits = {n: tolerance_mm for n in STATE_FIELDS[:3]} | {"x_h": position, "y_h": position}
    over = []
    for d in report.deviations:
        limit = limits.get(d.field)
        flag = "" if limit is None else ("  OVER" if d.value * 1e3 > limit else "  ok")
        if flag == "  OVER":
            over.append(d.field)
        typer.echo(
            f"  {d.field:4s} largest deviation {d.value * 1e3:8.3f} mm  (initialisation {d.episode}, "
            f"frame {d.frame}; limit {'none' if limit is None else f'{limit:g} mm'}){flag}"
        )
    for line in report.endings:
        typer.echo(f"  {line}")
    from ..plots import plot_frame_check  # matplotlib only when a figure is drawn

    worst = report.largest
    path = figure if figure is not None else Path("results") / "replay" / f"{report.directory.name}.png"
    check_output_path(path, "--figure", "a .png file", ".png")
    recorded = report.recorded_state(worst)
    plot_frame_check(
        path, report.frame_of(worst), recorded, worst.features,
        title=f"{report.directory.name}: initialisation {worst.episode}, frame {worst.frame} "
        f"(largest deviation, of {worst.field})",
    )  # fmt: skip
    typer.echo(f"figure: {path}")
    if over or report.endings:
        parts = (", ".join(over), "an early ending" if report.endings else "")
        what = " and ".join(part for part in parts if part)
        unplaned = (
            f"; {report.unplaned} of its {report.frames} frames were stored without the table plane they "
            "were read with, so it was fitted again on what was kept of them (collect the session again "
            "for an exact replay, or allow for it with --tolerance-mm and --position-tolerance-mm)"
            if report.unplaned else ""
        )  # fmt: skip
        raise ReplayDivergenceError(
            f"{report.directory}: re-perceived states differ from the recorded ones ({what}); see above"
            + unplaned
        )
