"""The experiments' figures, drawn like the paper's (matplotlib, Agg backend only).

- compare experiments: grouped bars of steps to the goal (mean, 95 % CI cut to [0, the step cap])
  per goal or dough and method, with n reached / n over any bar that had failures, and optionally
  an example state progression per method (paper Figs. 2 and 3);
- the actions experiment: mean ell and delta with a +-1 std band against percent of steps to the
  goal, one column per dough (paper Fig. 4).

`compare_figure` and `actions_figure` return the matplotlib Figure (tests check what is drawn);
`plots.save_figure` saves it as a PNG.
"""

from __future__ import annotations

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from ..config.experiments import ActionSeries, ActionsExperiment, CompareExperiment  # noqa: E402
from ..units import METRES_PER  # noqa: E402

INCH = METRES_PER["in"]


def _colours(labels: list[str], given: dict[str, str]) -> dict[str, str]:
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {label: given.get(label, cycle[i % len(cycle)]) for i, label in enumerate(labels)}


def series_label(series: ActionSeries) -> str:
    return series.label or f"{series.source}/{series.condition}"


def _group_label(dough: str, goal: float, one_dough: bool, one_goal_per_dough: bool) -> str:
    if one_dough:
        return f"{goal:g} in"
    if one_goal_per_dough:
        return f"dough {dough}\n({goal:g} in)"
    return f"{dough}, {goal:g} in"


