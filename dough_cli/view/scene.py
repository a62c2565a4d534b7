"""One session, logged to a Rerun recording on the `step` timeline (step i: the i-th state of the
session, initialisations one after another). World frame, metres, z up from the table.

    world/camera              the camera's pose and pinhole (per frame: a cropped frame has its own)
    world/camera/depth        the depth frame (DepthImage)
    world/dough/points        the dough's points, the table removed, coloured by height above it
    world/dough/rectangle     the perceived minimum-area rectangle on the table plane
    world/dough/highest_point the highest point (x_h, y_h) at height h
    world/roll_path           the hand's path for the roll taken from this state (on the rig: the
                              TCP positions sent, park to park)
    state/{l,w,h}/perceived   the recorded state (m), with state/{l,w,h}/goal beside it on a roll
    action/{ell,delta,alpha}  the roll taken from this state (m; alpha +1 or -1)
    log                       where each initialisation starts and why it ended; frames perception
                              could not read

and where a roll recorded them (recording.roll_records):

    state/{l,w,h}/plan/sNNN   the states the planner's model predicted, from state NNN on, for the
                              sequence it chose there: a line over steps NNN .. NNN + H, beside
                              what then happened (perceived)
    state/{l,w,h}/true        the simulator's true state
    world/dough/true_highest_point  the true highest point (x_h, y_h) at height h
    model/refit               the model refitted after the roll that led to this state
    world/tcp_actual          on the rig: where the arm reported the TCP after each move (on the
                              last state, a roll a fault cut short, as far as it got)
    rig/gripper/{requested,position}  on the rig: the gripper position asked for the band length
                              and (not in a dry run) the one it reached (0-255)

Every frame is read again with the table plane it was recorded with, so the points, rectangle and
highest point drawn are exactly the ones the recorded state came from.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..backends.base import roll_motion
from ..errors import ActionError, DataError, PerceptionError
from ..perception.features import Features, extract_features
from ..recording import load_frame
from ..types import DepthFrame
from .session import SessionView, ViewStep

TIMELINE = "step"
STATE_NAMES = ("l", "w", "h")
ACTION_NAMES = ("ell", "delta", "alpha")
_HIGHEST_COLOUR = (230, 60, 40)
_RECTANGLE_COLOUR = (250, 200, 40)
_PATH_COLOUR = (60, 160, 250)
_PLAN_COLOUR = (240, 140, 40, 160)
_TRUE_COLOUR = (40, 180, 90)


def plan_entity(name: str, index: int) -> str:
    """The entity of the predicted `name` (l, w or h) of the plan made at view step `index`."""
    return f"state/{name}/plan/s{index:03d}"


def _height_colours(heights: np.ndarray) -> np.ndarray:
    """Shape (N, 3) uint8: viridis over 0 .. the highest of `heights` (N,) (m)."""
    from matplotlib import colormaps

    top = max(float(heights.max()), 1e-6) if heights.size else 1.0
    return (colormaps["viridis"](np.clip(heights / top, 0.0, 1.0))[:, :3] * 255).astype(np.uint8)


def _log_frame(rr: Any, rec: Any, frame: DepthFrame, found: Features | None) -> None:
    k, pose = frame.intrinsics, np.asarray(frame.world_from_camera, dtype=float)
    rec.log("world/camera", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
    # Rerun puts pixel centres at half-integers, this package at integers (cx = 319.5 on 640 px).
    rec.log("world/camera", rr.Pinhole(
        focal_length=(k.fx, k.fy), principal_point=(k.cx + 0.5, k.cy + 0.5), resolution=(k.width, k.height),
        camera_xyz=rr.ViewCoordinates.RDF,
    ))  # fmt: skip
    # the colours span the frame's own depths: over Rerun's default range a table and a dough a few
    # centimetres above it are one colour
    valid = frame.depth[frame.depth > 0]
    span = (float(valid.min()), float(valid.max())) if valid.size else None
    depth = rr.DepthImage(frame.depth, meter=1.0 / frame.depth_scale, colormap="viridis", depth_range=span)
    rec.log("world/camera/depth", depth)
    if found is None:
        return
    colours = _height_colours(found.heights)
    rec.log("world/dough/points", rr.Points3D(found.points, colors=colours, radii=0.0006))
    rectangle = np.vstack([found.corners, found.corners[:1]])
    rec.log("world/dough/rectangle", rr.LineStrips3D([rectangle], colors=[_RECTANGLE_COLOUR], radii=0.0005))
    rec.log("world/dough/highest_point", rr.Points3D([found.highest_point], colors=[_HIGHEST_COLOUR],
                                                     radii=0.002))  # fmt: skip


def _log_state(rr: Any, rec: Any, view: SessionView, step: ViewStep) -> None:
    if step.state is not None:
        for name in STATE_NAMES:
            rec.log(f"state/{name}/perceived", rr.Scalars(getattr(step.state, name)))
    if view.goal is not None:
        for name, value in zip(STATE_NAMES, view.goal, strict=True):
            rec.log(f"state/{name}/goal", rr.Scalars(value))
    if step.rig is not None:  # on the last state too: a roll a fault cut short has no next state
        _log_rig(rr, rec, step.rig)
    elif view.has_rig:  # a step without a reading of a session with some: not the last one's points
        rec.log("world/tcp_actual", rr.Clear(recursive=False))
    if step.action is None or step.state is None:
        if step.rig is None:
            rec.log("world/roll_path", rr.Clear(recursive=False))
        return
    rec.log("action/ell", rr.Scalars(step.action.ell))
    rec.log("action/delta", rr.Scalars(step.action.delta))
    rec.log("action/alpha", rr.Scalars(float(step.alpha)))
    if step.rig is None and view.bounds is not None and view.workspace is not None:
        try:
            motion = roll_motion(step.state, step.action, step.alpha, view.bounds, view.workspace)
        except ActionError:  # a roll outside its state's box was never executed as recorded
            rec.log("world/roll_path", rr.Clear(recursive=False))
            return
        rec.log("world/roll_path", rr.LineStrips3D([motion.waypoints()], colors=[_PATH_COLOUR], radii=0.0008))


def _log_rig(rr: Any, rec: Any, reading) -> None:
    """The roll as the rig ran it: the TCP positions sent and reached, the gripper's position."""
    rec.log("world/roll_path", rr.LineStrips3D([reading.commanded], colors=[_PATH_COLOUR], radii=0.0008))
    reached = np.isfinite(reading.actual).all(axis=1)  # a dry run reaches nothing, a fault only so far
    if reached.any():
        labels = [label for label, done in zip(reading.labels, reached, strict=True) if done]
        rec.log("world/tcp_actual", rr.Points3D(reading.actual[reached], colors=[_TRUE_COLOUR], radii=0.0015,
                                                labels=labels))  # fmt: skip
    else:
        rec.log("world/tcp_actual", rr.Clear(recursive=False))
    rec.log("rig/gripper/requested", rr.Scalars(float(reading.requested)))
    if reading.position is not None:
        rec.log("rig/gripper/position", rr.Scalars(float(reading.position)))


