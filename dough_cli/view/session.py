"""A recorded session as the viewer's steps: every state of every initialisation, in order, with the
roll taken from it and the frame it was read from where the session kept one. Only what the session
holds is used: a session that kept the first and last frames of an episode has states without a
frame in between, a collect session has no goal, and only a roll recorded with its plans, refits
and true states (recording.roll_records) has those."""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..config import ActionBounds, WorkspaceConfig
from ..config.base import read_yaml, validate
from ..errors import DataError
from ..recording import CONFIG_FILE, EPISODES_FILE, SessionReader, find_session, transition_from_row
from ..recording.roll_records import PLANS_FILE, REFITS_FILE, RIG_FILE, TRUTH_FILE, read_roll_records
from ..types import STATE_FIELDS, DoughState, RigReading, RollAction

_FRAME_NAME = re.compile(r"e([0-9]{3,})_s([0-9]{3,})\.npz")


@dataclass(frozen=True)
class Refit:
    """A refit due after a roll: whether it fitted (False: too few rows, the model was kept), and the
    rows of the model's offline data and of the session's own rolls (weighted `weight`) it used."""

    refitted: bool
    offline_rows: int
    on_policy_rows: int
    weight: float


@dataclass(frozen=True)
class ViewStep:
    """State `step` of initialisation `episode` (m): the roll taken from it (None after the last
    roll), its direction alpha (+1 or -1; 0 with no roll) and the frame it was read from (None where
    the session kept none). Where the session recorded them: `plan`, the planner's sequence from
    this state, (H, 5) rows of ell, delta and the predicted l, w, h after that action (m); `true`,
    the simulator's true state; `refit`, the refit due after the roll from this state; `rig`, what
    the rig (or its dry run) reported of the roll from this state."""

    episode: int
    step: int
    state: DoughState | None
    action: RollAction | None
    alpha: int
    frame: Path | None
    plan: np.ndarray | None = field(default=None, compare=False)
    true: DoughState | None = None
    refit: Refit | None = None
    rig: RigReading | None = field(default=None, compare=False)


@dataclass(frozen=True)
class SessionView:
    """What the viewer shows of one session folder. goal: the goal (l, w, h) of a roll (m; None for a
    collect session). bounds, workspace: the session's rig settings, None where its config.yaml
    lacks them (then no roll path is drawn). endings: initialisation -> why it ended."""

    directory: Path
    name: str
    steps: tuple[ViewStep, ...]
    goal: tuple[float, float, float] | None
    bounds: ActionBounds | None
    workspace: WorkspaceConfig | None
    endings: dict[int, str]

    @property
    def frames(self) -> int:
        return sum(s.frame is not None for s in self.steps)

    @functools.cached_property
    def has_rig(self) -> bool:
        """Whether any step has what the rig reported of its roll (rig.csv)."""
        return any(s.rig is not None for s in self.steps)


def _goal(meta: dict[str, Any], where: Path) -> tuple[float, float, float] | None:
    goal = meta.get("goal")
    if goal is None:
        return None
    try:
        return tuple(float(goal[k]) for k in ("l", "w", "h"))  # type: ignore[return-value]
    except (TypeError, KeyError, ValueError):
        raise DataError(f"{where}: goal must hold numbers l, w and h (m); the file is damaged") from None


def _rig(directory: Path) -> tuple[ActionBounds | None, WorkspaceConfig | None]:
    path = directory / CONFIG_FILE
    if not path.is_file():
        return None, None
    config = read_yaml(path)
    parts = []
    for part, model in (("bounds", ActionBounds), ("workspace", WorkspaceConfig)):
        section = config.get(part)
        parts.append(validate(model, section, f"{path}: {part}") if isinstance(section, dict) else None)
    return parts[0], parts[1]


def _frames(reader: SessionReader) -> dict[tuple[int, int], Path]:
    named = ((_FRAME_NAME.fullmatch(path.name), path) for path in reader.frame_paths())
    return {(int(match[1]), int(match[2])): path for match, path in named if match}


def _per_state(directory: Path, name: str, read: Callable[[pd.DataFrame], Any]) -> dict[tuple[int, int], Any]:
    """(episode, step) -> `read` of the rows of the roll record `name` (`read_roll_records`) about
    that state, in the order of the file; {} where the session has no such file."""
    rows = read_roll_records(directory, name)
    if rows is None:
        return {}
    return {(int(e), int(s)): read(group) for (e, s), group in rows.groupby(["episode", "step"], sort=True)}


