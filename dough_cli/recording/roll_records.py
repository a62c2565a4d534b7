"""What a roll records for the viewer beside its session: the plans, the refits and, on the
simulator, the true state. Each goes to a CSV of its own, so that transitions.csv, episodes.csv,
meta.json and the frames are the same bytes with or without them:

    plans.csv    episode, step, k, ell, delta, l, w, h: the sequence the planner chose from state
                 `step` (k = 1..H; k = 1 was executed) and the state its model predicts after each
                 action, every H rows of one plan written at once
    refits.csv   episode, step, refitted, offline_rows, on_policy_rows, on_policy_weight: a refit
                 due after roll `step` (0-based, as transitions.csv counts), whether it fitted (0: too
                 few rows, the model is kept) and the rows it was fitted on: that many rows of the
                 model's offline data and this roll's first `on_policy_rows` rows of transitions.csv
    truth.csv    episode, step, l, w, h, x_h, y_h, l_true, ..., y_h_true: each recorded state as
                 perceived and the simulator's true state beside it
    rig.csv      episode, step, k, label, x, y, z, x_actual, y_actual, z_actual, gripper_requested,
                 gripper_position, gripper_object: move k (1..K) of roll `step` on the rig or its dry
                 run (types.RigReading): its waypoint label, the TCP position sent and
                 the one the arm reported after the move (m; nan in a dry run), and the gripper's
                 requested and reached position (0-255) and OBJ flag, the same on each row of a
                 roll (reached and OBJ empty in a dry run)

Written as the session's own CSVs are (floats as repr, every write flushed and fsynced), each file
made with its first row: a roll whose planner uses no model has no plans.csv, a roll without refits
no refits.csv, a roll off the simulator no truth.csv, a roll off the rig no rig.csv.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import IO

import numpy as np
import pandas as pd

from ..errors import DataError
from ..types import STATE_FIELDS, DoughState, RollAction
from .read import _float, _int, _read_lines
from .schema import format_float
from .write import _write_synced

PLANS_FILE = "plans.csv"
REFITS_FILE = "refits.csv"
TRUTH_FILE = "truth.csv"
PLAN_COLUMNS = ("episode", "step", "k", "ell", "delta", "l", "w", "h")
REFIT_COLUMNS = ("episode", "step", "refitted", "offline_rows", "on_policy_rows", "on_policy_weight")
TRUTH_COLUMNS = ("episode", "step", *STATE_FIELDS, *(f"{name}_true" for name in STATE_FIELDS))
RIG_FILE = "rig.csv"
RIG_COLUMNS = (
    "episode", "step", "k", "label", "x", "y", "z", "x_actual", "y_actual", "z_actual", "gripper_requested",
    "gripper_position", "gripper_object",
)  # fmt: skip
# Each file's columns and what each holds: i an integer, f a float, s text, o an integer or empty.
_FILES = {
    PLANS_FILE: (PLAN_COLUMNS, "iiifffff"),
    REFITS_FILE: (REFIT_COLUMNS, "iiiiif"),
    TRUTH_FILE: (TRUTH_COLUMNS, "ii" + "f" * 2 * len(STATE_FIELDS)),
    RIG_FILE: (RIG_COLUMNS, "iiisffffffioo"),
}
_DTYPES = {"i": "int64", "f": "float64", "s": "object", "o": "Int64"}


class _Lines:
    """One CSV, made (never overwritten) with its header at the first write."""

    def __init__(self, path: Path, header: Sequence[str]):
        self.path, self.header = path, header
        self._file: IO[str] | None = None

    def write(self, lines: list[str]) -> None:
        if self._file is None:
            self._file = open(self.path, "x", encoding="utf-8", newline="")
            lines = [",".join(self.header), *lines]
        _write_synced(self._file, "".join(f"{line}\n" for line in lines))

    def close(self) -> None:
        if self._file is not None:
            self._file.close()


class RollRecords(contextlib.AbstractContextManager):
    """Appends the plans, refits and true states of episode `episode` to the files of the session
    folder `directory` (see the module docstring)."""

    def __init__(self, directory: Path | str, episode: int = 0):
        self.episode = episode
        self._files = {name: _Lines(Path(directory) / name, columns) for name, (columns, _) in _FILES.items()}

    def _line(self, step: int, ints: Sequence[int], floats: Sequence[float]) -> str:
        return ",".join([str(self.episode), str(step), *map(str, ints), *map(format_float, floats)])

    def plan(self, step: int, actions: Sequence[RollAction], predicted: np.ndarray) -> None:
        """The plan made from state `step`: its actions (m) and the (H, 3) states (m) predicted after them."""
        self._files[PLANS_FILE].write([
            self._line(step, [k], [a.ell, a.delta, *s])
            for k, (a, s) in enumerate(zip(actions, np.asarray(predicted, float), strict=True), start=1)
        ])  # fmt: skip

    def refit(self, step: int, refitted: bool, offline_rows: int, on_policy_rows: int, weight: float) -> None:
        line = self._line(step, [int(refitted), offline_rows, on_policy_rows], [weight])
        self._files[REFITS_FILE].write([line])

    def state(self, step: int, perceived: DoughState, true: DoughState) -> None:
        self._files[TRUTH_FILE].write([self._line(step, [], [*perceived.as_array(), *true.as_array()])])

    def rig(self, step: int, reading) -> None:
        """What the rig reported of roll `step` (a types.RigReading)."""
        gripper = ",".join(
            "" if v is None else str(v) for v in (reading.requested, reading.position, reading.object)
        )
        self._files[RIG_FILE].write([
            f"{self.episode},{step},{k},{label},{','.join(map(format_float, (*sent, *got)))},{gripper}"
            for k, (label, sent, got) in enumerate(zip(reading.labels, reading.commanded, reading.actual,
                                                       strict=True), start=1)
        ])  # fmt: skip

    def close(self) -> None:
        for part in self._files.values():
            part.close()

    def __exit__(self, *exc) -> None:
        self.close()


def read_roll_records(directory: Path | str, name: str) -> pd.DataFrame | None:
    """The rows of `name` (PLANS_FILE, REFITS_FILE, TRUTH_FILE or RIG_FILE) in the session folder
    `directory`, None where the session has no such file; a cut-off last line (a killed writer) is
    left out. DataError naming the row for a field that does not read as its column's kind."""
    if name not in _FILES:
        raise ValueError(f"read_roll_records reads {', '.join(_FILES)}, not {name!r}")
    columns, kinds = _FILES[name]
    path = Path(directory) / name
    if not path.is_file():
        return None
    lines, _ = _read_lines(path, columns)
    read = {"i": _int, "f": _float, "s": lambda t: t or None, "o": lambda t: pd.NA if t == "" else _int(t)}
    rows = []
    for n, line in enumerate(lines, start=1):
        fields = line.split(",")
        values = [read[kind](t) for kind, t in zip(kinds, fields, strict=False)]
        if len(fields) != len(columns) or any(v is None for v in values):
            raise DataError(f"{path}: row {n} (line {n + 1}) does not read as {','.join(columns)}")
        rows.append(values)
    frame = pd.DataFrame(rows, columns=list(columns))
    return frame.astype({c: _DTYPES[kind] for c, kind in zip(columns, kinds, strict=True)})
