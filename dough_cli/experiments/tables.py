"""Result tables: trials.csv read back, summary.csv, and the paper's "X % more efficient" numbers.

How a failed trial counts: a trial that did not reach the goal (it hit the step cap, overshot, ran
out of actions, or lost the dough) enters every mean of steps, confidence interval and percentage
with the condition's step cap, `max_steps`, whatever step it stopped at. An early failure (an
overshoot after 3 steps) must not look efficient; the cap is what "never got there" costs.
`success_rate` says how many trials that happened to, and `mean_steps_reached` averages the
reached trials alone.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import DataError
from ..runs import on_results, write_atomic
from ..units import short_repr
from . import FAILED_TRIALS_RULE
from .store import (
    BOOL_COLUMNS,
    ENDING_COLUMNS,
    INT_COLUMNS,
    META_FILE,
    NUMBER_COLUMNS,
    STEP_COLUMNS,
    STEPS_FILE,
    TRIAL_COLUMNS,
    TRIALS_FILE,
)

SUMMARY_FILE = "summary.csv"
README_FILE = "README.md"
CELL = ("condition", "dough", "goal_in")  # one bar: a method on a dough at a goal
TRIAL_ID = [*CELL, "trial"]  # one trial of a cell

CONFIDENCE_PERCENT = 95  # every interval of the tables and the report
CI = f"{CONFIDENCE_PERCENT} %"
_TAIL = (100 - CONFIDENCE_PERCENT) / 2  # percent in each tail

SUMMARY_COLUMNS = (
    "experiment", "condition", "dough", "model_init", "planner", "goal_in", "n", "reached",
    "success_rate", "max_steps", "mean_steps", "ci95_steps", "std_steps", "mean_steps_reached",
    "mean_final_distance", "mean_plan_time_s",
)  # fmt: skip


def t_half_width(values: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE_PERCENT / 100) -> float:
    """Half-width of the Student-t confidence interval of the mean; nan for fewer than 2 values."""
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return math.nan
    sem = float(np.std(x, ddof=1)) / math.sqrt(x.size)
    from scipy import stats  # slow to import; only the tables need it

    return float(stats.t.ppf(0.5 + confidence / 2, x.size - 1)) * sem


# Labels and names (condition, dough, model_init, ...): a label of digits ("50") or "true" stays the
# text the config gave it, where pandas would make it an int or a bool that no label matches.
TEXT_COLUMNS = frozenset(TRIAL_COLUMNS + STEP_COLUMNS + ENDING_COLUMNS) - (
    INT_COLUMNS | BOOL_COLUMNS | NUMBER_COLUMNS
)


def text_dtypes(columns: Sequence[str]) -> dict[str, type]:
    """`pd.read_csv`'s dtype for a results table with `columns`: its TEXT_COLUMNS as str, the rest
    parsed as pandas would."""
    return {c: str for c in columns if c in TEXT_COLUMNS}


def _read_csv(path: Path, columns: Sequence[str], what: str) -> pd.DataFrame:
    if not path.is_file():
        run = on_results(f"dough compare {path.parent.name}", path.parent.parent)  # RESULTS/<experiment>/
        raise DataError(f"{path}: no {what}; run the experiment first: {run}")
    df = pd.read_csv(
        path,
        true_values=["true"],
        false_values=["false"],
        keep_default_na=False,
        na_values=[""],
        dtype=text_dtypes(columns),
    )
    if tuple(df.columns) != tuple(columns):
        raise DataError(f"{path}: columns are not {','.join(columns)}")
    # A value that is not of its column's type (a hand edit): the line named, not a traceback later.
    for column in df.columns:
        if column in BOOL_COLUMNS:
            # One bad value leaves the column unparsed, its good values text: those are not the line.
            bad, kind = ~df[column].isin([True, False, "true", "false", "True", "False"]), "true or false"
        elif column in INT_COLUMNS | NUMBER_COLUMNS:
            bad = pd.to_numeric(df[column], errors="coerce").isna() & df[column].notna()
            kind = "an integer" if column in INT_COLUMNS else "a number"
        else:
            continue
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(
                f"{path} line {row + 2}: {column} is {short_repr(df[column].iloc[row])}, not {kind}; dough "
                f"compare did not write this line: remove it, or move {path.parent} aside to run it again"
            )
    return df


def read_fingerprint(directory: Path | str) -> dict:
    """The fingerprint (conditions, backend, bounds, caps, ...) the runner wrote to an experiment's
    experiment.json; DataError naming the file when it is missing or holds none."""
    path = Path(directory) / META_FILE
    try:
        fingerprint = json.loads(path.read_text())["fingerprint"]
    except FileNotFoundError:
        run = on_results(f"dough compare {path.parent.name}", path.parent.parent)  # RESULTS/<experiment>/
        raise DataError(f"{path}: missing; run the experiment first: {run}") from None
    except (json.JSONDecodeError, KeyError, TypeError):
        fingerprint = None
    if not isinstance(fingerprint, dict):
        raise DataError(f"{path}: has no fingerprint; is this a dough compare results folder?")
    return fingerprint


def add_counted_steps(trials: pd.DataFrame, caps: Mapping[str, int] | int) -> pd.DataFrame:
    """A copy with `max_steps` and `steps_counted` (= steps if reached, else max_steps). `caps` is one
    cap for every condition, or `<condition>/<dough>` -> cap."""
    out = trials.copy()
    if isinstance(caps, int):
        out["max_steps"] = caps
    else:
        keys = out["condition"].astype(str) + "/" + out["dough"].astype(str)
        missing = sorted(set(keys) - set(caps))
        if missing:
            raise DataError(f"no step cap for {', '.join(missing)}; pass caps for every condition/dough")
        out["max_steps"] = keys.map(caps).astype(int)
    reached = out["reached"].astype(bool)
    out["steps_counted"] = np.where(reached, out["steps"], out["max_steps"]).astype(int)
    return out


def read_trials(directory: Path | str) -> pd.DataFrame:
    """trials.csv with `max_steps` and `steps_counted` added (see the module docstring), the caps
    (`<condition>/<dough>` -> max_steps) from the experiment.json the runner wrote."""
    directory = Path(directory)
    df = _read_csv(directory / TRIALS_FILE, TRIAL_COLUMNS, "trials")
    fingerprint, path = read_fingerprint(directory), directory / META_FILE
    caps = fingerprint.get("caps")
    if not isinstance(caps, dict):
        raise DataError(f"{path}: has no fingerprint.caps; is this a dough compare results folder?")
    restore = f"put back the {META_FILE} that dough compare wrote with {directory / TRIALS_FILE}"
    other = sorted(set(df["experiment"]) - {fingerprint.get("experiment")})
    if other:
        raise DataError(
            f"{path}: is of experiment {short_repr(fingerprint.get('experiment'))}, but the trials beside "
            f"it are of {short_repr(other[0])}; {restore}"
        )
    missing = sorted(set(df["condition"] + "/" + df["dough"]) - set(caps))  # JSON: every key is text
    if missing:
        raise DataError(f"{path}: fingerprint.caps has no step cap for {', '.join(missing)}; {restore}")
    for k, v in caps.items():
        if isinstance(v, bool) or not isinstance(v, int):
            what = f"fingerprint.caps.{k} is {json.dumps(v)}, not a whole number of steps"
            raise DataError(f"{path}: {what}; {restore}")
    return add_counted_steps(df, caps)


def read_steps(directory: Path | str) -> pd.DataFrame:
    return _read_csv(Path(directory) / STEPS_FILE, STEP_COLUMNS, "steps")


def _joined(values: pd.Series) -> str:
    return "|".join(dict.fromkeys(str(v) for v in values))


def summarise(trials: pd.DataFrame) -> pd.DataFrame:
    """One row per (condition, dough, goal_in), in order of first appearance: SUMMARY_COLUMNS.
    `trials` needs `steps_counted` and `max_steps` (read_trials or add_counted_steps)."""
    if "steps_counted" not in trials:
        raise ValueError("trials lack steps_counted: read them with read_trials or add_counted_steps")
    rows = []
    for (condition, dough, goal), cell in trials.groupby(list(CELL), sort=False):
        counted = cell["steps_counted"].to_numpy(float)
        reached = cell["reached"].astype(bool).to_numpy()
        rows.append(
            {
                "experiment": _joined(cell["experiment"]),
                "condition": condition,
                "dough": dough,
                "model_init": _joined(cell["model_init"]),
                "planner": _joined(cell["planner"]),
                "goal_in": goal,
                "n": int(len(cell)),
                "reached": int(reached.sum()),
                "success_rate": float(reached.mean()),
                "max_steps": int(cell["max_steps"].max()),
                "mean_steps": float(counted.mean()),
                "ci95_steps": t_half_width(counted),
                "std_steps": float(np.std(counted, ddof=1)) if len(counted) > 1 else math.nan,
                "mean_steps_reached": float(cell.loc[reached, "steps"].mean()) if reached.any() else math.nan,
                "mean_final_distance": float(cell["final_distance"].mean()),
                "mean_plan_time_s": float(cell["plan_time_mean_s"].mean()),
            }
        )
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


@dataclass(frozen=True)
class PercentComparison:
    """ "`better` took `percent` % fewer steps than `baseline`": the mean over the paired groups of
    (steps_baseline - steps_better) / steps_baseline, in %.

    ci_low, ci_high: 95 % percentile bootstrap interval (trials resampled within each cell; nan
    where every pair has one trial a side, which resampling cannot spread: `has_interval`);
    t_half_width: Student-t half-width over the groups' percentages (nan with one group), the
    spread of the effect across goals or doughs; per_group: one row per pair."""

    better: str
    baseline: str
    percent: float
    ci_low: float
    ci_high: float
    t_half_width: float
    n_groups: int
    per_group: pd.DataFrame

    @property
    def has_interval(self) -> bool:
        return not math.isnan(self.ci_low)


def _percent_fewer(x_mean, y_mean):
    """100 (mean_Y - mean_X) / mean_Y: how many % fewer steps X took (floats or arrays)."""
    return 100.0 * (y_mean - x_mean) / y_mean


def _bootstrap(cells: list[tuple[np.ndarray, np.ndarray]], n_boot: int, rng: np.random.Generator):
    """Shape (n_boot,): the mean over cells of 100 (mean y* - mean x*) / mean y*, each x*, y* resampled
    with replacement as rng.choice(x, x.size) would, in the order (replicate, cell, x then y).

    Where every cell holds the same number of trials (the paper's designs), all draws come from one
    rng.integers call: with one bound, one call of many draws yields the same numbers as many calls
    of few, and numpy's sums over the last axis are the sums of 1-D arrays, so the result is the
    loop's, bit for bit (tests/test_experiments.py), 100x faster."""
    sizes = {a.size for pair in cells for a in pair}
    if len(sizes) == 1:
        n = sizes.pop()
        draws = rng.integers(0, n, size=(n_boot, len(cells), 2, n))
        cell = np.arange(len(cells))[None, :, None]
        x_mean = np.add.reduce(np.stack([x for x, _ in cells])[cell, draws[:, :, 0]], axis=-1) / n
        y_mean = np.add.reduce(np.stack([y for _, y in cells])[cell, draws[:, :, 1]], axis=-1) / n
        return np.mean(_percent_fewer(x_mean, y_mean), axis=1)
    boot = np.empty(n_boot)
    for b in range(n_boot):
        shares = []
        for x, y in cells:
            x_star, y_star = x[rng.integers(0, x.size, x.size)], y[rng.integers(0, y.size, y.size)]
            shares.append(_percent_fewer(x_star.mean(), y_star.mean()))
        boot[b] = np.mean(shares)
    return boot


def percent_fewer_steps(
    trials: pd.DataFrame,
    better: str,
    baseline: str,
    by: Sequence[str] = ("dough", "goal_in"),
    *,
    n_boot: int = 2000,
    seed: int = 0,
) -> PercentComparison:
    """The paper's "X is p % more efficient than Y" (Sec. VI): conditions `better` and `baseline`
    are paired on the columns `by` (e.g. each goal of fig2, each dough of fig3), each pair gives
    100 (mean_Y - mean_X) / mean_Y on counted steps (a failure counts as the cap), and p is the
    mean over pairs. Needs `steps_counted` (read_trials)."""
    if "steps_counted" not in trials:
        raise ValueError("trials lack steps_counted: read them with read_trials or add_counted_steps")
    by = list(by)
    for label in (better, baseline):
        if label not in set(trials["condition"]):
            raise DataError(
                f"no condition {label!r}; there are {', '.join(dict.fromkeys(trials['condition']))}"
            )
    x_cells, y_cells = (
        {k: g["steps_counted"].to_numpy(float) for k, g in trials[trials.condition == label].groupby(by)}
        for label in (better, baseline)
    )
    keys = [k for k in x_cells if k in y_cells]
    if not keys:
        raise DataError(f"{better} and {baseline} share no {'/'.join(by)}: nothing to pair")
    per_group = pd.DataFrame(
        [
            {
                **dict(zip(by, k, strict=True)),  # grouped by a list, k is a tuple (pandas >= 2)
                "steps_better": x_cells[k].mean(),
                "steps_baseline": y_cells[k].mean(),
                "percent": _percent_fewer(x_cells[k].mean(), y_cells[k].mean()),
            }
            for k in keys
        ]
    )
    cells = [(x_cells[k], y_cells[k]) for k in keys]
    if all(x.size == 1 and y.size == 1 for x, y in cells):
        lo = hi = math.nan  # one trial a side in every pair: resampling it draws it every time
    else:
        lo, hi = np.percentile(_bootstrap(cells, n_boot, np.random.default_rng(seed)), [_TAIL, 100 - _TAIL])
    values = per_group["percent"].to_numpy(float)
    mean, n_groups = float(values.mean()), len(keys)
    return PercentComparison(
        better, baseline, mean, float(lo), float(hi), t_half_width(values), n_groups, per_group
    )


@dataclass(frozen=True)
class Claim:
    """A claim of the paper: two conditions of one experiment compared, as the paper states it
    (`paper`; `paper_percent`, None for none); `every_goal`: the paper says `better` took fewer
    steps on every goal."""

    text: str
    paper: str
    experiment: str
    better: str
    baseline: str
    paper_percent: float | None
    by: tuple[str, ...] = ("dough", "goal_in")  # the cells paired: each goal of each dough
    every_goal: bool = False

    @property
    def sign(self) -> int:
        """The sign the paper gives `better`'s advantage."""
        return 1 if self.paper_percent is None or self.paper_percent > 0 else -1

    def compare(self, trials: pd.DataFrame) -> PercentComparison:
        """How many % fewer steps `better` took than `baseline` in `trials` (`percent_fewer_steps`)."""
        return percent_fewer_steps(trials, self.better, self.baseline, by=self.by)

    def per_dough(self, trials: pd.DataFrame) -> dict[str, PercentComparison]:
        """`compare` on each dough of `trials` that holds both conditions, in order of appearance."""
        return {
            dough: self.compare(of)
            for dough, of in trials.groupby("dough", sort=False)
            if {self.better, self.baseline} <= set(of.condition)
        }


def readme_text(name: str, description: str) -> str:
    return f"""# {name}

{description}

Written by `dough compare`; rerunning it skips the trials already here.

- `trials.csv`: one row per trial. `goal_in` in inches; `final_l`, `final_w`, `final_h`,
  `final_distance` in metres (distance = Euclidean norm of (l, w, h) - goal); `plan_time_mean_s` in
  seconds (wall clock, the only column that differs between two runs of the same config); `seed`
  reproduces the trial alone (`dough roll --seed`, with the same dough, model and roll settings).
- `steps.csv`: every executed step of those trials, SI units (m, s); `alpha` is the roll direction.
- `endings.csv`: why each trial ended (reached, overshot, no_action, left_workspace, unsafe,
  lost_from_view, step_cap) and how often its model was refitted.
- `summary.csv`: one row per condition, dough and goal: n, reached, success_rate, mean_steps with the
  half-width of its 95 % Student-t confidence interval (ci95_steps), mean_steps_reached,
  mean_final_distance (m), mean_plan_time_s.
- `experiment.json`: the settings the trials were run with (a rerun must match them) and the
  provenance of every run.

How a failed trial counts: {FAILED_TRIALS_RULE}
"""


def write_summary(directory: Path | str, name: str, description: str = "") -> tuple[Path, pd.DataFrame]:
    """Write summary.csv and README.md into `directory` from its trials.csv; return the summary."""
    directory = Path(directory)
    summary = summarise(read_trials(directory))
    path = directory / SUMMARY_FILE
    write_atomic(path, summary.to_csv(index=False, lineterminator="\n"))
    write_atomic(directory / README_FILE, readme_text(name, description))
    return path, summary


def md_row(*cells: object) -> str:
    """One line of a Markdown table (an empty cell is two spaces wide)."""
    return "| " + " | ".join(map(str, cells)) + " |"


def md_header(*cells: object) -> list[str]:
    """A Markdown table's header line and the rule under it."""
    return [md_row(*cells), "|" + "---|" * len(cells)]
