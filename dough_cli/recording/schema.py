"""Names, paths, columns and row records of the session format (see the package docstring)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ..errors import ConfigError, DataError
from ..types import ACTION_FIELDS, STATE_FIELDS, DoughState, RollAction, Transition
from ..units import short_text

FORMAT = "dough-session/1"
FRAME_FORMAT = "dough-frame/1"

COLUMNS = (
    ("session", "episode", "step", "dough", "backend", "seed")
    + STATE_FIELDS + ACTION_FIELDS + ("alpha",)
    + tuple(f"{name}_next" for name in STATE_FIELDS) + ("t_start", "t_end")
)  # fmt: skip
TEXT_COLUMNS = ("session", "dough", "backend")
INT_COLUMNS = ("episode", "step", "seed", "alpha")
FLOAT_COLUMNS = tuple(c for c in COLUMNS if c not in TEXT_COLUMNS + INT_COLUMNS)
POSITIVE_COLUMNS = ("l", "w", "h", "ell", "delta", "l_next", "w_next", "h_next")

EPISODE_COLUMNS = ("episode", "seed", "rolls", "reason", "l_start", "l_end")

TRANSITIONS_FILE = "transitions.csv"
EPISODES_FILE = "episodes.csv"
META_FILE = "meta.json"
DRY_RUN_FOLDER = "dry-run"  # the sessions of a dry run go under <data or results>/dry-run/
CONFIG_FILE = "config.yaml"
FRAMES_DIR = "frames"

# Frames are data from outside: no side of a depth image may exceed this (the SR305 gives 640 x 480;
# 4096 x 4096 uint16 is 32 MiB), checked before anything is decompressed.
MAX_FRAME_SIDE_PX = 4096

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


def check_name(what: str, name: str) -> str:
    """Names become folder names and CSV fields: letters, digits, '.', '_', '-' only."""
    if not NAME_PATTERN.match(name):
        raise ConfigError(
            f"{what} {name!r} cannot name a folder: use 1-100 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit"
        )
    return name


def given_session(session: str | None) -> str | None:
    """`session` as the option gave it, None where it was left out; an empty (or blank) one is refused,
    so that `--session ""` cannot quietly stand for the default name."""
    if session is not None and not session.strip():
        raise ConfigError("--session: empty; give a name or leave the option out")
    return session


def session_path(data_root: Path | str, backend: str, dough: str, session: str) -> Path:
    """`<data_root>/<backend>/<dough>/<session>`, every part checked to be a plain name."""
    return (
        Path(data_root)
        / check_name("backend", backend)
        / check_name("dough", dough)
        / check_name("session", session)
    )


def find_session(data_root: Path | str, ref: str) -> Path:
    """A session folder from a path to it, or from its name under `<data_root>/*/*/`."""
    as_path = Path(ref)
    if (as_path / META_FILE).is_file():
        return as_path
    matches = (
        sorted(p.parent for p in Path(data_root).glob(f"*/*/{ref}/{META_FILE}"))
        if NAME_PATTERN.match(ref)
        else []
    )
    if not matches:
        inside = sorted(  # a data, backend or dough folder given for one of its sessions
            str(p.parent.relative_to(as_path)) for depth in ("*", "*/*", "*/*/*")
            for p in as_path.glob(f"{depth}/{META_FILE}")
        ) if as_path.is_dir() else []  # fmt: skip
        where = (
            f"neither {as_path / META_FILE} nor {Path(data_root)}/*/*/{ref}/{META_FILE} exists"
            if NAME_PATTERN.match(ref)
            else f"{as_path / META_FILE} does not exist"
        )
        dry = _dry_run_root(Path(data_root), ref)
        raise DataError(
            f"no session {ref!r}: {where}"
            + (f" (it holds sessions: {short_text(', '.join(inside), 200)}: give one)" if inside else "")
            + (f"; {dry} holds a dry run's session of that name: give --data {dry}" if dry else
               "; give the session's folder or its name (see --data)")
        )  # fmt: skip
    if len(matches) > 1:
        raise DataError(
            f"session name {ref!r} is ambiguous ({', '.join(map(str, matches))}); give the folder"
        )
    return matches[0]


def _dry_run_root(data_root: Path, ref: str) -> Path | None:
    """`<data_root>/dry-run` when it holds a session named `ref` (a dry run writes there), else None."""
    root = data_root / DRY_RUN_FOLDER
    found = NAME_PATTERN.match(ref) and any(root.glob(f"*/*/{ref}/{META_FILE}"))
    return root if found else None


# ---------------------------------------------------------------------------------------------- rows


def format_float(x: float) -> str:
    """Deterministic, lossless text for a double (Python's shortest round-trip repr)."""
    return repr(float(x))


@dataclass(frozen=True)
class TransitionRecord:
    """One row of transitions.csv: a `Transition` and where it belongs."""

    session: str
    episode: int
    step: int
    dough: str
    backend: str
    seed: int
    transition: Transition

    def to_line(self) -> str:
        """The CSV line without its newline."""
        t = self.transition
        before = (*t.state.as_array(), *t.action.as_array())
        after = (*t.next_state.as_array(), t.t_start, t.t_end)
        fields = [self.session, str(self.episode), str(self.step), self.dough, self.backend, str(self.seed)]
        fields += [*map(format_float, before), str(int(t.alpha)), *map(format_float, after)]
        return ",".join(fields)


@dataclass(frozen=True)
class EpisodeRecord:
    """One row of episodes.csv. `reason` says why the initialisation ended (see `collect`);
    l_start / l_end are the perceived lengths before the first and after the last roll (m; NaN when
    the fresh ball could not be perceived)."""

    episode: int
    seed: int
    rolls: int
    reason: str
    l_start: float
    l_end: float

    def to_line(self) -> str:
        lengths = ("" if math.isnan(x) else format_float(x) for x in (self.l_start, self.l_end))
        return ",".join([str(self.episode), str(self.seed), str(self.rolls), self.reason, *lengths])


def transition_from_row(row: pd.Series | dict[str, Any]) -> Transition:
    """Rebuild the `Transition` of one row of `read_transitions`."""
    return Transition(
        state=DoughState(*(float(row[c]) for c in STATE_FIELDS)),
        action=RollAction(float(row["ell"]), float(row["delta"])),
        alpha=int(row["alpha"]),
        next_state=DoughState(*(float(row[f"{c}_next"]) for c in STATE_FIELDS)),
        t_start=float(row["t_start"]),
        t_end=float(row["t_end"]),
    )
