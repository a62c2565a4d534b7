"""Steps to the goal as time to an event, with failures counted as what they are.

A trial ends in one of three ways, and each is a different kind of observation:

- it reaches the goal after `steps` steps: the event (code REACHED);
- it ends otherwise before the cap (overshot, left the workspace, no feasible action, unsafe, dough
  lost from view): a competing event (code OTHER). The dough is then past the goal or gone, so the
  trial can never reach it;
- it is cut at the step cap: censored (code CENSORED). It had not reached the goal by then, and
  might have later.

The estimators are discrete-time, on whole steps, so tied step counts need no jitter and every
number is exact and repeatable. tests/test_survival.py checks them against lifelines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist

import numpy as np
import pandas as pd

from ..errors import DataError
from .store import ENDING_COLUMNS, ENDINGS_FILE
from .tables import TRIAL_ID, text_dtypes

CENSORED, REACHED, OTHER = 0, 1, 2
ENDING_REACHED, ENDING_CAP = "reached", "step_cap"  # endings.csv's reasons for REACHED and CENSORED
Z95 = NormalDist().inv_cdf(0.975)


def trial_endings(directory: Path | str, trials: pd.DataFrame) -> pd.Series:
    """Why each trial of `trials` (read_trials) ended, aligned with its rows: endings.csv's reason
    where the folder has one; without it, "reached", "step_cap" (not reached, steps >= max_steps) or
    "ended early". DataError where endings.csv lacks a trial or disagrees with trials.csv on
    reaching the goal."""
    path = Path(directory) / ENDINGS_FILE
    reached = trials["reached"].astype(bool).to_numpy()
    if not path.is_file():
        early = np.where(
            trials["steps"].to_numpy() >= trials["max_steps"].to_numpy(), ENDING_CAP, "ended early"
        )
        return pd.Series(np.where(reached, ENDING_REACHED, early), index=trials.index, name="reason")
    endings = pd.read_csv(path, keep_default_na=False, dtype=text_dtypes(ENDING_COLUMNS))
    joined = trials[TRIAL_ID].merge(endings[[*TRIAL_ID, "reason"]], on=TRIAL_ID, how="left")
    if joined["reason"].isna().any() or len(joined) != len(trials):
        raise DataError(f"{path}: does not hold one ending for every trial of trials.csv")
    reason = pd.Series(joined["reason"].to_numpy(), index=trials.index, name="reason")
    if not np.array_equal(reason.eq(ENDING_REACHED).to_numpy(), reached):
        raise DataError(f"{path}: disagrees with trials.csv on which trials reached the goal")
    return reason


def event_codes(reasons: pd.Series | np.ndarray) -> np.ndarray:
    """REACHED, CENSORED (the step cap) or OTHER for each ending reason."""
    r = np.asarray(reasons, dtype=object)
    return np.where(r == ENDING_REACHED, REACHED, np.where(r == ENDING_CAP, CENSORED, OTHER)).astype(int)


@dataclass(frozen=True)
class Incidence:
    """The Aalen-Johansen cumulative incidence of reaching the goal, on the distinct step counts
    `steps` of the trials: `cif` (share, 0..1) and its delta-method `variance` (Greenwood-type, the
    formula of lifelines' AalenJohansenFitter), `known` the trials not censored before that step."""

    steps: np.ndarray
    cif: np.ndarray
    variance: np.ndarray
    known: np.ndarray
    n: int

    def at(self, k: float) -> tuple[float, float, float]:
        """(share reached by step k, 95 % interval low, high): the Wilson score interval on the
        effective number of trials F(1 - F) / Var(F), which is the number of trials where none
        was censored before k; where F is 0 or 1, on the trials not censored before k."""
        i = int(np.searchsorted(self.steps, k, side="right")) - 1
        if i < 0:
            return 0.0, *wilson(0.0, self.n)
        f, v = float(self.cif[i]), float(self.variance[i])
        n_eff = f * (1 - f) / v if 0 < f < 1 and v > 0 else float(self.known[i])
        return f, *wilson(f, n_eff)

    def median(self) -> int | None:
        """The first step by which half the trials reached the goal, where more than half did."""
        if not self.cif.size or self.cif[-1] <= 0.5:
            return None
        return int(self.steps[np.flatnonzero(self.cif >= 0.5)[0]])


def wilson(share: float, n: float, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a share (0..1) observed on `n` trials."""
    if not n > 0:
        return 0.0, 1.0
    centre = (share + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(share * (1 - share) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def cumulative_incidence(steps: np.ndarray, events: np.ndarray) -> Incidence:
    """Aalen-Johansen estimate for trials ending after `steps` (whole steps) with `events` (REACHED,
    OTHER, CENSORED). At a step shared by several trials their events count before their censoring,
    as in lifelines."""
    t, e = np.asarray(steps, dtype=float), np.asarray(events, dtype=int)
    times = np.unique(t)
    at_risk = np.array([(t >= s).sum() for s in times], dtype=float)
    d1 = np.array([((t == s) & (e == REACHED)).sum() for s in times], dtype=float)
    d = np.array([((t == s) & (e != CENSORED)).sum() for s in times], dtype=float)
    censored_before = np.array([((t < s) & (e == CENSORED)).sum() for s in times])
    survival = np.cumprod(1 - d / at_risk)
    lagged = np.concatenate([[1.0], survival[:-1]])
    cif = np.cumsum(lagged * d1 / at_risk)
    # Where every trial at risk ends (n = d) the first term's weight is infinite, but F stops
    # growing there, so (F_j - F_i) is 0 and the term is 0 (lifelines gives nan).
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(at_risk > d, d / (at_risk * (at_risk - d)), 0.0)
    b = lagged**2 * d1 * (at_risk - d1) / at_risk**3
    c = lagged * d1 / at_risk**2
    variance = np.array(
        [
            np.sum(a[: j + 1] * (cif[j] - cif[: j + 1]) ** 2)
            + np.sum(b[: j + 1])
            - 2 * np.sum(c[: j + 1] * (cif[j] - cif[: j + 1]))
            for j in range(times.size)
        ]
    )
    return Incidence(times, cif, np.maximum(variance, 0.0), t.size - censored_before, int(t.size))


def at_risk_to_cap(steps: np.ndarray, events: np.ndarray, caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(durations, reached) for a log-rank test of reaching the goal: a trial that ended otherwise
    is kept at risk to its cap, as one that can no longer reach the goal. With the cap the only
    censoring, that is Fine and Gray's risk set, so the test compares cumulative incidences, and an
    early overshoot does not leave the comparison as if it had never been run."""
    e = np.asarray(events, dtype=int)
    durations = np.where(e == OTHER, np.asarray(caps, dtype=float), np.asarray(steps, dtype=float))
    return durations, e == REACHED


def logrank_terms(
    steps_x: np.ndarray, reached_x: np.ndarray, steps_y: np.ndarray, reached_y: np.ndarray
) -> tuple[float, float]:
    """(observed - expected events of x, its hypergeometric variance) of one stratum's log-rank
    test of x against y; positive: x reaches the goal sooner or more often than y."""
    tx, ty = np.asarray(steps_x, dtype=float), np.asarray(steps_y, dtype=float)
    ex, ey = np.asarray(reached_x, dtype=bool), np.asarray(reached_y, dtype=bool)
    o_minus_e = variance = 0.0
    for s in np.unique(np.concatenate([tx[ex], ty[ey]])):
        n_x, n = float((tx >= s).sum()), float((tx >= s).sum() + (ty >= s).sum())
        d_x, d = float(((tx == s) & ex).sum()), float(((tx == s) & ex).sum() + ((ty == s) & ey).sum())
        o_minus_e += d_x - d * n_x / n
        if n > 1:
            variance += d * (n_x / n) * (1 - n_x / n) * (n - d) / (n - 1)
    return o_minus_e, variance


@dataclass(frozen=True)
class LogRank:
    """A log-rank test stratified by goal: observed - expected events of the first condition and
    the variances summed over strata; chi-square on one degree of freedom."""

    o_minus_e: float
    variance: float

    @property
    def statistic(self) -> float:
        return self.o_minus_e**2 / self.variance if self.variance > 0 else math.nan

    @property
    def p(self) -> float:
        """Two-sided p; nan where no stratum holds information (no trial reached the goal)."""
        return math.erfc(math.sqrt(self.statistic / 2)) if self.variance > 0 else math.nan


def stratified_logrank(strata: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]) -> LogRank:
    """The log-rank test of x against y over strata, each (steps_x, reached_x, steps_y, reached_y)."""
    terms = [logrank_terms(*s) for s in strata]
    return LogRank(sum(t[0] for t in terms), sum(t[1] for t in terms))
