"""Run directories: what produced them. Every run keeps its resolved config and a manifest (package
version, git commit and dirty flag, seed, command line, Python, host), so a result can be traced to
the code and settings that made it."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import yaml
from pydantic import BaseModel

from . import __version__
from .errors import ConfigError, DataError

UNKNOWN = "unknown"
_PACKAGE_DIR = Path(__file__).resolve().parent


def _git(*args: str) -> str | None:
    """Run git in the package's own checkout (not the working directory: the code is what matters)."""
    try:
        done = subprocess.run(
            ["git", *args], cwd=_PACKAGE_DIR, capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_state() -> tuple[str, bool | str]:
    """(commit, dirty) of the checkout the package runs from; ("unknown", "unknown") outside git.
    Dirty describes the source that makes a result: a tracked file changed outside data/ and
    results/, which runs rewrite themselves (their inputs are traced by their hashes instead)."""
    commit = _git("rev-parse", "HEAD")
    if not commit:
        return UNKNOWN, UNKNOWN
    status = _git("status", "--porcelain", "--untracked-files=no", "--", ":(top)", ":(top,exclude)data",
                  ":(top,exclude)results")  # fmt: skip
    return commit, (UNKNOWN if status is None else bool(status))


def build_manifest(seed: int | None, argv: list[str] | tuple[str, ...] | None = None) -> dict[str, Any]:
    """The provenance of a run as a JSON-ready dict. `argv` defaults to this process's command line."""
    commit, dirty = git_state()
    return {
        "package": "dough-cli",
        "version": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "seed": seed,
        "argv": list(sys.argv if argv is None else argv),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "host": socket.gethostname(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def first_difference(old: Any, new: Any, where: str = "") -> str | None:
    """The dotted path of the first place two JSON-like values differ, None if equal."""
    if isinstance(old, dict) and isinstance(new, dict):
        keys = sorted(set(old) | set(new), key=str)
        pairs = [(old.get(k), new.get(k), f"{where}.{k}" if where else str(k)) for k in keys]
    elif isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        pairs = [(a, b, f"{where}[{i}]") for i, (a, b) in enumerate(zip(old, new, strict=True))]
    else:
        return None if old == new else (where or "(top level)")
    for a, b, inner in pairs:
        found = first_difference(a, b, inner)
        if found:
            return found
    return None


def resolved_config_dump(model: BaseModel) -> str:
    """The model as YAML with every default filled in; loading it back gives an equal model."""
    return yaml.safe_dump(model.model_dump(mode="json"), sort_keys=False, default_flow_style=None)


def check_output_path(path: Path, option: str, kind: str, suffix: str | None = None) -> None:
    """ConfigError naming what is in the way of writing the file `path` that `option` gave (`kind`,
    e.g. "a .png file"): the path is a folder, or one of its parents is a file (the OS would say only
    "File exists" or "Not a directory", and only once the work is done), or, given `suffix` (".png"),
    its name does not end in it (in any case): the file would hold that format under another name."""
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a folder; give the path of {kind}")
    parent = next((p for p in path.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise ConfigError(
            f"{option} {path}: {parent} is a file, not a folder; move that file away or give another {option}"
        )
    if suffix is not None and path.suffix.lower() != suffix:
        found = f"ends in {path.suffix}" if path.suffix else "has no suffix"
        raise ConfigError(
            f"{option} {path}: {found}, but it is written as {kind}; give a path ending in {suffix}"
        )


@contextmanager
def atomic_file(path: Path | str, *, binary: bool = False) -> Iterator[IO[Any]]:
    """A file to write that replaces `path` only once it is complete: the text (or bytes) goes to a
    temporary file beside it (`.<name>.tmp`, the same folder, so the rename cannot cross file
    systems), is fsynced, then renamed over `path`. A reader, or a crash, sees the old file or the
    new one, never half of one; on any failure (full disk, read-only file system, Ctrl-C) the
    temporary file is removed and the error goes on, carrying `path` when the OS did not name one.
    A folder at `path` is a DataError: nothing is written."""
    path = Path(path)
    if path.is_dir():
        raise DataError(f"{path}: is a folder; give the path of a file to write")
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") if binary else open(tmp, "w", encoding="utf-8") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno is not None:  # name the file meant, not .<name>.tmp
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise


def on_data(command: str, data_root: Path | str) -> str:
    """`command` with `--data DATA_ROOT` unless that is the default folder: advice in a message then
    runs on the data folder the message is about."""
    return command if Path(data_root) == Path("data") else f"{command} --data {data_root}"


def on_results(command: str, results: Path | str) -> str:
    """`command` with `--results RESULTS` unless that is the default folder (as `on_data`)."""
    return command if Path(results) == Path("results") else f"{command} --results {results}"


def check_file_size(path: Path, limit: int, what: str) -> None:
    """DataError unless the file at `path` is at most `limit` bytes: a reader refuses, before
    reading it, a file far larger than `what` it expects can be (MiB in the message)."""
    if path.stat().st_size > limit:
        raise DataError(f"{path}: larger than {limit >> 20} MiB; not {what}")


def write_atomic(path: Path, text: str) -> None:
    """Replace `path` with `text` so that a reader (or a crash) sees the old file or the new one,
    never half of one (`atomic_file`)."""
    with atomic_file(path) as f:
        f.write(text)


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    write_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")
