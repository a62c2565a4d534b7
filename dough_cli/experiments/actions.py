"""Paper Fig. 4: the actions chosen over the course of a rollout, from earlier experiments' steps.csv.

Progress of step k of a trial that took N steps is 100 (k + 0.5) / N % (the middle of its share of
the rollout), binned into `bins` equal bins over 0-100 %. Each trial is first averaged within a bin,
then the bin's mean and standard deviation are taken over trials, so a long rollout does not
outweigh a short one.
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

TREND_COLUMNS = (
    "series", "source", "condition", "dough", "bin", "progress_lo", "progress_hi", "n_trials",
    "ell_mean", "ell_std", "delta_mean", "delta_std",
)  # fmt: skip
TRIAL_ID = ["condition", "dough", "goal_in", "trial"]


def action_trends(
    steps: pd.DataFrame, trials: pd.DataFrame, bins: int = 10, include_failed: bool = False
) -> pd.DataFrame:
    """Per (condition, dough) and progress bin: n_trials, mean and std (over trials, ddof 0) of ell
    and delta in metres. `steps`: steps.csv rows; `trials`: trials.csv rows (for `reached`)."""
    keep = trials if include_failed else trials[trials["reached"].astype(bool)]
    rows = steps.merge(keep[TRIAL_ID], on=TRIAL_ID, how="inner")
    if rows.empty:
        return pd.DataFrame(
            {"condition": pd.Series(dtype=str), "dough": pd.Series(dtype=str),
             "bin": pd.Series(dtype=int), "n_trials": pd.Series(dtype=int),
             **{c: pd.Series(dtype=float) for c in ("ell_mean", "ell_std", "delta_mean", "delta_std")}}
        )  # fmt: skip
    n = rows.groupby(TRIAL_ID)["step"].transform("size")
    progress = 100.0 * (rows["step"] + 0.5) / n
    rows = rows.assign(bin=np.minimum((progress / 100.0 * bins).astype(int), bins - 1))
    per_trial = rows.groupby([*TRIAL_ID, "bin"], as_index=False)[["ell", "delta"]].mean()
    out = per_trial.groupby(["condition", "dough", "bin"], as_index=False, sort=True).agg(
        n_trials=("ell", "size"),
        ell_mean=("ell", "mean"),
        ell_std=("ell", lambda v: float(np.std(v))),
        delta_mean=("delta", "mean"),
        delta_std=("delta", lambda v: float(np.std(v))),
    )
    return out


@dataclass(frozen=True)
class ActionsResult:
    table: Path
    figure: Path
    trends: pd.DataFrame


def run_actions(cfg: ActionsExperiment, results_root: Path | str = "results") -> ActionsResult:
    """Read each series' source experiment, write RESULTS/<name>/actions.csv and <name>.png."""
    from ..plots import save_figure
    from .figures import actions_figure, series_label

    results_root = Path(results_root)
    frames = []
    counts: dict[tuple[str, str], tuple[int, int]] = {}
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
        trend = action_trends(*picked, bins=cfg.bins, include_failed=cfg.include_failed)
        label = series_label(s)
        for dough in cfg.doughs:
            of_dough = picked[1][picked[1].dough == dough]
            used = len(of_dough) if cfg.include_failed else int(of_dough["reached"].astype(bool).sum())
            counts[(label, dough)] = (used, len(of_dough))
        trend.insert(0, "series", label)
        trend.insert(1, "source", s.source)
        frames.append(trend)
    trends = pd.concat(frames, ignore_index=True)
    trends = trends.astype({"bin": int, "n_trials": int, "ell_mean": float, "ell_std": float,
                            "delta_mean": float, "delta_std": float})  # fmt: skip
    trends["progress_lo"] = 100.0 * trends["bin"] / cfg.bins
    trends["progress_hi"] = 100.0 * (trends["bin"] + 1) / cfg.bins
    trends = trends[list(TREND_COLUMNS)]
    directory = results_root / cfg.name
    directory.mkdir(parents=True, exist_ok=True)
    table = directory / "actions.csv"
    write_atomic(table, trends.to_csv(index=False, lineterminator="\n"))
    figure = save_figure(actions_figure(cfg, trends, counts), directory / f"{cfg.name}.png")
    return ActionsResult(table, figure, trends)
