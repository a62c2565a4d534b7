"""The on-disk results of a compare experiment, crash-safe and resumable.

    <results>/<experiment>/
        experiment.json  what the trials were run with (the fingerprint a rerun must match) + manifests
        trials.csv       one row per finished trial, columns TRIAL_COLUMNS
        steps.csv        one row per executed step of those trials, STEP_COLUMNS (SI: m, s)
        endings.csv      why each trial ended and how often its model was refitted, ENDING_COLUMNS

A trial's rows go to steps.csv and endings.csv first and its trials.csv row last, each file flushed
and fsynced: trials.csv is the commit record. On open, a cut-off last line is dropped, and so is
every trial whose detail rows do not match its trials.csv row (the trial in flight when a run was
killed); what remains is rewritten atomically in the canonical order (condition, goal, trial).
Finishing a run rewrites the files in that order again, so the bytes do not depend on the order in
which trials completed, i.e. on the executor.

One writer at a time: `ResultStore.open` locks the folder (`recording.lock`, an OS file lock released
however the process ends) until `close`; a second `dough compare` into the same folder is refused
with the first one's pid before it reads or writes anything.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import weakref
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, TextIO

from ..errors import ConfigError, DataError, OutOfOrderError
from ..recording.lock import FolderLock, acquire
from ..runs import first_difference, write_atomic, write_json_atomic

TRIAL_COLUMNS = (
    "experiment", "condition", "dough", "model_init", "planner", "goal_in", "trial", "seed", "steps",
    "reached", "final_l", "final_w", "final_h", "final_distance", "plan_time_mean_s",
)  # fmt: skip
STEP_COLUMNS = (
    "experiment", "condition", "dough", "goal_in", "trial", "step", "l", "w", "h", "ell", "delta",
    "alpha", "l_next", "w_next", "h_next", "plan_time_s",
)  # fmt: skip
ENDING_COLUMNS = ("experiment", "condition", "dough", "goal_in", "trial", "reason", "refits")

# Wall-clock measurements: the only fields that differ between two runs of the same config.
TIMING_COLUMNS = ("plan_time_mean_s", "plan_time_s")

TRIALS_FILE, STEPS_FILE, ENDINGS_FILE, META_FILE = "trials.csv", "steps.csv", "endings.csv", "experiment.json"
META_FORMAT = "dough-experiment/1"

# (condition, dough, goal_in as written, trial as written): one trial.
TrialKey = tuple[str, str, str, str]
SortKey = Callable[[TrialKey], tuple[int, int, int]]


def format_value(value: Any) -> str:
    """Floats as `repr` (the shortest text that reads back to the same double), bools lower-case."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def csv_line(values: Iterable[Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([format_value(v) for v in values])
    return buf.getvalue()


def _key(row: dict[str, str]) -> TrialKey:
    return (row["condition"], row["dough"], row["goal_in"], row["trial"])


def _read_rows(path: Path, columns: Sequence[str]) -> list[dict[str, str]]:
    """The complete rows of a results CSV; a cut-off last line (no newline, or too few fields) is
    dropped: it is what a killed run leaves."""
    if not path.is_file():
        return []
    text = path.read_text(encoding="utf-8")
    lines = list(csv.reader(io.StringIO(text[: text.rfind("\n") + 1])))  # up to the last newline
    if not lines:
        return []
    if tuple(lines[0]) != tuple(columns):
        raise DataError(
            f"{path}: header is not {','.join(columns)}; these are not results of this version of "
            "dough compare: move the folder away or use another --results"
        )
    return [dict(zip(columns, line, strict=True)) for line in lines[1:] if len(line) == len(columns)]


