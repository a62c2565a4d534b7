"""The on-disk format of a collected session; nothing else in the package knows it.

    <data>/<backend>/<dough>/<session>/
        meta.json          resolved config, seed, manifest (version, git commit, argv), status
        config.yaml        the same resolved config as YAML, usable as `dough collect --config`
        transitions.csv    one row per roll, columns `COLUMNS`, SI units (m, s)
        episodes.csv       one row per initialisation: its seed, rolls, and why it ended
        frames/e<EEE>_s<SSS>.npz   depth frame SSS of initialisation EEE (frame k: the state of step k)
        plans.csv, refits.csv, truth.csv, rig.csv   a roll's records for the viewer (`roll_records`)

Crash safety: every CSV row is flushed and fsynced as it is written, so a process killed at any
moment leaves every completed row on disk and at most one cut-off last line, which `SessionWriter.
resume` truncates away and the reader reports. meta.json and frames are replaced atomically.
Floats are written with `repr` (the shortest text that reads back to the same double), so the same
numbers always give the same bytes.
"""

from .frames import crop_frame, frame_path, load_frame, save_frame
from .lock import LOCK_FILE
from .read import SessionReader, load_sessions, read_episodes, read_meta, read_transitions
from .schema import (
    COLUMNS,
    CONFIG_FILE,
    EPISODE_COLUMNS,
    EPISODES_FILE,
    META_FILE,
    TRANSITIONS_FILE,
    EpisodeRecord,
    TransitionRecord,
    check_name,
    find_session,
    format_float,
    session_path,
    transition_from_row,
)
from .write import SessionWriter

__all__ = [
    "COLUMNS",
    "CONFIG_FILE",
    "EPISODE_COLUMNS",
    "EPISODES_FILE",
    "LOCK_FILE",
    "META_FILE",
    "TRANSITIONS_FILE",
    "EpisodeRecord",
    "SessionReader",
    "SessionWriter",
    "TransitionRecord",
    "check_name",
    "crop_frame",
    "find_session",
    "format_float",
    "frame_path",
    "load_frame",
    "load_sessions",
    "read_episodes",
    "read_meta",
    "read_transitions",
    "save_frame",
    "session_path",
    "transition_from_row",
]
