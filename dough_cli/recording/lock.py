"""One writer per folder: a `filelock` lock on `<folder>/.lock`, which also names its holder.

Every command that writes a session (`collect`, `collect --resume`, `roll`) or a results folder
(`compare`) holds the lock of that folder for the whole run. A second writer is refused with a
`DataError` naming the folder and the holder's process id, before it reads or changes anything.

The lock is an OS lock on the open file (`flock` on POSIX), not the file's existence: the operating
system releases it whenever the holder's process ends, however it ends. The file stays in the folder
(`filelock` keeps it, so that every waiter locks the same inode); while a writer holds it, it holds
that writer's pid, host, command line and start time, and a clean release empties it. A process killed
with SIGKILL (or a power cut) leaves its record behind with nothing holding the lock; the next writer
takes it over as stale and says so (a `logging` warning on this module's logger; the commands print
it as `warning: ...`).

Within one process a held lock is re-entrant: `dough compare` holds its results folders around the
whole command (tables and figures included) while the results store inside it opens the same
folders. Each `acquire` needs its own `release`; the last one unlocks.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import filelock

from ..errors import DataError

LOCK_FILE = ".lock"

log = logging.getLogger(__name__)

# Serialises this process's acquires and releases, so that the holder record is written by the
# first acquire and emptied by the last release only. An RLock: a writer dropped without `close`
# releases from its finalizer, which may run inside `acquire`.
_guard = threading.RLock()


def _parse(data: bytes) -> dict[str, Any] | None:
    try:
        info = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    return info if isinstance(info, dict) and isinstance(info.get("pid"), int) else None


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError:
        return b""


def _command(info: dict[str, Any]) -> str:
    argv = [str(a) for a in info.get("argv") or []]
    if argv:
        argv[0] = Path(argv[0]).name  # `.venv/bin/dough` -> `dough`
    text = " ".join(argv) or "command unknown"
    return text if len(text) <= 160 else text[:157] + "..."


def describe(info: dict[str, Any] | None) -> str:
    """`pid 1234 (dough collect --dough A, since <UTC time, ISO 8601>)` from a lock file's
    contents; a process that is just starting if the holder has not written them yet."""
    if not info:
        return "a process that has not said who it is yet (it is just starting)"
    where = info.get("host")
    on = f" on host {where}" if where and where != socket.gethostname() else ""
    return f"pid {info['pid']}{on} ({_command(info)}, since {info.get('since_utc', '?')})"


def _write_record(path: Path, data: bytes) -> None:
    # Through a descriptor of its own: on POSIX, closing it leaves the lock (held on filelock's open
    # file description) in place.
    fd = os.open(path, os.O_WRONLY)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)
    finally:
        os.close(fd)


class FolderLock(contextlib.AbstractContextManager):
    """One acquire of a folder's lock; `release` it (or use it as a context manager). Releasing twice
    is harmless. `stale` is the holder a stale lock was taken over from (its pid, argv, ...) or None."""

    def __init__(self, directory: Path, lock: filelock.BaseFileLock, stale: dict[str, Any] | None):
        self.directory, self.stale = directory, stale
        self._lock: filelock.BaseFileLock | None = lock

    @property
    def held(self) -> bool:
        return self._lock is not None

    def release(self) -> None:
        with _guard:
            lock, self._lock = self._lock, None
            if lock is None:
                return
            if lock.lock_counter == 1:
                with contextlib.suppress(OSError):  # a folder moved or removed meanwhile
                    _write_record(self.directory / LOCK_FILE, b"")
            lock.release()

    def __exit__(self, *exc) -> None:
        self.release()


def busy_message(directory: Path, info: dict[str, Any] | None) -> str:
    return (
        f"{directory}: in use by {describe(info)}; only one process may write it at a time (a second "
        "writer would duplicate its rows). If that is another run of yours, wait for it to finish; to "
        "continue it yourself, stop it (Ctrl-C) first, then run this again"
    )


def acquire(directory: Path | str, *, argv: list[str] | None = None) -> FolderLock:
    """Lock the existing folder `directory` for writing, or raise DataError naming who holds it.
    `argv` (default: this process's command line) goes into the lock file for that message."""
    directory = Path(directory)
    if not directory.is_dir():
        raise DataError(f"{directory}: no such folder")
    path = directory / LOCK_FILE
    # One lock object per folder in this process (a singleton by path): its counter is what makes
    # the lock re-entrant, across threads too.
    lock = filelock.FileLock(os.path.realpath(path), timeout=0, thread_local=False, is_singleton=True)
    with _guard:
        try:
            lock.acquire()
        except filelock.Timeout:
            raise DataError(busy_message(directory, _wait_for_info(path))) from None
        except OSError as exc:
            raise DataError(f"{path}: cannot lock ({exc.strerror})") from None
        stale = None
        if lock.lock_counter == 1:
            previous = _read(path)
            stale = (_parse(previous) or {"pid": "unknown"}) if previous.strip() else None
            _write_record(path, json.dumps(_holder_info(argv)).encode("utf-8") + b"\n")
    if stale is not None:
        log.warning(
            "%s: took over the lock left by %s, which ended without releasing it (killed?); "
            "everything it completed is kept",
            directory,
            describe(stale),
        )
    return FolderLock(directory, lock, stale)


def _holder_info(argv: list[str] | None) -> dict[str, Any]:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "argv": list(sys.argv if argv is None else argv),
        "since_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def _wait_for_info(path: Path, patience_s: float = 0.5) -> dict[str, Any] | None:
    """The holder's record; it writes it just after taking the lock, so a moment's wait covers a
    holder that is starting right now."""
    deadline = time.monotonic() + patience_s
    while True:
        info = _parse(_read(path))
        if info is not None or time.monotonic() > deadline:
            return info
        time.sleep(0.01)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _held(path: Path) -> bool:
    """Whether an open file holds the OS lock on `path` now. The probe holds the lock for a moment
    (a writer taking it in that moment is refused as busy), so it runs only where a record names a
    living process: a writer writes its record once it holds the lock."""
    try:
        import fcntl
    except ImportError:  # no flock (Windows): the record's living pid is all there is to go by
        return True
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # which lets go of a lock this probe took
    return False


def recorded_holder(directory: Path | str) -> dict[str, Any] | None:
    """Who the lock file of `directory` says holds it, if that process is alive on this host and
    the lock is held (a killed run's pid may belong to another process since); None otherwise.
    Only for wording messages: `acquire` is what decides."""
    path = Path(directory) / LOCK_FILE
    info = _parse(_read(path))
    if info is None or info.get("host") != socket.gethostname() or not _alive(info["pid"]):
        return None
    return info if _held(path) else None


@contextlib.contextmanager
def report_to(echo: Callable[[str], None]) -> Iterator[None]:
    """While inside, send this module's warnings (stale locks taken over) to `echo` as
    `warning: ...` lines instead of the logging default."""

    class _Echo(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            echo(f"warning: {record.getMessage()}")

    handler = _Echo(logging.WARNING)
    propagate = log.propagate
    log.addHandler(handler)
    log.propagate = False
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.propagate = propagate
