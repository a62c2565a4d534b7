"""Paper Fig. 4 judged: the actions of each rollout against the trends the paper's Sec. VI states
for them (configs/paper.yaml, `fig4_trends`), as the report's "Fig. 4: the actions" section.

Progress of step k of a trial that took N steps is (k + 0.5) / N, a share of that trial's own
rollout, so a trial stopped at the step cap spans 0..1 as a reached one does. Every trial counts,
reached or not; the binned table shows the two apart.

Where an action sits is read in the state's action box (`dough_cli.planning.base.action_box`):
ell from w to ell_max, delta from delta_min to h - tip_clearance (the bounds of configs/actions.yaml,
as the experiment ran them). Its share of the box is 0 at the lower end and 1 at the upper; "low"
is below the box's middle, "high" at or above it, "max" within delta_min (the action space's
shallowest press, its finest depth) of the upper end.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config.experiments import ActionsExperiment, load_experiment
from ..config.paper import ActionMode, Fig4Trends, HigherAction, Level, load_paper
from ..config.project import load_named
from ..config.rig import ActionBounds
from ..errors import DataError
from .store import STEPS_FILE, TRIALS_FILE
from .tables import TRIAL_ID, md_header, md_row, read_fingerprint, read_steps, read_trials

MIDDLE = 0.5  # low / high: below / at or above the middle of the state's action box
MOSTLY = 0.5  # a trial keeps to a mode (or a level) when more than this share of its actions do
ACTIONS = ("ell", "delta")
FIG4_CONFIG = "fig4_actions"  # configs/experiments/fig4_actions.yaml: the figure's bins
CONFIDENCE = 0.95  # of the bootstrap intervals, as the claims' (tables.percent_fewer_steps)
TAILS = (100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2)  # percentiles of the bootstrap


# ------------------------------------------------------------------------------------ per action
def box_shares(steps: pd.DataFrame, bounds: ActionBounds) -> pd.DataFrame:
    """Per step, where ell and delta sit in the state's action box: 0 at the lower bound, 1 at the
    upper (NaN where the box is empty), and whether each is within delta_min of its upper bound.
    `steps`: steps.csv rows (metres)."""
    lower = {"ell": steps["w"].to_numpy(float), "delta": np.full(len(steps), bounds.delta_min)}
    upper = {
        "ell": np.full(len(steps), bounds.ell_max),
        "delta": steps["h"].to_numpy(float) - bounds.tip_clearance,
    }
    out = {}
    for a in ACTIONS:
        width = upper[a] - lower[a]
        value = steps[a].to_numpy(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(width > 0, np.clip((value - lower[a]) / width, 0.0, 1.0), np.nan)
        out[f"{a}_share"] = share
        out[f"{a}_max"] = value >= upper[a] - bounds.delta_min
    return pd.DataFrame(out, index=steps.index)


def at_level(shares: pd.DataFrame, action: str, level: Level) -> np.ndarray:
    """Per step, whether `action` sits at `level` of its box (`box_shares` rows)."""
    if level == "max":
        return shares[f"{action}_max"].to_numpy(bool)
    share = shares[f"{action}_share"].to_numpy(float)
    return share >= MIDDLE if level == "high" else share < MIDDLE


def mode_name(mode: ActionMode) -> str:
    return " & ".join(f"{getattr(mode, a)} {a}" for a in ACTIONS)


# ------------------------------------------------------------------------------------ per trial
def _slope(progress: np.ndarray, value: np.ndarray) -> float:
    """Least-squares slope of value against progress (units of value per whole rollout); NaN for
    fewer than two steps."""
    if progress.size < 2:
        return float("nan")
    p = progress - progress.mean()
    return float(p @ (value - value.mean()) / (p @ p))


def per_trial(
    steps: pd.DataFrame, trials: pd.DataFrame, bounds: ActionBounds, modes: Sequence[ActionMode] = ()
) -> pd.DataFrame:
    """One row per trial of `trials` that has steps: reached, n_steps, the mean of ell and delta (m),
    their slope over the trial's progress (m per rollout), the share of its actions at each level of
    each action (`<action>_<level>`), in each quarter of the box (`box_<ell level>_<delta level>`,
    low or high) and in each of `modes` (`mode_<i>`)."""
    rows = steps.merge(trials[[*TRIAL_ID, "reached"]], on=TRIAL_ID, how="inner")
    if rows.empty:
        raise DataError("no steps of these trials: nothing to draw the actions of")
    rows = rows.sort_values([*TRIAL_ID, "step"], kind="stable").reset_index(drop=True)
    n = rows.groupby(TRIAL_ID)["step"].transform("size").to_numpy(float)
    rows["progress"] = (rows["step"].to_numpy(float) + 0.5) / n
    shares = box_shares(rows, bounds)
    flags = {f"{a}_{lv}": at_level(shares, a, lv) for a in ACTIONS for lv in ("low", "high", "max")}
    quarters = [(ell, delta) for ell in ("low", "high") for delta in ("low", "high")]
    flags |= {f"box_{e}_{d}": at_level(shares, "ell", e) & at_level(shares, "delta", d) for e, d in quarters}
    flags |= {f"mode_{i}": at_level(shares, "ell", m.ell) & at_level(shares, "delta", m.delta)
              for i, m in enumerate(modes)}  # fmt: skip
    rows = rows.assign(**{k: v.astype(float) for k, v in flags.items()})
    out = []
    for key, g in rows.groupby(TRIAL_ID, sort=True):
        p = g["progress"].to_numpy(float)
        rec = dict(zip(TRIAL_ID, key, strict=True))
        rec |= {"reached": bool(g["reached"].iloc[0]), "n_steps": len(g)}
        for a in ACTIONS:
            v = g[a].to_numpy(float)
            rec |= {f"{a}_mean": float(v.mean()), f"{a}_slope": _slope(p, v)}
        rec |= {k: float(g[k].mean()) for k in flags}
        out.append(rec)
    return pd.DataFrame(out)


def generator(seed: int, *key: str) -> np.random.Generator:
    """The Generator of one statistic: `seed` and the statistic's name, so a number drawn twice (in
    the table and in a verdict) is the same number, whatever else was drawn before it."""
    return np.random.default_rng([seed, *(zlib.crc32(k.encode()) for k in key)])


def bootstrap_mean(values: np.ndarray, rng: np.random.Generator, n_boot: int) -> tuple[float, float, float]:
    """Mean of `values` (NaN dropped) and its CONFIDENCE percentile bootstrap interval over them."""
    v = np.asarray(values, float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return (float("nan"),) * 3
    boot = v[rng.integers(0, v.size, size=(n_boot, v.size))].mean(axis=1)
    lo, hi = np.percentile(boot, TAILS)
    return float(v.mean()), float(lo), float(hi)


def trial_stat(
    rows: pd.DataFrame, column: str, seed: int, n_boot: int, dough: str, condition: str
) -> tuple[float, float, float]:
    """`bootstrap_mean` of `column` over the trials of (dough, condition) in `per_trial` rows, with
    that statistic's own Generator."""
    g = rows[(rows.dough == dough) & (rows.condition == condition)]
    return bootstrap_mean(g[column], generator(seed, dough, condition, column), n_boot)


