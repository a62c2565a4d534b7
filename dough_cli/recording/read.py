"""Reading sessions back: every row checked, the first bad one named by row and column.

A session is data from outside (copied, edited, damaged), so every number is read strictly: plain
ASCII decimal text as the writer writes it, integers within a signed 64-bit column, floats finite,
and lengths within the physical range `units.MAX_LENGTH_M` (sizes and action positive). Files are
read whole, so each is capped in size first."""

from __future__ import annotations

import hashlib
import json
import math
import re
import shlex
from pathlib import Path
from typing import Any

import pandas as pd

from ..errors import DataError
from ..runs import check_file_size
from ..types import DepthFrame
from ..units import MAX_LENGTH_M, short_repr
from .frames import frame_path, load_frame
from .schema import (
    COLUMNS,
    EPISODE_COLUMNS,
    EPISODES_FILE,
    FLOAT_COLUMNS,
    FORMAT,
    FRAMES_DIR,
    INT_COLUMNS,
    META_FILE,
    NAME_PATTERN,
    POSITIVE_COLUMNS,
    TEXT_COLUMNS,
    TRANSITIONS_FILE,
)

MAX_CSV_BYTES = 256 << 20  # a full session (collect's cap: 100,000 rolls) is about 40 MB
MAX_META_BYTES = 10 << 20  # meta.json: a config and a manifest per resume, a few KB
INT64_MAX = 2**63 - 1
_INT = re.compile(r"-?[0-9]{1,19}", re.ASCII)
_FLOAT = re.compile(r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]{1,4})?", re.ASCII)
POSITION_COLUMNS = ("x_h", "y_h", "x_h_next", "y_h_next")


def _int(text: str) -> int | None:
    """`text` as an integer if it is plain decimal text that fits a signed 64-bit column, else None."""
    if not _INT.fullmatch(text):
        return None
    value = int(text)
    return value if -INT64_MAX - 1 <= value <= INT64_MAX else None


def _float(text: str) -> float | None:
    """`text` as a float if it is plain decimal text (what `format_float` writes), else None.
    "inf" and "nan" come back as floats so the caller can say they are not finite."""
    if _FLOAT.fullmatch(text) or text.lower() in ("inf", "-inf", "+inf", "nan", "-nan", "+nan"):
        return float(text)
    return None


def _read_lines(path: Path, header: tuple[str, ...]) -> tuple[list[str], str | None]:
    """(complete data lines, cut-off last line or None), after checking the header exactly."""
    if not path.is_file():
        raise DataError(f"{path}: file not found; is this a session folder written by `dough collect`?")
    check_file_size(path, MAX_CSV_BYTES, "a session file (or a damaged one)")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte {exc.start}); the file is damaged") from None
    lines = text.split("\n")
    partial = lines.pop() or None  # text after the last newline: a row the writer did not finish
    if not lines:
        raise DataError(f"{path}: no complete header line; expected: {','.join(header)}")
    got = lines[0].split(",")
    if tuple(got) != header:
        for i, want in enumerate(header):
            if i >= len(got) or got[i] != want:
                found = short_repr(got[i]) if i < len(got) else "nothing"
                raise DataError(
                    f"{path}: header column {i + 1} is {found}, expected {want!r}; "
                    f"the header must be exactly: {','.join(header)}"
                )
        raise DataError(f"{path}: header has {len(got)} columns, expected {len(header)}: {','.join(header)}")
    return lines[1:], partial


def _bad(path: Path, row: int, column: str, problem: str) -> DataError:
    return DataError(f"{path}: row {row} (line {row + 1}), column {column}: {problem}")


def _parse_row(path: Path, row: int, line: str) -> dict[str, Any]:
    fields = line.split(",")
    if len(fields) != len(COLUMNS):
        raise DataError(
            f"{path}: row {row} (line {row + 1}) has {len(fields)} fields, expected {len(COLUMNS)}"
        )
    values: list[Any] = []
    for column, text in zip(COLUMNS, fields, strict=True):
        if column in TEXT_COLUMNS:
            if not NAME_PATTERN.fullmatch(text):
                raise _bad(path, row, column, f"{short_repr(text)} is not a plain name")
            values.append(text)
        elif column in INT_COLUMNS:
            value = _int(text)
            if value is None:
                raise _bad(path, row, column, f"{short_repr(text)} is not an integer (of at most 64 bits)")
            if column == "alpha" and value not in (-1, 1):
                raise _bad(path, row, column, f"{value} must be -1 or 1")
            if column != "alpha" and value < 0:
                raise _bad(path, row, column, f"{value} must not be negative")
            values.append(value)
        else:
            value = _float(text)
            if value is None:
                raise _bad(path, row, column, f"{short_repr(text)} is not a number")
            if not math.isfinite(value):
                raise _bad(path, row, column, f"{short_repr(text)} is not finite")
            if column in POSITIVE_COLUMNS and value <= 0:
                raise _bad(path, row, column, f"{short_repr(text)} must be positive (metres)")
            if column in POSITIVE_COLUMNS + POSITION_COLUMNS and abs(value) > MAX_LENGTH_M:
                raise _bad(
                    path,
                    row,
                    column,
                    f"{short_repr(text)} m is beyond the physical range (+-{MAX_LENGTH_M:g} m)",
                )
            values.append(value)
    return dict(zip(COLUMNS, values, strict=True))