def _plan(rows: pd.DataFrame) -> np.ndarray:
    """The plan made from one state, (H, 5): ell, delta and the predicted l, w, h in the order of k."""
    return rows.sort_values("k")[["ell", "delta", "l", "w", "h"]].to_numpy()


def _true_state(rows: pd.DataFrame) -> DoughState:
    return DoughState(*(float(rows[f"{name}_true"].iloc[-1]) for name in STATE_FIELDS))


def _refit(rows: pd.DataFrame) -> Refit:
    r = next(rows.iloc[-1:].itertuples(index=False))  # a tuple keeps each column's dtype
    return Refit(bool(r.refitted), int(r.offline_rows), int(r.on_policy_rows), float(r.on_policy_weight))


def _rig_reading(rows: pd.DataFrame) -> RigReading:
    """What the rig reported of the roll from one state (its rows of rig.csv)."""
    g = rows.sort_values("k")
    first = g.iloc[0]
    return RigReading(
        labels=tuple(g["label"]), commanded=g[["x", "y", "z"]].to_numpy(float),
        actual=g[["x_actual", "y_actual", "z_actual"]].to_numpy(float),
        requested=int(first["gripper_requested"]),
        position=None if pd.isna(first["gripper_position"]) else int(first["gripper_position"]),
        object=None if pd.isna(first["gripper_object"]) else int(first["gripper_object"]),
    )  # fmt: skip


def _stopped(meta: dict[str, Any]) -> str | None:
    """Why a roll stopped before episodes.csv got its row (Ctrl-C, an error), as its meta.json says."""
    status = meta.get("status")
    if status == "interrupted":
        return f"interrupted ({meta['interrupted']})" if meta.get("interrupted") else "interrupted"
    if status == "failed":
        return f"failed: {meta['error']}" if meta.get("error") else "failed"
    return None


def read_session_view(ref: str | Path, data_root: Path | str = "data") -> SessionView:
    """The session `ref` (a folder, or its name under `data_root`, as `dough replay` finds it) as
    steps. A cut-off last row (a killed writer) is left out; DataError for a folder that is not a
    session or holds neither a roll nor a frame."""
    directory = find_session(data_root, str(ref))
    reader = SessionReader(directory)
    rows = reader.transitions(allow_partial=True)
    endings = {}
    if (directory / EPISODES_FILE).is_file():
        endings = {int(r.episode): str(r.reason) for r in reader.episodes().itertuples()}
    states: dict[tuple[int, int], tuple[DoughState, RollAction | None, int]] = {}
    for episode, group in rows.groupby("episode", sort=True):
        for r in group.sort_values("step").to_dict("records"):
            roll = transition_from_row(r)
            states[(int(episode), int(r["step"]))] = (roll.state, roll.action, roll.alpha)
        states[(int(episode), int(r["step"]) + 1)] = (roll.next_state, None, 0)  # after the last roll
    frames = _frames(reader)
    keys = sorted(set(states) | set(frames))
    if not keys:
        raise DataError(f"{directory}: the session holds no rolls and no frames; there is nothing to show")
    last = keys[-1][0]
    if last not in endings and (why := _stopped(reader.meta)) is not None:
        endings[last] = why
    plans = _per_state(directory, PLANS_FILE, _plan)
    truth = _per_state(directory, TRUTH_FILE, _true_state)
    refits = _per_state(directory, REFITS_FILE, _refit)
    rig = _per_state(directory, RIG_FILE, _rig_reading)
    steps = tuple(
        ViewStep(e, s, *(states.get((e, s)) or (None, None, 0)), frame=frames.get((e, s)),
                 plan=plans.get((e, s)), true=truth.get((e, s)), refit=refits.get((e, s)),
                 rig=rig.get((e, s)))
        for e, s in keys
    )  # fmt: skip
    bounds, workspace = _rig(directory)
    return SessionView(
        directory=directory, name=str(reader.meta.get("session", directory.name)), steps=steps,
        goal=_goal(reader.meta, directory / "meta.json"), bounds=bounds, workspace=workspace, endings=endings,
    )  # fmt: skip