def bootstrap_difference(
    x: np.ndarray, y: np.ndarray, rng: np.random.Generator, n_boot: int
) -> tuple[float, float, float]:
    """mean(x) - mean(y) and its CONFIDENCE percentile bootstrap interval, x and y resampled apart."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    bx = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    by = y[rng.integers(0, y.size, size=(n_boot, y.size))].mean(axis=1)
    lo, hi = np.percentile(bx - by, TAILS)
    return float(x.mean() - y.mean()), float(lo), float(hi)


# ------------------------------------------------------------------------------------ binned
def trial_bins(steps: pd.DataFrame, trials: pd.DataFrame, bins: int) -> pd.DataFrame:
    """Per trial of `trials` with steps and bin of progress (`bins` equal bins): its `reached` and
    its mean ell and delta within the bin (m); the report's table and Fig. 4 both bin these."""
    rows = steps.merge(trials[[*TRIAL_ID, "reached"]], on=TRIAL_ID, how="inner")
    n = rows.groupby(TRIAL_ID)["step"].transform("size").to_numpy(float)
    progress = (rows["step"].to_numpy(float) + 0.5) / n
    rows = rows.assign(bin=np.minimum((progress * bins).astype(int), bins - 1))
    return rows.groupby([*TRIAL_ID, "reached", "bin"], as_index=False)[list(ACTIONS)].mean()