def _check_follows(path: Path, n: int, cur: dict[str, Any], prev: dict[str, Any] | None) -> None:
    """Row `n` after row `n - 1`: episodes in order, steps 0, 1, 2, ... within each, one seed per
    episode, one session, dough and backend per file."""
    if cur["t_end"] < cur["t_start"]:
        raise _bad(path, n, "t_end", f"{cur['t_end']} is before t_start {cur['t_start']}")
    if prev is None:
        if cur["step"] != 0:
            raise _bad(path, n, "step", f"the first row must be step 0, found {cur['step']}")
        return
    for c in TEXT_COLUMNS:
        if cur[c] != prev[c]:
            raise _bad(path, n, c, f"{cur[c]!r} differs from the rows above ({prev[c]!r})")
    episode, step = cur["episode"], cur["step"]
    if episode < prev["episode"]:
        raise _bad(path, n, "episode", f"{episode} comes after episode {prev['episode']}")
    if episode > prev["episode"] and step != 0:
        raise _bad(path, n, "step", f"episode {episode} must start at step 0, found {step}")
    if episode == prev["episode"] and step != prev["step"] + 1:
        raise _bad(path, n, "step", f"{step} does not follow step {prev['step']} of episode {episode}")
    if episode == prev["episode"] and cur["seed"] != prev["seed"]:
        raise _bad(path, n, "seed", f"changes within episode {episode}")


def read_transitions(path: Path | str, *, allow_partial: bool = False) -> pd.DataFrame:
    """Read and validate a transitions.csv: exact header, types, finite values, positive sizes,
    alpha in {-1, 1}, ordered episodes and steps. Raises DataError naming the file, the first bad
    row (1-based, header excluded) and column. A cut-off last row (the writer was killed mid-row) is
    an error unless `allow_partial`, which drops it.

    Returns one row per roll: text columns as str, episode/step/seed/alpha as int64, the rest float64
    in metres and seconds."""
    path = Path(path)
    lines, partial = _read_lines(path, COLUMNS)
    if partial is not None and not allow_partial:
        row = len(lines) + 1
        raise DataError(
            f"{path}: row {row} (line {row + 1}) is cut off (the writer stopped mid-row); delete that line "
            f"(the text after the last newline) to keep the complete rows above it, or `dough collect "
            f"--resume {shlex.quote(str(path.parent))}` repairs a collect session and goes on collecting it"
        )
    rows: list[dict[str, Any]] = []
    for n, line in enumerate(lines, start=1):
        rows.append(_parse_row(path, n, line))
        _check_follows(path, n, rows[-1], rows[-2] if n > 1 else None)
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    dtypes = {c: "int64" for c in INT_COLUMNS} | {c: "float64" for c in FLOAT_COLUMNS}
    dtypes |= {c: "str" for c in TEXT_COLUMNS}
    return frame.astype(dtypes)


def read_episodes(path: Path | str) -> pd.DataFrame:
    """Read episodes.csv (cut-off last line dropped: the writer may have been killed). Columns
    `EPISODE_COLUMNS`; l_start / l_end are NaN where empty."""
    path = Path(path)
    lines, _ = _read_lines(path, EPISODE_COLUMNS)
    rows = []
    for n, line in enumerate(lines, start=1):
        fields = line.split(",")
        if len(fields) != len(EPISODE_COLUMNS):
            raise DataError(f"{path}: row {n} has {len(fields)} fields, expected {len(EPISODE_COLUMNS)}")
        ints = [_int(v) for v in fields[:3]]
        lengths = [_float(v) if v else math.nan for v in fields[4:]]
        if (
            any(v is None or v < 0 for v in ints)
            or any(v is None or not (math.isnan(v) or 0 < v <= MAX_LENGTH_M) for v in lengths)
            or not NAME_PATTERN.fullmatch(fields[3])
        ):
            raise DataError(
                f"{path}: row {n}: {short_repr(line)} does not read as {','.join(EPISODE_COLUMNS)} "
                f"(non-negative integers, a reason, lengths in (0, {MAX_LENGTH_M:g}] m or empty)"
            )
        if ints[0] != n - 1:
            raise DataError(
                f"{path}: row {n}, column episode: {ints[0]}, expected {n - 1} (episodes in order)"
            )
        rows.append((*ints, fields[3], *lengths))
    dtypes = dict(zip(EPISODE_COLUMNS, ("int64", "int64", "int64", "str", "float64", "float64"), strict=True))
    return pd.DataFrame(rows, columns=list(EPISODE_COLUMNS)).astype(dtypes)


