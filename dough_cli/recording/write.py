"""Writing a session: every row flushed and fsynced, resume after a crash; one writer at a time."""

from __future__ import annotations

import contextlib
import os
import shlex
import shutil
import time
import weakref
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import pandas as pd

from ..errors import DataError
from ..runs import write_atomic, write_json_atomic
from ..types import DepthFrame
from .frames import frame_path, save_frame
from .lock import FolderLock, acquire, describe, recorded_holder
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
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def _naming(path: Path | str) -> Iterator[None]:
    """An OSError of writing an open file (a full disk, an I/O error) names no file; give it `path`,
    so that the one line the user sees says which file could not be written."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from None
        raise


def _write_synced(f: IO[str], text: str) -> None:
    """Write `text` to the open file `f` and make it durable (flush + fsync) before returning."""
    with _naming(f.name):
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def _truncate_partial(path: Path) -> bool:
    """Cut a file back to its last complete line; True if anything was cut."""
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return False
    with _naming(path), open(path, "r+b") as f:
        f.truncate(data.rfind(b"\n") + 1)
        f.flush()
        os.fsync(f.fileno())
    return True


def refuse_existing(directory: Path, kind: str | None = None) -> None:
    """DataError if the session folder `directory` is there: raw data is never overwritten. `kind` is
    that of the session about to be made ("roll" for `dough roll`), which decides the advice."""
    if directory.exists():
        raise _exists_error(directory, kind)


def _exists_error(directory: Path, kind: str | None = None) -> DataError:
    """`create` found the folder there: a finished or killed session, or one being written now."""
    holder = recorded_holder(directory)
    deadline = time.monotonic() + 0.5
    while holder is None and not (directory / META_FILE).exists() and time.monotonic() < deadline:
        time.sleep(0.02)  # made by a `create` that is running this moment: it locks the folder first
        holder = recorded_holder(directory)
    roll = kind == "roll"  # a roll is one episode: it is never resumed, and its name is --session's
    if holder is not None:
        return DataError(
            f"{directory} already exists and {describe(holder)} is writing it now; wait for that run "
            "to finish, or start another session with --session NAME" + ("" if roll else " or --seed N")
        )
    if roll:
        return DataError(
            f"{directory} already exists and a roll is not resumed; pick another --session NAME, or "
            "remove or move that folder"
        )
    if not (directory / META_FILE).exists():
        return DataError(
            f"{directory} already exists but holds no {META_FILE}, so it is no session to resume (a collect "
            "killed as it made it, or a folder made by hand); remove that folder, or start another session "
            "with --session NAME or --seed N"
        )
    resume = f"dough collect --resume {shlex.quote(str(directory))}"
    return DataError(
        f"{directory} already exists; continue it with `{resume}` or start another with --session NAME "
        "or --seed N"
    )


class SessionWriter(contextlib.AbstractContextManager):
    """Appends rows, episodes and frames to one session folder; every row reaches the disk (flush +
    fsync) before `append` returns. Build it with `create` (new folder) or `resume` (continue one).

    It holds the folder's lock (`recording.lock`) from `create`/`resume` to `close`: a second writer
    of the same session, in another process, is refused with the holder's pid."""

    def __init__(self, directory: Path, meta: dict[str, Any], lock: FolderLock):
        self.directory = Path(directory)
        self.meta = meta
        self.repaired: list[str] = []  # files `resume` cut back to their last complete line
        self.recorded = pd.DataFrame(columns=list(COLUMNS))  # the validated rows `resume` found
        self.lock = lock
        # A writer that is dropped without `close` still unlocks when it is collected (or at exit).
        self._unlock = weakref.finalize(self, lock.release)
        self._rows = open(self.directory / TRANSITIONS_FILE, "a", encoding="utf-8", newline="")
        self._episodes = open(self.directory / EPISODES_FILE, "a", encoding="utf-8", newline="")

    @classmethod
    def create(
        cls, directory: Path | str, meta: dict[str, Any], config_yaml: str | None = None
    ) -> SessionWriter:
        """Make the session folder and lock it; refuse if it exists (raw data is never overwritten),
        also when another process makes the same folder at the same moment."""
        directory = Path(directory)
        kind = meta.get("kind")
        refuse_existing(directory, kind)
        directory.parent.mkdir(parents=True, exist_ok=True)
        try:
            directory.mkdir()  # atomic: of two `create`s of one name exactly one gets here
        except FileExistsError:
            raise _exists_error(directory, kind) from None
        lock = acquire(directory)
        try:
            (directory / FRAMES_DIR).mkdir()
            for name, header in ((TRANSITIONS_FILE, COLUMNS), (EPISODES_FILE, EPISODE_COLUMNS)):
                with open(directory / name, "x", encoding="utf-8", newline="") as f:
                    _write_synced(f, ",".join(header) + "\n")
            if config_yaml is not None:
                write_atomic(directory / CONFIG_FILE, config_yaml)
            meta = {"format": FORMAT, **meta}
            write_json_atomic(directory / META_FILE, meta)
            _fsync_dir(directory)
            _fsync_dir(directory.parent)
            return cls(directory, meta, lock)
        except BaseException:
            # Nothing is recorded yet, and a folder without its meta.json could be neither resumed
            # nor made again: it goes, while the lock still keeps every other writer out.
            shutil.rmtree(directory, ignore_errors=True)
            lock.release()
            raise

    @classmethod
    def resume(cls, directory: Path | str) -> SessionWriter:
        """Lock the session (DataError naming the holder's pid if another process writes it), then
        cut off a half-written last line, validate what is left (kept as `recorded`), append after
        it. `repaired` lists the files that were cut."""
        directory = Path(directory)
        read_meta(directory)  # not a session folder: say so before making a lock file in it
        lock = acquire(directory)
        try:
            meta = read_meta(directory)  # again: the last writer may have changed it before it let go
            repaired = []
            for name, header in ((TRANSITIONS_FILE, COLUMNS), (EPISODES_FILE, EPISODE_COLUMNS)):
                path = directory / name
                if not path.is_file():
                    raise DataError(f"{path}: missing; the session is damaged, start a new one")
                if _truncate_partial(path):
                    repaired.append(name)
                if path.stat().st_size == 0:  # killed while writing the header itself
                    with _naming(path):
                        path.write_text(",".join(header) + "\n", encoding="utf-8")
            recorded = read_transitions(directory / TRANSITIONS_FILE)
            read_episodes(directory / EPISODES_FILE)
            (directory / FRAMES_DIR).mkdir(exist_ok=True)
            writer = cls(directory, meta, lock)
        except BaseException:
            lock.release()
            raise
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

    def append(self, record: TransitionRecord) -> None:
        _write_synced(self._rows, record.to_line() + "\n")

    def append_episode(self, record: EpisodeRecord) -> None:
        _write_synced(self._episodes, record.to_line() + "\n")

    def save_frame(self, episode: int, step: int, frame: DepthFrame) -> Path:
        return save_frame(frame_path(self.directory, episode, step), frame)

    def close(self) -> None:
        """Close the files and release the lock; the last thing a writer does (idempotent)."""
        self._rows.close()
        self._episodes.close()
        self._unlock()

    def __exit__(self, *exc) -> None:
        self.close()