def binned(steps: pd.DataFrame, trials: pd.DataFrame, bins: int) -> pd.DataFrame:
    """Per (dough, condition, reached, bin of progress): n_trials and the mean over those trials of
    each trial's mean ell and delta within the bin (m). Every trial counts, reached or not."""
    within = trial_bins(steps, trials, bins)
    return within.groupby(["dough", "condition", "reached", "bin"], as_index=False, sort=True).agg(
        n_trials=("ell", "size"), ell=("ell", "mean"), delta=("delta", "mean")
    )


# ------------------------------------------------------------------------------------ judged
@dataclass(frozen=True)
class Verdict:
    dough: str
    verdict: str  # "as the paper", "mixed", "opposite" or "not seen"
    because: str


NO_SLOPE = "n/a (fewer than 2 steps)"  # a slope over trials none of which took two steps


def _ci(mean: float, lo: float, hi: float, fmt: str = "+.1f") -> str:
    # NaN only where no trial has the statistic: a slope, of trials that each took a single step
    if np.isnan(mean):
        return NO_SLOPE
    return f"{mean * 1e3:{fmt}} [{lo * 1e3:{fmt}}, {hi * 1e3:{fmt}}]"


def judge_higher(dough: str, rule: HigherAction, trial_rows: pd.DataFrame, seed: int, n_boot: int) -> Verdict:
    """Whether `rule.condition` chose higher `rule.action` than `rule.than` on `dough` (its trials'
    mean action, bootstrap over trials), and whether `rule.than` mostly kept to `rule.than_level`."""
    of = trial_rows[trial_rows.dough == dough]
    x, y = (of[of.condition == c] for c in (rule.condition, rule.than))
    if x.empty or y.empty:
        return Verdict(dough, "not seen", f"no trials of {rule.condition} and {rule.than} on dough {dough}")
    a = rule.action
    diff, lo, hi = bootstrap_difference(
        x[f"{a}_mean"], y[f"{a}_mean"], generator(seed, dough, rule.condition, rule.than, a), n_boot
    )
    level = float(y[f"{a}_{rule.than_level}"].mean())
    held = level > MOSTLY
    slope = trial_stat(trial_rows, f"{a}_slope", seed, n_boot, dough, rule.condition)
    moves = (f"over its rollout its {a} moves by {_ci(*slope)} mm" if not np.isnan(slope[0])
             else f"how its {a} moves over its rollout cannot be judged (no trial took 2 steps)")  # fmt: skip
    if lo > 0:
        verdict = "as the paper" if held else "mixed"
    elif hi < 0:
        verdict = "opposite"
    else:
        verdict = "mixed" if held else "not seen"
    because = (
        f"{rule.condition}'s {a} is {diff * 1e3:+.1f} mm [{lo * 1e3:+.1f}, {hi * 1e3:+.1f}] from "
        f"{rule.than}'s ({x[f'{a}_mean'].mean() * 1e3:.1f} against {y[f'{a}_mean'].mean() * 1e3:.1f} mm, "
        f"mean over {len(x)} and {len(y)} trials), and {moves}; "
        f"{level:.0%} of {rule.than}'s actions have {rule.than_level} {a}"
    )
    return Verdict(dough, verdict, because)