def read_meta(directory: Path | str) -> dict[str, Any]:
    path = Path(directory) / META_FILE
    if not path.is_file():
        raise DataError(f"{path}: not found; {Path(directory)} is not a session folder")
    check_file_size(path, MAX_META_BYTES, "a session's meta.json")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError, 5000 digits
        raise DataError(f"{path}: not valid JSON ({short_repr(str(exc))}); the file is damaged") from None
    if not isinstance(meta, dict):
        raise DataError(f"{path}: not a {FORMAT} session (a JSON {type(meta).__name__}, not an object)")
    if meta.get("format") != FORMAT:
        raise DataError(f"{path}: not a {FORMAT} session (format {short_repr(meta.get('format'))})")
    return meta


class SessionReader:
    """Read access to one session folder."""

    def __init__(self, directory: Path | str):
        self.directory = Path(directory)
        self.meta = read_meta(self.directory)

    def transitions(self, *, allow_partial: bool = False) -> pd.DataFrame:
        return read_transitions(self.directory / TRANSITIONS_FILE, allow_partial=allow_partial)

    def episodes(self) -> pd.DataFrame:
        return read_episodes(self.directory / EPISODES_FILE)

    def frame_paths(self) -> list[Path]:
        return sorted((self.directory / FRAMES_DIR).glob("e*_s*.npz"))

    def frame(self, episode: int, step: int) -> DepthFrame:
        return load_frame(frame_path(self.directory, episode, step))


def load_sessions(root: Path | str, dough: str, *, folders: bool = False) -> pd.DataFrame:
    """Every session of `dough` under `<root>/<any backend>/<dough>/`, concatenated in sorted
    folder order (so the result is deterministic). Raises DataError when there is none, and when two
    sessions hold the same transitions but for their names and backends (the same collect run twice,
    or collected again on the replay backend, or a dry run's simulated rig beside the simulator): fitting
    both would count every roll twice and let the k-fold error see its own training rows; and when a
    session's rows are of another dough (a session moved into the wrong folder). Sessions
    without a row are left out of that check: they count nothing twice, and two collects whose every
    ball ended before its first roll are not the same run.

    With `folders`, a column `folder` holds each row's session folder under `root` (`sim/A/A-s0`):
    it tells sessions apart where the names in their rows do not (the default name on two backends,
    a copy renamed)."""
    pattern = f"*/{dough}/*/{TRANSITIONS_FILE}"
    paths = sorted(Path(root).glob(pattern))
    if not paths:
        raise DataError(
            f"no sessions for dough {dough!r} under {Path(root)}/{pattern.rsplit('/', 1)[0]}; "
            f"collect some first: dough collect --dough {dough}"
        )
    root, frames, seen = Path(root), [], {}
    for path in paths:
        frame = read_transitions(path)
        frames.append(frame)
        if frame.empty:
            continue
        if (found := str(frame["dough"].iloc[0])) != dough:  # one dough per file (read_transitions)
            raise DataError(
                f"{path}: its rows are of dough {found!r}, not {dough!r}; move {path.parent.name} to "
                f"{path.parent.parent.parent / found}/ so that it is not fitted as dough {dough}"
            )
        rows = pd.util.hash_pandas_object(frame.drop(columns=["session", "backend"]), index=False).to_numpy()
        digest = hashlib.sha256(rows.tobytes()).hexdigest()
        if digest in seen:
            raise DataError(
                f"{path.parent} holds the same transitions as {seen[digest]} (the same collect run "
                f"twice, or again on the replay of the other); move one of them out of {Path(root)} so "
                "that no roll is counted twice"
            )
        seen[digest] = path.parent
    if folders:
        frames = [
            frame.assign(folder=path.parent.relative_to(root).as_posix())
            for frame, path in zip(frames, paths, strict=True)
        ]
    return pd.concat(frames, ignore_index=True)