def _log_records(rr: Any, rec: Any, view: SessionView, index: int) -> None:
    """What a roll recorded of view step `index` beyond its session: the true state, the plan made
    there (logged along the steps it predicts, not at `index` only) and a refit before it."""
    step = view.steps[index]
    if step.true is not None:
        for name in STATE_NAMES:
            rec.log(f"state/{name}/true", rr.Scalars(getattr(step.true, name)))
        top = (step.true.x_h, step.true.y_h, step.true.h)
        rec.log("world/dough/true_highest_point", rr.Points3D([top], colors=[_TRUE_COLOUR], radii=0.002))
    if step.plan is not None and step.state is not None:
        # from the state it was made in, then the state predicted after each planned roll
        steps = rr.TimeColumn(TIMELINE, sequence=range(index, index + len(step.plan) + 1))
        for column, name in enumerate(STATE_NAMES, start=2):
            values = [getattr(step.state, name), *step.plan[:, column]]
            rec.send_columns(
                plan_entity(name, index), indexes=[steps], columns=rr.Scalars.columns(scalars=values)
            )
    before = view.steps[index - 1] if index > 0 else None
    if before is not None and before.refit is not None and before.episode == step.episode:
        r = before.refit
        text = (
            f"model refitted after roll {before.step + 1}: {r.offline_rows} offline rows and this roll's "
            f"first {r.on_policy_rows} (weight {r.weight:g})"
            if r.refitted
            else f"refit due after roll {before.step + 1} skipped: too few rows; the model is kept"
        )
        rec.log("model/refit", rr.TextLog(text))