def judge_modes(
    dough: str,
    condition: str,
    modes: Sequence[ActionMode],
    trial_rows: pd.DataFrame,
    among: Sequence[ActionMode] | None = None,
) -> Verdict:
    """Whether `condition`'s trials on `dough` each kept to one of `modes` (more than MOSTLY of its
    actions in it), with every mode kept to by some trial and most trials keeping to one. `among`:
    the modes `trial_rows` was made with (`per_trial`'s, whose `mode_<i>` columns are numbered in
    that list, which holds every dough's modes); `modes` where None."""
    of = trial_rows[(trial_rows.dough == dough) & (trial_rows.condition == condition)]
    if of.empty:
        return Verdict(dough, "not seen", f"no trials of {condition} on dough {dough}")
    among = list(modes if among is None else among)
    columns = [f"mode_{among.index(m)}" for m in modes]
    kept = [int((of[c] > MOSTLY).sum()) for c in columns]
    if all(kept) and sum(kept) > MOSTLY * len(of):
        verdict = "as the paper"
    elif sum(kept):
        verdict = "mixed"
    else:
        verdict = "not seen"
    each = "; ".join(
        f"{k} mostly {mode_name(m)} ({of[c].mean():.0%} of the actions)"
        for m, k, c in zip(modes, kept, columns, strict=True)
    )
    quarters = {k: float(of[k].mean()) for k in of.columns if k.startswith("box_")}
    most = max(quarters, key=quarters.get)
    _, ell, delta = most.split("_")
    return Verdict(
        dough,
        verdict,
        f"of {condition}'s {len(of)} trials, {each}; most of its actions have {ell} ell and {delta} delta "
        f"({quarters[most]:.0%})",
    )


# ------------------------------------------------------------------------------------ the section
def _modes_of(trends: Fig4Trends) -> list[ActionMode]:
    """Every mode the trends name, once, in the order they are first named."""
    return list(dict.fromkeys(m for t in trends.doughs.values() if t.modes for m in t.modes.of))


