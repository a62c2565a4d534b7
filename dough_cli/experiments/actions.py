"""Paper Fig. 4: the actions chosen over the course of a rollout, from earlier experiments' steps.csv.

Step k of a trial that took N steps sits at progress (k + 0.5) / N of that trial's own rollout (the
middle of its share of it), binned into `bins` equal bins; a trial stopped at the step cap spans the
bins as a reached one does. Every trial counts, reached and not reached binned apart, as
`trends.binned` bins the report's table. Each trial is first averaged within a bin, then the bin's
mean and standard deviation are taken over trials, so a long rollout does not outweigh a short one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config.experiments import ActionsExperiment
from ..errors import DataError
from ..runs import write_atomic
from .tables import read_steps, read_trials
from .trends import trial_bins

TREND_COLUMNS = (
    "series", "source", "condition", "dough", "reached", "bin", "progress_lo", "progress_hi", "n_trials",
    "ell_mean", "ell_std", "delta_mean", "delta_std",
)  # fmt: skip
GROUP = ["condition", "dough", "reached", "bin"]


def action_trends(steps: pd.DataFrame, trials: pd.DataFrame, bins: int = 10) -> pd.DataFrame:
    """Per (condition, dough, reached, progress bin): n_trials, mean and std (over trials, ddof 0) of
    ell and delta in metres. Every trial of `trials` (trials.csv rows, for `reached`) with steps in
    `steps` (steps.csv rows) counts."""
    per_trial = trial_bins(steps, trials.assign(reached=trials["reached"].astype(bool)), bins)
    if per_trial.empty:
        return pd.DataFrame(
            {"condition": pd.Series(dtype=str), "dough": pd.Series(dtype=str),
             "reached": pd.Series(dtype=bool), "bin": pd.Series(dtype=int), "n_trials": pd.Series(dtype=int),
             **{c: pd.Series(dtype=float) for c in ("ell_mean", "ell_std", "delta_mean", "delta_std")}}
        )  # fmt: skip
    return per_trial.groupby(GROUP, as_index=False, sort=True).agg(
        n_trials=("ell", "size"),
        ell_mean=("ell", "mean"),
        ell_std=("ell", lambda v: float(np.std(v))),
        delta_mean=("delta", "mean"),
        delta_std=("delta", lambda v: float(np.std(v))),
    )


@dataclass(frozen=True)
class ActionsResult:
    table: Path
    figure: Path
    trends: pd.DataFrame
    counts: dict[tuple[str, str, bool], int]  # (series label, dough, reached) -> trials of trials.csv


def run_actions(cfg: ActionsExperiment, results_root: Path | str = "results") -> ActionsResult:
    """Read each series' source experiment, write RESULTS/<name>/actions.csv and <name>.png. The
    figure's counts: (series label, dough, reached) -> trials of trials.csv."""
    from ..plots import save_figure
    from .figures import actions_figure, series_label

    results_root = Path(results_root)
    frames = []
    counts: dict[tuple[str, str, bool], int] = {}
    for i, s in enumerate(cfg.series):
        source = results_root / s.source
        try:
            steps, trials = read_steps(source), read_trials(source)
        except DataError as exc:
            raise DataError(f"{cfg.name}: series {i} reads {s.source}: {exc}") from None
        if s.condition not in set(trials["condition"]):
            raise DataError(
                f"{cfg.name}: series {i}: {source} has no condition {s.condition!r} (it has "
                f"{', '.join(dict.fromkeys(trials['condition']))})"
            )
        picked = [t[(t.condition == s.condition) & t.dough.isin(cfg.doughs)] for t in (steps, trials)]
        trend = action_trends(*picked, bins=cfg.bins)
        label = series_label(s)
        for dough in cfg.doughs:
            reached = picked[1].loc[picked[1].dough == dough, "reached"].astype(bool)
            for outcome in (True, False):
                counts[(label, dough, outcome)] = int((reached == outcome).sum())
        frames.append(trend.assign(series=label, source=s.source))
    trends = pd.concat(frames, ignore_index=True)
    trends = trends.astype({"reached": bool, "bin": int, "n_trials": int, "ell_mean": float, "ell_std": float,
                            "delta_mean": float, "delta_std": float})  # fmt: skip
    trends["progress_lo"] = 100.0 * trends["bin"] / cfg.bins
    trends["progress_hi"] = 100.0 * (trends["bin"] + 1) / cfg.bins
    trends = trends[list(TREND_COLUMNS)]
    directory = results_root / cfg.name
    directory.mkdir(parents=True, exist_ok=True)
    table = directory / "actions.csv"
    # Spelled true/false as trials.csv spells them, so both files read back with the same options.
    written = trends.assign(reached=trends["reached"].map({True: "true", False: "false"}))
    write_atomic(table, written.to_csv(index=False, lineterminator="\n"))
    figure = save_figure(actions_figure(cfg, trends, counts), directory / f"{cfg.name}.png")
    return ActionsResult(table, figure, trends, counts)
