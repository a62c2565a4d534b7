"""Writing a session: every row flushed and fsynced, resume after a crash."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pandas as pd

from ..errors import DataError
from ..runs import write_atomic, write_json_atomic
from ..types import DepthFrame
from .frames import frame_path, save_frame
from .read import read_episodes, read_meta, read_transitions
from .schema import (
    COLUMNS,
    CONFIG_FILE,
    EPISODE_COLUMNS,
    EPISODES_FILE,
    FORMAT,
    FRAMES_DIR,
    META_FILE,
    TRANSITIONS_FILE,
    EpisodeRecord,
    TransitionRecord,
)


def _fsync_dir(directory: Path) -> None:
    """Make a new file's name durable, not only its bytes (POSIX; a no-op where unsupported)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _truncate_partial(path: Path) -> bool:
    """Cut a file back to its last complete line; True if anything was cut."""
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return False
    with open(path, "r+b") as f:
        f.truncate(data.rfind(b"\n") + 1)
        f.flush()
        os.fsync(f.fileno())
    return True


class SessionWriter:
    """Appends rows, episodes and frames to one session folder; every row reaches the disk (flush +
    fsync) before `append` returns. Build it with `create` (new folder) or `resume` (continue one)."""

    def __init__(self, directory: Path, meta: dict[str, Any]):
        self.directory = Path(directory)
        self.meta = meta
        self.repaired: list[str] = []  # files `resume` cut back to their last complete line
        self.recorded = pd.DataFrame(columns=list(COLUMNS))  # the validated rows `resume` found
        self._rows = open(self.directory / TRANSITIONS_FILE, "a", encoding="utf-8", newline="")
        self._episodes = open(self.directory / EPISODES_FILE, "a", encoding="utf-8", newline="")

    @classmethod
    def create(
        cls, directory: Path | str, meta: dict[str, Any], config_yaml: str | None = None
    ) -> SessionWriter:
        """Make the session folder; refuse if it exists (raw data is never overwritten)."""
        directory = Path(directory)
        if directory.exists():
            raise DataError(
                f"{directory} already exists; continue it with `dough collect --resume {directory.name}` "
                "or start another with --session NAME or --seed N"
            )
        directory.parent.mkdir(parents=True, exist_ok=True)
        directory.mkdir()
        (directory / FRAMES_DIR).mkdir()
        for name, header in ((TRANSITIONS_FILE, COLUMNS), (EPISODES_FILE, EPISODE_COLUMNS)):
            with open(directory / name, "x", encoding="utf-8", newline="") as f:
                f.write(",".join(header) + "\n")
                f.flush()
                os.fsync(f.fileno())
        if config_yaml is not None:
            write_atomic(directory / CONFIG_FILE, config_yaml)
        meta = {"format": FORMAT, **meta}
        write_json_atomic(directory / META_FILE, meta)
        _fsync_dir(directory)
        _fsync_dir(directory.parent)
        return cls(directory, meta)

    @classmethod
    def resume(cls, directory: Path | str) -> SessionWriter:
        """Reopen a session: cut off a half-written last line, validate what is left (kept as
        `recorded`), append after it. `repaired` lists the files that were cut."""
        directory = Path(directory)
        meta = read_meta(directory)
        repaired = []
        for name, header in ((TRANSITIONS_FILE, COLUMNS), (EPISODES_FILE, EPISODE_COLUMNS)):
            path = directory / name
            if not path.is_file():
                raise DataError(f"{path}: missing; the session is damaged, start a new one")
            if _truncate_partial(path):
                repaired.append(name)
            if path.stat().st_size == 0:  # killed while writing the header itself
                path.write_text(",".join(header) + "\n", encoding="utf-8")
        recorded = read_transitions(directory / TRANSITIONS_FILE)
        read_episodes(directory / EPISODES_FILE)
        (directory / FRAMES_DIR).mkdir(exist_ok=True)
        writer = cls(directory, meta)
        writer.repaired, writer.recorded = repaired, recorded
        return writer

    def recorded_lines(self) -> list[str]:
        """The data lines of transitions.csv as they are on disk (no newline)."""
        return (self.directory / TRANSITIONS_FILE).read_text(encoding="utf-8").split("\n")[1:-1]

    def recorded_episodes(self) -> pd.DataFrame:
        return read_episodes(self.directory / EPISODES_FILE)

    def update_meta(self, **changes: Any) -> None:
        self.meta = {**self.meta, **changes}
        write_json_atomic(self.directory / META_FILE, self.meta)

    @staticmethod
    def _append(f, line: str) -> None:
        f.write(line + "\n")
        f.flush()
        os.fsync(f.fileno())

    def append(self, record: TransitionRecord) -> None:
        self._append(self._rows, record.to_line())

    def append_episode(self, record: EpisodeRecord) -> None:
        self._append(self._episodes, record.to_line())

    def save_frame(self, episode: int, step: int, frame: DepthFrame) -> Path:
        return save_frame(frame_path(self.directory, episode, step), frame)

    def close(self) -> None:
        self._rows.close()
        self._episodes.close()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