def fig4_lines(
    trends: Fig4Trends,
    trials: pd.DataFrame,
    steps: pd.DataFrame,
    bounds: ActionBounds,
    bins: int,
    *,
    n_boot: int = 2000,
    seed: int = 0,
) -> list[str]:
    """The "Fig. 4: the actions" section as Markdown lines: per dough and condition the trials' mean
    ell and delta and their slope over the rollout (mm, CONFIDENCE bootstrap interval over trials,
    `n_boot` draws from one numpy Generator per statistic, seeded `seed` and the statistic's name),
    the share of actions in each mode the paper names, the actions binned by progress (reached and
    not reached apart), and one verdict per dough's sentence. `bins`: bins of progress."""
    modes = _modes_of(trends)
    conditions = list(dict.fromkeys(
        c for t in trends.doughs.values() for c in (
            (t.higher.than, t.higher.condition) if t.higher else (t.modes.condition,))
    ))  # fmt: skip
    doughs = list(trends.doughs)
    picked = trials[trials.dough.isin(doughs) & trials.condition.isin(conditions)]
    rows = per_trial(steps, picked, bounds, modes)
    table = []
    for dough in doughs:
        for condition in conditions:
            g = rows[(rows.dough == dough) & (rows.condition == condition)]
            if g.empty:
                continue
            cells = [dough, condition, f"{len(g)} ({int(g.reached.sum())})"]
            for a in ACTIONS:
                cells += [_ci(*trial_stat(rows, f"{a}_mean", seed, n_boot, dough, condition), fmt=".1f"),
                          _ci(*trial_stat(rows, f"{a}_slope", seed, n_boot, dough, condition))]  # fmt: skip
            for i in range(len(modes)):
                share, lo, hi = trial_stat(rows, f"mode_{i}", seed, n_boot, dough, condition)
                kept = int((g[f"mode_{i}"] > MOSTLY).sum())
                cells.append(f"{share:.0%} [{lo:.0%}, {hi:.0%}]; {kept} trial{'' if kept == 1 else 's'}")
            table.append(md_row(*cells))
    verdicts = []
    for dough, t in trends.doughs.items():
        v = (judge_higher(dough, t.higher, rows, seed, n_boot) if t.higher
             else judge_modes(dough, t.modes.condition, t.modes.of, rows, modes))  # fmt: skip
        verdicts.append(f'- Dough {dough}: **{v.verdict}**: {v.because}. Paper: "{t.sentence}"')
    b = binned(steps, picked, bins)
    edges = [f"{100 * i / bins:g}-{100 * (i + 1) / bins:g} %" for i in range(bins)]
    binned_rows = []
    for dough in doughs:
        for condition in conditions:
            for reached in (True, False):
                g = b[(b.dough == dough) & (b.condition == condition) & (b.reached == reached)]
                if g.empty:
                    continue
                by_bin = {int(r.bin): r for r in g.itertuples()}
                n = int(
                    ((rows.dough == dough) & (rows.condition == condition) & (rows.reached == reached)).sum()
                )
                cells = [f"{r.ell * 1e3:.0f} / {r.delta * 1e3:.0f} ({r.n_trials})" if (r := by_bin.get(i))
                         else "" for i in range(bins)]  # fmt: skip
                outcome = "reached" if reached else "not reached"
                binned_rows.append(md_row(dough, condition, outcome, n, *cells))
    return [
        "## Fig. 4: the actions",
        "",
        f"The actions of {trends.experiment}'s rollouts, every trial, reached or not. Step k of a trial of "
        "N steps sits at progress (k + 0.5) / N of that trial. Mean: over the trials of each trial's mean "
        "action (mm); slope: least-squares change over the whole rollout (mm from its start to its end); "
        f"brackets: {100 * CONFIDENCE:g} % bootstrap interval over trials. An action's place in the state's "
        "action box: ell "
        f"from w to {bounds.ell_max * 1e3:g} mm, delta from {bounds.delta_min * 1e3:g} mm to h - "
        f"{bounds.tip_clearance * 1e3:g} mm; low and high are below and above the box's middle, max "
        f"within {bounds.delta_min * 1e3:g} mm of its upper end. Mode columns: the share of the actions "
        "in the mode the paper names, and how many trials keep to it (most of their actions in it).",
        "",
        *md_header(
            "dough",
            "condition",
            "trials (reached)",
            "ell (mm)",
            "ell slope (mm)",
            "delta (mm)",
            "delta slope (mm)",
            *(mode_name(m) for m in modes),
        ),  # fmt: skip
        *table,
        "",
        *verdicts,
        "",
        "Binned by progress: mean ell / delta (mm) over the trials in the bin (how many).",
        "",
        *md_header("dough", "condition", "outcome", "trials", *edges),
        *binned_rows,
        "",
    ]


def fig4_section(results: Path | str, configs: Path | str) -> list[str]:
    """`fig4_lines` for RESULTS/<the paper's Fig. 4 experiment>: its trials.csv, steps.csv and the
    action bounds it ran with (experiment.json; CONFIGS/actions.yaml where it holds none), binned
    as CONFIGS/experiments/fig4_actions.yaml bins the figure. Not run: a line saying so."""
    results, configs = Path(results), Path(configs)
    trends = load_paper(configs).fig4_trends
    directory = results / trends.experiment
    if not (directory / TRIALS_FILE).is_file() or not (directory / STEPS_FILE).is_file():
        return ["## Fig. 4: the actions", "", f"Not run ({directory} has no trials and steps).", ""]
    recorded = read_fingerprint(directory).get("bounds")
    if isinstance(recorded, Mapping):
        bounds = ActionBounds.model_validate(recorded)
    else:
        bounds = load_named(ActionBounds, "top", "actions", configs)
    figure = load_experiment(configs / "experiments" / f"{FIG4_CONFIG}.yaml", configs_dir=configs)
    if not isinstance(figure, ActionsExperiment):
        raise DataError(f"{configs}/experiments/{FIG4_CONFIG}.yaml is not an actions experiment")
    return fig4_lines(trends, read_trials(directory), read_steps(directory), bounds, figure.bins)