def _log_styles(rr: Any, rec: Any, view: SessionView) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for name in STATE_NAMES:
        if any(s.true is not None for s in view.steps):
            rec.log(f"state/{name}/true", rr.SeriesLines(names=f"{name} true (m)", colors=[_TRUE_COLOUR]),
                    static=True)  # fmt: skip
        for index, step in enumerate(view.steps):
            if step.plan is not None:
                style = rr.SeriesLines(
                    names=f"{name} planned at step {index} (m)", colors=[_PLAN_COLOUR], widths=1.0
                )
                rec.log(plan_entity(name, index), style, static=True)
    for name in STATE_NAMES:
        rec.log(f"state/{name}/perceived", rr.SeriesLines(names=f"{name} perceived (m)"), static=True)
        if view.goal is not None:
            rec.log(f"state/{name}/goal", rr.SeriesLines(names=f"{name} goal (m)", colors=[(150, 150, 150)]),
                    static=True)  # fmt: skip
    for name, unit in zip(ACTION_NAMES, ("m", "m", "+1 or -1"), strict=True):
        rec.log(f"action/{name}", rr.SeriesPoints(names=f"{name} ({unit})"), static=True)
    if view.has_rig:
        rec.log("rig/gripper/requested", rr.SeriesPoints(names="gripper requested (0-255)"), static=True)
    if any(s.rig is not None and s.rig.position is not None for s in view.steps):  # a dry run reaches none
        rec.log("rig/gripper/position", rr.SeriesPoints(names="gripper position (0-255)"), static=True)


def log_session(rr: Any, rec: Any, view: SessionView) -> None:
    """Log every step of `view` to the recording stream `rec` of the rerun module `rr`."""
    _log_styles(rr, rec, view)
    for i, step in enumerate(view.steps):
        rec.set_time(TIMELINE, sequence=i)
        if step.step == 0:
            rec.log("log", rr.TextLog(f"initialisation {step.episode} starts"))
        frame = found = None
        if step.frame is not None:
            try:
                frame = load_frame(step.frame)
            except DataError as exc:  # one damaged frame: show the rest of the session
                rec.log("log", rr.TextLog(str(exc), level=rr.TextLogLevel.WARN))
            else:
                try:
                    found = extract_features(frame)
                except PerceptionError as exc:
                    rec.log("log", rr.TextLog(f"frame {step.frame.name}: {exc}", level=rr.TextLogLevel.WARN))
        # No dough seen in this state's frame (none kept, a damaged one, one perception could not
        # read): the last frame's dough, or the last frame, would pass for this one's.
        if found is None:
            for name in ("points", "rectangle", "highest_point", "true_highest_point"):
                rec.log(f"world/dough/{name}", rr.Clear(recursive=False))  # a truth is logged again below
        if frame is None:
            rec.log("world/camera/depth", rr.Clear(recursive=False))
        else:
            _log_frame(rr, rec, frame, found)
        _log_state(rr, rec, view, step)
        _log_records(rr, rec, view, i)
        last = i + 1 == len(view.steps) or view.steps[i + 1].episode != step.episode
        if last and step.episode in view.endings:
            rec.log("log", rr.TextLog(f"initialisation {step.episode} ended: {view.endings[step.episode]}"))