class ResultStore(contextlib.AbstractContextManager):
    """Appends finished trials to one experiment folder; see the module docstring for the rules.
    Holds the folder's lock from `open` to `close` (or until it is garbage-collected)."""

    def __init__(self, directory: Path, sort_key: SortKey):
        self.directory = Path(directory)
        self.sort_key = sort_key
        self.trials: dict[TrialKey, dict[str, str]] = {}
        self.steps: dict[TrialKey, list[dict[str, str]]] = {}
        self.endings: dict[TrialKey, dict[str, str]] = {}
        self.dropped = 0
        self.warnings: list[str] = []
        self._handles: dict[str, TextIO] = {}
        self.lock: FolderLock | None = None
        self._unlock: weakref.finalize | None = None

    # ----------------------------------------------------------------------------------- opening
    @classmethod
    def open(
        cls,
        directory: Path | str,
        fingerprint: dict[str, Any],
        manifest: dict[str, Any],
        sort_key: SortKey,
        code: str = "",
        read_now: Callable[[Any], Any] | None = None,
    ) -> ResultStore:
        """Open (creating) `directory` for `fingerprint`; a folder made with another config is refused.
        `read_now` reads a recorded fingerprint as this code would write it (a config field added
        since, at its default, is no difference). `code` identifies the package source; a change
        is a warning (`warnings`), not a refusal: editing a comment must not throw away hours of
        trials, but the person should know."""
        store = cls(Path(directory), sort_key)
        store.directory.mkdir(parents=True, exist_ok=True)
        store.lock = acquire(store.directory, argv=manifest.get("argv"))
        store._unlock = weakref.finalize(store, store.lock.release)
        try:
            store._open(fingerprint, manifest, code, read_now)
        except BaseException:
            store.close()
            raise
        return store

    def _open(
        self, fingerprint: dict[str, Any], manifest: dict[str, Any], code: str, read_now: Callable | None
    ) -> None:
        meta_path = self.directory / META_FILE
        meta: dict[str, Any] = {
            "format": META_FORMAT,
            "fingerprint": fingerprint,
            "code_sha256": code,
            "runs": [],
        }
        if meta_path.is_file():
            try:
                meta = json.loads(meta_path.read_text())
            except json.JSONDecodeError as exc:
                raise DataError(f"{meta_path}: not valid JSON ({exc.msg}); move the folder away") from None
            if meta.get("format") != META_FORMAT:
                raise DataError(f"{meta_path}: not a {META_FORMAT} file; move the folder away")
            recorded = meta.get("fingerprint")
            changed = first_difference(read_now(recorded) if read_now else recorded, fingerprint)
            if changed:
                raise ConfigError(
                    f"{self.directory}: {changed} differs from what these results were made with; "
                    "run into another folder (--results DIR) or remove this one to start over"
                )
        elif any((self.directory / f).exists() for f in (TRIALS_FILE, STEPS_FILE, ENDINGS_FILE)):
            raise DataError(
                f"{self.directory}: holds results but no {META_FILE}; move the folder away or use another "
                "--results"
            )
        if meta.get("code_sha256") != code:
            first = (meta.get("runs") or [{}])[0]
            self.warnings.append(
                f"{self.directory}: the dough_cli source differs from the one its first trials ran "
                f"with (git {first.get('git_commit', '?')}, dirty {first.get('git_dirty', '?')}); "
                "trials from both versions will be mixed unless you start a fresh --results folder"
            )
        meta["runs"] = [*meta.get("runs", []), {**manifest, "code_sha256": code}]
        write_json_atomic(meta_path, meta)
        self._load()
        self.rewrite()

    def _load(self) -> None:
        trials = _read_rows(self.directory / TRIALS_FILE, TRIAL_COLUMNS)
        steps: dict[TrialKey, list[dict[str, str]]] = {}
        for row in _read_rows(self.directory / STEPS_FILE, STEP_COLUMNS):
            steps.setdefault(_key(row), []).append(row)
        endings: dict[TrialKey, list[dict[str, str]]] = {}
        for row in _read_rows(self.directory / ENDINGS_FILE, ENDING_COLUMNS):
            endings.setdefault(_key(row), []).append(row)
        for row in trials:
            key = _key(row)
            ok = (
                key not in self.trials
                and len(endings.get(key, ())) == 1
                and str(len(steps.get(key, ()))) == row["steps"]
            )
            if not ok:
                self.dropped += 1
                continue
            self.sort_key(key)  # a row of a condition or goal this config lacks is an error here
            self.trials[key] = row
            self.steps[key] = steps[key] if key in steps else []
            self.endings[key] = endings[key][0]

    # ----------------------------------------------------------------------------------- writing
    def done(self, key: TrialKey) -> bool:
        return key in self.trials

    def _check_open(self) -> None:
        if self.lock is not None and not self.lock.held:
            raise OutOfOrderError(f"{self.directory}: the results store is closed; open it again to write")

    def _append(self, name: str, columns: Sequence[str], rows: list[dict[str, str]]) -> None:
        self._check_open()
        f = self._handles.get(name)
        if f is None:
            f = self._handles[name] = open(self.directory / name, "a", encoding="utf-8", newline="")
        f.write("".join(csv_line(row[c] for c in columns) for row in rows))
        f.flush()
        os.fsync(f.fileno())

    def append(self, trial: dict[str, Any], steps: list[dict[str, Any]], ending: dict[str, Any]) -> None:
        """Record one finished trial (values are formatted here); durable when this returns."""
        trial_row = {c: format_value(trial[c]) for c in TRIAL_COLUMNS}
        step_rows = [{c: format_value(s[c]) for c in STEP_COLUMNS} for s in steps]
        ending_row = {c: format_value(ending[c]) for c in ENDING_COLUMNS}
        key = _key(trial_row)
        self._append(STEPS_FILE, STEP_COLUMNS, step_rows)
        self._append(ENDINGS_FILE, ENDING_COLUMNS, [ending_row])
        self._append(TRIALS_FILE, TRIAL_COLUMNS, [trial_row])
        self.trials[key], self.steps[key], self.endings[key] = trial_row, step_rows, ending_row

    def rewrite(self) -> None:
        """Replace the three CSVs, atomically each, with every recorded trial in canonical order."""
        self._check_open()
        self._close_handles()
        keys = sorted(self.trials, key=self.sort_key)
        files = (
            (TRIALS_FILE, TRIAL_COLUMNS, [self.trials[k] for k in keys]),
            (STEPS_FILE, STEP_COLUMNS, [s for k in keys for s in self.steps[k]]),
            (ENDINGS_FILE, ENDING_COLUMNS, [self.endings[k] for k in keys]),
        )
        for name, columns, rows in files:
            text = csv_line(columns) + "".join(csv_line(r[c] for c in columns) for r in rows)
            write_atomic(self.directory / name, text)

    def _close_handles(self) -> None:
        for f in self._handles.values():
            f.close()
        self._handles.clear()

    def close(self) -> None:
        """Close the files and release the folder's lock (idempotent); the store is read-only after."""
        self._close_handles()
        if self._unlock is not None:
            self._unlock()

    def __exit__(self, *exc) -> None:
        self.close()


def deterministic_text(path: Path | str) -> str:
    """A results CSV with its wall-clock columns blanked: what must be identical, byte for byte,
    between two runs of one config on any executor."""
    rows = list(csv.reader(io.StringIO(Path(path).read_text(encoding="utf-8"))))
    if not rows:
        return ""
    blank = [i for i, c in enumerate(rows[0]) if c in TIMING_COLUMNS]
    return "".join(
        csv_line("" if i in blank and n else v for i, v in enumerate(r)) for n, r in enumerate(rows)
    )