def ci_whiskers(summary: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(below, above), each (len(summary),): how far the 95 % whisker of each summary row reaches
    below and above its mean_steps. The Student-t interval mean +- ci95_steps is cut to what a trial
    can take, [0, max_steps] (a failed trial counts as the cap): with 2 trials t = 12.7 would
    otherwise draw whiskers to 600 steps against a 100-step cap. No interval (nan, one trial): 0."""
    mean = summary["mean_steps"].to_numpy(float)
    half = np.nan_to_num(summary["ci95_steps"].to_numpy(float))
    cap = summary["max_steps"].to_numpy(float)
    low = np.clip(mean - half, 0.0, cap)
    high = np.clip(mean + half, 0.0, cap)
    return np.maximum(mean - low, 0.0), np.maximum(high - mean, 0.0)


def _bars(ax, summary: pd.DataFrame, colours: dict[str, str]) -> None:
    groups = list(dict.fromkeys(zip(summary["dough"], summary["goal_in"], strict=True)))
    labels = list(dict.fromkeys(summary["condition"]))
    doughs = {d for d, _ in groups}
    one_goal_per_dough = len(groups) == len(doughs)
    width = 0.8 / len(labels)
    x = np.arange(len(groups))
    top = 0.0
    for j, label in enumerate(labels):
        rows = summary[summary["condition"] == label].set_index(["dough", "goal_in"])
        present = [g for g in groups if g in rows.index]
        xs = np.array([x[groups.index(g)] for g in present]) + (j - (len(labels) - 1) / 2) * width
        picked = rows.loc[present]
        means = picked["mean_steps"].to_numpy(float)
        below, above = ci_whiskers(picked)
        ax.bar(xs, means, width * 0.95, yerr=np.stack([below, above]), capsize=3, color=colours[label],
               label=label, edgecolor="black", linewidth=0.5, error_kw={"elinewidth": 1})  # fmt: skip
        for xi, g, m, c in zip(xs, present, means, above, strict=True):
            n, reached = int(rows.loc[g, "n"]), int(rows.loc[g, "reached"])
            top = max(top, m + c)
            if reached < n:
                ax.text(xi, m + c, f"{reached}/{n}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [_group_label(d, g, len(doughs) == 1, one_goal_per_dough) for d, g in groups])
    ax.set_xlabel("goal length" if len(doughs) == 1 else "dough (goal length)")
    ax.set_ylabel("steps to reach the goal")
    # Headroom above the tallest bar for the n/N notes and the legend row.
    ax.set_ylim(0, top * 1.25 if top > 0 else 1)
    n_trials = summary["n"].max()
    caps = sorted(set(summary["max_steps"]))
    ax.set_title(
        f"mean of {n_trials} trials per bar, 95 % CI (Student t, cut to [0, cap])\n"
        f"a failed trial counts as the cap ({', '.join(map(str, caps))} steps); n/N = reached",
        fontsize=8,
    )
    ax.legend(fontsize=8, frameon=False, ncol=len(labels), loc="upper center")
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)


def _progression(ax, steps: pd.DataFrame, trials: pd.DataFrame, goal_in: float, colours) -> None:
    """l per step of trial 0 at `goal_in`, for each method (its first dough with that goal)."""
    at_goal = trials[(trials["goal_in"] == goal_in) & (trials["trial"] == 0)]
    for _, t in at_goal.drop_duplicates("condition").iterrows():
        rows = steps[(steps.condition == t.condition) & (steps.dough == t.dough) &
                     (steps.goal_in == goal_in) & (steps.trial == 0)].sort_values("step")  # fmt: skip
        lengths = [t.final_l] if rows.empty else [*rows["l"], rows["l_next"].iloc[-1]]
        end = "" if t.reached else " (not reached)"
        ax.plot(np.arange(len(lengths)), np.array(lengths) / INCH, "o-", ms=3, lw=1.2,
                color=colours[t.condition], label=f"{t.condition}: {t.steps} steps{end}")  # fmt: skip
    ax.axhline(goal_in, ls="--", color="black", lw=1, label=f"goal {goal_in:g} in")
    ax.set_xlabel("step")
    ax.set_ylabel("dough length l (in)")
    ax.set_title(f"example: trial 0 of each method, goal {goal_in:g} in", fontsize=8)
    ax.legend(fontsize=7, frameon=False)
    ax.grid(alpha=0.3)


def compare_figure(
    cfg: CompareExperiment, summary: pd.DataFrame, trials: pd.DataFrame, steps: pd.DataFrame
) -> Figure:
    """The experiment's figure: bars (and the progression panel if the config asks for it), the bars
    on the first axes."""
    labels = list(dict.fromkeys(summary["condition"]))
    colours = _colours(labels, cfg.figure.colors)
    goal = cfg.figure.progression_goal_in
    groups = len(set(zip(summary["dough"], summary["goal_in"], strict=True)))
    if goal is None:
        fig, ax = plt.subplots(figsize=(max(5.5, 1.0 + 0.45 * groups * len(labels)), 4.4), dpi=120)
    else:
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.4), dpi=120, width_ratios=[1.5, 1])
        _progression(ax2, steps, trials, goal, colours)
    _bars(ax, summary, colours)
    title = cfg.figure.title or cfg.description or cfg.name
    fig.suptitle(textwrap.fill(title, width=int(fig.get_figwidth() * 11)), fontsize=10)
    fig.tight_layout()
    return fig


def actions_figure(
    cfg: ActionsExperiment, trends: pd.DataFrame, counts: dict[tuple[str, str], tuple[int, int]] | None = None
) -> Figure:
    """Rows ell and delta (mm), one column per dough, a line and a +-1 std band per series.
    counts: (series, dough) -> (trials drawn, trials run), noted in each column's legend."""
    series = list(dict.fromkeys(map(series_label, cfg.series)))
    colours = _colours(series, {series_label(s): s.color for s in cfg.series if s.color})
    fig, axes = plt.subplots(2, len(cfg.doughs), figsize=(4.6 * len(cfg.doughs), 6.6), dpi=120, squeeze=False,
                             sharex=True, sharey="row")  # fmt: skip
    for col, dough in enumerate(cfg.doughs):
        for row, (name, what) in enumerate(
            (("ell", "gripper throw ell (mm)"), ("delta", "depth delta (mm)"))
        ):
            ax = axes[row, col]
            for label in series:
                t = trends[(trends.series == label) & (trends.dough == dough)].sort_values("bin")
                if t.empty:
                    continue
                centre = ((t["progress_lo"] + t["progress_hi"]) / 2).to_numpy(float)
                mean = t[f"{name}_mean"].to_numpy(float) * 1e3
                std = t[f"{name}_std"].to_numpy(float) * 1e3
                ax.plot(centre, mean, "o-", ms=3, color=colours[label], label=label)
                ax.fill_between(centre, mean - std, mean + std, color=colours[label], alpha=0.2, lw=0)
            ax.set_xlim(0, 100)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(what)
            if row == 0:
                ax.set_title(f"dough {dough}", fontsize=10)
            else:
                ax.set_xlabel("% of steps to goal")
        # One legend per dough, under its column: how many trials each line averages differs by dough.
        handles = [Line2D([], [], color=colours[label], marker="o", ms=3) for label in series]
        names = [
            label + (f" ({counts[(label, dough)][0]} of {counts[(label, dough)][1]} trials)"
                     if counts and (label, dough) in counts else "")
            for label in series
        ]  # fmt: skip
        axes[-1, col].legend(handles, names, loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=8,
                             frameon=False)  # fmt: skip
    which = "all trials" if cfg.include_failed else "trials that reached the goal"
    fig.suptitle((cfg.title or cfg.description or cfg.name) + f"\nmean ± 1 std over {which}", fontsize=10)
    fig.tight_layout()
    return fig
