"""The on-disk results of a compare experiment, crash-safe and resumable.

    <results>/<experiment>/
        experiment.json  what the trials were run with (the fingerprint a rerun must match) + manifests
        trials.csv       one row per finished trial, columns TRIAL_COLUMNS
        steps.csv        one row per executed step of those trials, STEP_COLUMNS (SI: m, s)
        endings.csv      why each trial ended and how often its model was refitted, ENDING_COLUMNS

A trial's rows go to steps.csv and endings.csv first and its trials.csv row last, each file flushed
and fsynced: trials.csv is the commit record. A killed run therefore leaves two things only: a
cut-off last line (text after a file's last newline) and the detail rows of the trial in flight,
which has no trials.csv row. On open, both are dropped and what remains is rewritten atomically in
the canonical order (condition, goal, trial). Finishing a run rewrites the files in that order
again, so the bytes do not depend on the order in which trials completed, i.e. on the executor.

Anything else that does not read back exactly as written (a line dough did not write, a line twice,
a trial twice, a trial whose detail rows disagree with its trials.csv row) is no kill's doing: it is
refused with a DataError naming the file and line, before anything in the folder is written.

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
from ..units import short_repr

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

# The columns that are not text, by how `format_value` writes them.
INT_COLUMNS = frozenset({"trial", "seed", "steps", "step", "refits"})
BOOL_COLUMNS = frozenset({"reached"})
NUMBER_COLUMNS = frozenset({
    "goal_in", "final_l", "final_w", "final_h", "final_distance", "plan_time_mean_s", "l", "w", "h",
    "ell", "delta", "alpha", "l_next", "w_next", "h_next", "plan_time_s",
})  # fmt: skip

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


def _describe(key: TrialKey) -> str:
    return f"trial (condition {key[0]}, dough {key[1]}, goal {key[2]} in, trial {key[3]})"


def _written_int(value: str) -> bool:
    """Whether `format_value` writes `value` for some int."""
    try:
        return str(int(value)) == value
    except ValueError:  # not an integer, or past Python's 4300 digits
        return False


def _written_number(value: str) -> bool:
    """Whether `format_value` writes `value` for some int or float."""
    try:
        return _written_int(value) or repr(float(value)) == value
    except ValueError:
        return False


def _problem(line: str, columns: Sequence[str]) -> tuple[str, dict[str, str] | None]:
    """(what is wrong with one line of a results CSV, "" if nothing; its row)."""
    if not line:
        return "is empty", None
    try:
        fields = next(csv.reader([line]))
    except csv.Error as exc:
        return f"is not a CSV row ({exc})", None
    if len(fields) != len(columns):
        return f"has {len(fields)} field{'s' * (len(fields) != 1)}, not {len(columns)}", None
    if csv_line(fields) != line + "\n":
        return f"is not a row as dough compare writes it: {short_repr(line, 60)}", None
    for column, value in zip(columns, fields, strict=True):
        if column in INT_COLUMNS and not _written_int(value):
            return f"{column} is {short_repr(value)}, not an integer", None
        if column in NUMBER_COLUMNS and not _written_number(value):
            written = "as Python's repr writes it (0.05, 1e-05)"
            return f"{column} is {short_repr(value)}, not a number {written}", None
        if column in BOOL_COLUMNS and value not in ("true", "false"):
            return f"{column} is {short_repr(value)}, not true or false", None
    return "", dict(zip(columns, fields, strict=True))


def _read_rows(path: Path, columns: Sequence[str]) -> list[tuple[int, dict[str, str]]]:
    """(line number, row) of every complete line of a results CSV. The text after the last newline
    is a line a killed run did not finish: left out (not even decoded: it may end inside a
    character). Any complete line that is not a row exactly as `csv_line` writes it, or repeats
    another, is a DataError naming the line."""
    if not path.is_file():
        return []
    data = path.read_bytes()
    complete = data[: data.rfind(b"\n") + 1]
    fix = (
        "dough compare did not write this line: remove it, or move "
        f"{path.parent} aside to run its trials again"
    )
    header = DataError(
        f"{path}: header is not {','.join(columns)}; these are not results of this version of "
        "dough compare: move the folder away or use another --results"
    )
    try:
        lines = complete.decode("utf-8").split("\n")[:-1]
    except UnicodeDecodeError as exc:
        n = complete.count(b"\n", 0, exc.start) + 1
        if n == 1:
            raise header from None
        raise DataError(f"{path} line {n}: is not UTF-8 text; {fix}") from None
    if lines and lines[0] != ",".join(columns):
        raise header
    rows, first_seen = [], {}
    for n, line in enumerate(lines[1:], start=2):
        problem, row = _problem(line, columns)
        if row is None:
            raise DataError(f"{path} line {n}: {problem}; {fix}")
        if line in first_seen:
            raise DataError(f"{path} line {n}: repeats line {first_seen[line]} exactly; remove line {n}")
        first_seen[line] = n
        rows.append((n, row))
    return rows


class ResultStore(contextlib.AbstractContextManager):
    """Appends finished trials to one experiment folder; see the module docstring for the rules.
    Holds the folder's lock from `open` to `close` (or until it is garbage-collected)."""

    def __init__(self, directory: Path, sort_key: SortKey, lock: FolderLock):
        self.directory = directory
        self.sort_key = sort_key
        self.trials: dict[TrialKey, dict[str, str]] = {}
        self.steps: dict[TrialKey, list[dict[str, str]]] = {}
        self.endings: dict[TrialKey, dict[str, str]] = {}
        self.warnings: list[str] = []
        self._handles: dict[str, TextIO] = {}
        self.lock = lock
        self._unlock = weakref.finalize(self, lock.release)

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
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        store = cls(directory, sort_key, acquire(directory, argv=manifest.get("argv")))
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
            runs = meta.get("runs", []) if isinstance(meta, dict) else None
            if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
                meta = None  # a hand edit: no record of the runs a rerun adds its own to
            if not isinstance(meta, dict) or meta.get("format") != META_FORMAT:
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
        self._load()  # first: a folder it refuses is left exactly as it was
        meta["runs"] = [*meta.get("runs", []), {**manifest, "code_sha256": code}]
        write_json_atomic(meta_path, meta)
        self.rewrite()

    def _load(self) -> None:
        """Read the three files into `trials`, `steps` and `endings`; see the module docstring for
        what is dropped and what is refused."""
        trials_path, steps_path, endings_path = (
            self.directory / f for f in (TRIALS_FILE, STEPS_FILE, ENDINGS_FILE)
        )
        trials = _read_rows(trials_path, TRIAL_COLUMNS)
        steps: dict[TrialKey, list[tuple[int, dict[str, str]]]] = {}
        for n, row in _read_rows(steps_path, STEP_COLUMNS):
            steps.setdefault(_key(row), []).append((n, row))
        endings: dict[TrialKey, list[tuple[int, dict[str, str]]]] = {}
        for n, row in _read_rows(endings_path, ENDING_COLUMNS):
            endings.setdefault(_key(row), []).append((n, row))
        fix = f"move {self.directory} aside to run its trials again"
        lines: dict[TrialKey, int] = {}
        for n, row in trials:
            key = _key(row)
            if key in lines:
                first = self.trials[key]
                column = next(c for c in TRIAL_COLUMNS if first[c] != row[c])
                raise DataError(
                    f"{trials_path} line {n}: {_describe(key)} is also on line {lines[key]}, with other "
                    f"values ({column} {short_repr(row[column])} here, {short_repr(first[column])} there); "
                    f"remove the wrong line, or {fix}"
                )
            try:
                self.sort_key(key)  # a row of a condition or goal this config lacks is an error here
            except DataError as exc:
                raise DataError(f"{trials_path} line {n}: {exc}") from None
            lines[key], self.trials[key] = n, row
        restore = f"restore the files as dough compare wrote them, or {fix}"
        for key, row in self.trials.items():
            mine = steps.get(key, [])
            if str(len(mine)) != row["steps"]:
                raise DataError(
                    f"{trials_path} line {lines[key]}: {_describe(key)} has steps {row['steps']}, but "
                    f"{steps_path} holds {len(mine)} rows of it; {restore}"
                )
            for i, (n, step) in enumerate(mine):
                if step["step"] != str(i):
                    raise DataError(
                        f"{steps_path} line {n}: step {step['step']} of {_describe(key)} comes where step "
                        f"{i} belongs; {restore}"
                    )
            ending = endings.get(key, [])
            if not ending:
                raise DataError(
                    f"{trials_path} line {lines[key]}: {_describe(key)} has no row in {endings_path}; "
                    f"{restore}"
                )
            if len(ending) > 1:
                raise DataError(
                    f"{endings_path} line {ending[1][0]}: a second ending of {_describe(key)} (the first is "
                    f"on line {ending[0][0]}); remove the wrong line, or {fix}"
                )
            self.steps[key] = [step for _, step in mine]
            self.endings[key] = ending[0][1]

    # ----------------------------------------------------------------------------------- writing
    def done(self, key: TrialKey) -> bool:
        return key in self.trials

    def _check_open(self) -> None:
        if not self.lock.held:
            raise OutOfOrderError(f"{self.directory}: the results store is closed; open it again to write")

    def _append(self, name: str, columns: Sequence[str], rows: list[dict[str, str]]) -> None:
        self._check_open()
        f = self._handles.get(name)
        if f is None:
            f = self._handles[name] = open(self.directory / name, "a", encoding="utf-8", newline="")
        f.write("".join(csv_line(row[c] for c in columns) for row in rows))
        f.flush()
        os.fsync(f.fileno())

    def append(self, trial: dict[str, Any], steps: Sequence[dict[str, Any]], ending: dict[str, Any]) -> None:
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
