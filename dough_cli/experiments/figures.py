"""The experiments' figures, drawn like the paper's (matplotlib, Agg backend only).

- compare experiments: bars of steps to the goal per goal or dough and method (paper Figs. 2 and
  3). A bar is the mean over trials with a failed trial counted as the step cap; the part of it
  that the failed trials make up is hatched, the 95 % CI is cut to [0, the cap], and k/n over each
  bar counts the trials that reached the goal. An experiment with more methods than a reader can
  tell apart in one legend is drawn as small multiples, one panel per dough and planner. An
  example state progression per method can go beside the bars;
- the actions experiment: mean ell and delta with a +-1 std band against progress (percent of each
  trial's steps), one column per dough, reached and not reached trials apart (paper Fig. 4).

`compare_figure` and `actions_figure` return the matplotlib Figure (tests check what is drawn);
`plots.save_figure` saves it as a PNG. Every figure keeps to at most 2:1, its legends inside the
canvas (constrained layout), at most MAX_SERIES series per axes and a trial count in every panel.
"""

from __future__ import annotations

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from ..config.experiments import MAX_SERIES, ActionSeries, ActionsExperiment, CompareExperiment  # noqa: E402
from ..units import METRES_PER, counted  # noqa: E402

INCH = METRES_PER["in"]
MAX_ASPECT = 2.0  # width : height of any figure
FAILED_HATCH = "////"
FAILED_LABEL = "hatched: failed trials' share (each counted as the cap)"
CI_LABEL = "95 % CI (Student t), cut to [0, cap]"
COUNT_LABEL = "k/n over a bar: trials reached / run"
STEPS_LABEL = "steps to the goal (count)"


def _colours(labels: list[str], given: dict[str, str]) -> dict[str, str]:
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {label: given.get(label, cycle[i % len(cycle)]) for i, label in enumerate(labels)}


def series_label(series: ActionSeries) -> str:
    return series.label or f"{series.source}/{series.condition}"


def figure_size(width: float, height: float) -> tuple[float, float]:
    """(width, height) in inches, the height raised where needed to keep to MAX_ASPECT."""
    return width, max(height, width / MAX_ASPECT)


def trial_count(n: pd.Series | np.ndarray, unit: str, what: str = "trials") -> str:
    """'n = 6 trials per bar', or 'n = 3 to 6 trials per bar' where the counts differ ('n = 1 trial
    per bar' where each is one)."""
    lo, hi = int(np.min(n)), int(np.max(n))
    if lo == hi:
        return f"n = {lo} {what.removesuffix('s') if lo == 1 else what} per {unit}"
    return f"n = {lo} to {hi} {what} per {unit}"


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


def failed_share(summary: pd.DataFrame) -> np.ndarray:
    """Steps (len(summary),) of each row's mean_steps that its failed trials make up: each failed
    trial enters the mean with the cap, so (n - reached) * max_steps / n, at most the mean."""
    n = summary["n"].to_numpy(float)
    failed = n - summary["reached"].to_numpy(float)
    share = failed * summary["max_steps"].to_numpy(float) / np.maximum(n, 1.0)
    return np.minimum(share, summary["mean_steps"].to_numpy(float))


def _planner_token(condition: str, planner: str) -> str | None:
    """The '-'-separated part of a condition label that names its planner (any case), if any."""
    parts = condition.split("-")
    return next((p for p in reversed(parts) if p.lower() == str(planner).lower()), None)


def bar_layout(summary: pd.DataFrame) -> pd.DataFrame:
    """`summary` with the columns panel, group (the x tick) and series (the colour) of each bar.

    Up to MAX_SERIES conditions: one panel, a group per (dough, goal), a series per condition.
    More: a panel per (dough, goal, planner) and, within it, the condition label less its planner
    split at its first '-' into group and series ("poly2-own-Powell": panel Powell, group poly2,
    series own), or one series where that still leaves too many."""
    conditions = list(dict.fromkeys(summary["condition"]))
    out = summary.copy()
    if len(conditions) <= MAX_SERIES:
        pairs = list(zip(out["dough"], out["goal_in"], strict=True))
        one_dough = len({d for d, _ in pairs}) == 1
        out["panel"] = ""
        out["group"] = [f"{g:g}" if one_dough else f"dough {d}\n({g:g} in)" for d, g in pairs]
        out["series"] = out["condition"]
        return out
    tokens = [_planner_token(c, p) for c, p in zip(out["condition"], out["planner"], strict=True)]
    planners = [t or str(p) for t, p in zip(tokens, out["planner"], strict=True)]
    rest = [
        "-".join(x for x in c.split("-") if x != t) or c
        for c, t in zip(out["condition"], tokens, strict=True)
    ]
    out["panel"] = [f"dough {d}, goal {g:g} in, {p}" for d, g, p in
                    zip(out["dough"], out["goal_in"], planners, strict=True)]  # fmt: skip
    out["group"] = [r.split("-", 1)[0] for r in rest]
    out["series"] = [r.split("-", 1)[1] if "-" in r else "" for r in rest]
    if out.groupby("panel")["series"].nunique().max() > MAX_SERIES:
        out["group"], out["series"] = rest, ""
    return out


def _bar_panel(ax, rows: pd.DataFrame, colours: dict[str, str], counts_font: float) -> None:
    """Grouped bars of `rows` (a bar_layout panel) on `ax`: each bar's reached share solid, its
    failed share hatched, the CI whisker cut to the cap and k/n over it."""
    groups = list(dict.fromkeys(rows["group"]))
    series = list(dict.fromkeys(rows["series"]))
    width = 0.8 / len(series)
    xs = np.array([groups.index(g) for g in rows["group"]], float)
    xs += (np.array([series.index(s) for s in rows["series"]]) - (len(series) - 1) / 2) * width
    means = rows["mean_steps"].to_numpy(float)
    failed = failed_share(rows)
    for s in series:
        pick = (rows["series"] == s).to_numpy()
        ax.bar(xs[pick], (means - failed)[pick], width * 0.95, color=colours[s], label=s or "mean",
               edgecolor="black", linewidth=0.5)  # fmt: skip
    faces = [to_rgba(colours[s], 0.35) for s in rows["series"]]
    ax.bar(xs, failed, width * 0.95, bottom=means - failed, color=faces, hatch=FAILED_HATCH,
           edgecolor="black", linewidth=0.5, label=FAILED_LABEL)  # fmt: skip
    below, above = ci_whiskers(rows)
    ax.errorbar(xs, means, yerr=np.stack([below, above]), fmt="none", ecolor="black", elinewidth=1,
                capsize=3, label=CI_LABEL)  # fmt: skip
    for x, top, r in zip(xs, means + above, rows.itertuples(), strict=True):
        ax.text(x, top, f"{int(r.reached)}/{int(r.n)}", ha="center", va="bottom", fontsize=counts_font)
    for cap in sorted(set(rows["max_steps"])):
        ax.axhline(cap, ls=":", lw=1, color="0.35", label=f"step cap: {counted(int(cap), 'step')}", zorder=0)
    ax.set_xticks(range(len(groups)), groups)
    ax.set_ylim(0, float(rows["max_steps"].max()) * 1.12)  # room for k/n over a bar at the cap
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)


def _legend_handles(colours: dict[str, str], caps: list[float]) -> tuple[list, list[str]]:
    handles = [Patch(facecolor=c, edgecolor="black", linewidth=0.5) for c in colours.values()]
    labels = [s or "steps of the trials that reached the goal" for s in colours]
    handles += [Patch(facecolor="0.85", edgecolor="black", hatch=FAILED_HATCH, linewidth=0.5),
                Line2D([], [], color="black", marker="_", ms=8, lw=1),
                *[Line2D([], [], color="0.35", ls=":", lw=1) for _ in caps],
                Line2D([], [], ls="none")]  # fmt: skip
    labels += [FAILED_LABEL, CI_LABEL, *[f"step cap: {counted(int(c), 'step')}" for c in caps], COUNT_LABEL]
    return handles, labels


def figure_legend(fig: Figure, handles: list, labels: list[str]) -> None:
    """One legend under the figure's panels, in as many columns as fit the canvas: a legend wider
    than the figure is cut off at both edges."""
    renderer = fig.canvas.get_renderer()
    width = fig.bbox.width * 0.98
    for ncol in range(len(labels), 0, -1):
        legend = fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)
        if ncol == 1 or legend.get_window_extent(renderer).width <= width:
            return
        legend.remove()


def _progression(ax, steps: pd.DataFrame, trials: pd.DataFrame, goal_in: float, colours) -> None:
    """l per step of trial 0 at `goal_in`, for each method (its first dough with that goal)."""
    at_goal = trials[(trials["goal_in"] == goal_in) & (trials["trial"] == 0)]
    for _, t in at_goal.drop_duplicates("condition").iterrows():
        rows = steps[(steps.condition == t.condition) & (steps.dough == t.dough) &
                     (steps.goal_in == goal_in) & (steps.trial == 0)].sort_values("step")  # fmt: skip
        lengths = [t.final_l] if rows.empty else [*rows["l"], rows["l_next"].iloc[-1]]
        end = "" if t.reached else " (not reached)"
        label = f"{t.condition}: {counted(t.steps, 'step')}{end}"
        ax.plot(np.arange(len(lengths)), np.array(lengths) / INCH, "o-", ms=2.5, lw=1.2,
                color=colours[t.condition], label=label)  # fmt: skip
    ax.axhline(goal_in, ls="--", color="black", lw=1, label=f"goal {goal_in:g} in")
    ax.set_xlabel("step (count)")
    # matplotlib's default ticks (AutoLocator's), whole steps only: a short trial is not ticked 0, 0.5, 1
    ax.xaxis.set_major_locator(MaxNLocator(nbins="auto", steps=[1, 2, 2.5, 5, 10], integer=True))
    ax.set_ylabel("dough length l (in)")
    ax.set_title(f"example: trial 0 of each method, goal {goal_in:g} in (n = 1 trial per line)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)


def compare_figure(
    cfg: CompareExperiment, summary: pd.DataFrame, trials: pd.DataFrame, steps: pd.DataFrame
) -> Figure:
    """The experiment's figure: bar panels (see `bar_layout`), first in fig.axes, then the
    progression panel if the config asks for it; one legend for the figure, under the panels."""
    layout = bar_layout(summary)
    series = list(dict.fromkeys(layout["series"]))
    colours = _colours(series, cfg.figure.colors)
    panels = list(dict.fromkeys(layout["panel"]))
    goal = cfg.figure.progression_goal_in
    per_panel = int(layout.groupby("panel").size().max())
    if panels == [""]:
        if goal is None:
            size = figure_size(min(max(6.4, 1.6 + 0.32 * per_panel), 10.0), 4.8)
            fig, ax = plt.subplots(figsize=size, dpi=120, layout="constrained")
        else:
            fig, (ax, ax2) = plt.subplots(1, 2, figsize=figure_size(11.0, 5.6), dpi=120,
                                          width_ratios=[1.5, 1], layout="constrained")  # fmt: skip
        cells = {"": ax}
    else:
        rows_of = list(dict.fromkeys(p.rsplit(", ", 1)[0] for p in panels))
        cols_of = list(dict.fromkeys(p.rsplit(", ", 1)[1] for p in panels))
        width = 0.8 + len(cols_of) * max(3.4, 0.6 + 0.3 * per_panel)
        fig, axes = plt.subplots(len(rows_of), len(cols_of), squeeze=False, sharey=True, dpi=120,
                                 figsize=figure_size(width, 1.8 + 2.9 * len(rows_of)),
                                 layout="constrained")  # fmt: skip
        cells = {f"{r}, {c}": axes[i, j] for i, r in enumerate(rows_of) for j, c in enumerate(cols_of)}
        for key, ax in cells.items():
            if key not in panels:
                ax.set_axis_off()
    one_dough = summary["dough"].nunique() == 1
    for key in panels:
        ax, rows = cells[key], layout[layout["panel"] == key]
        _bar_panel(ax, rows, colours, 7 if per_panel <= 12 else 6.5)
        head = f"{key}: " if key else ""
        ax.set_title(f"{head}{trial_count(rows['n'], 'bar')}", fontsize=9)
        ax.set_ylabel(STEPS_LABEL)
        if key:
            ax.set_xlabel("condition (label less the planner)")
            ax.tick_params(axis="x", labelsize=7)
        else:
            ax.set_xlabel("goal length (in)" if one_dough else "dough (goal length, in)")
    if goal is not None:  # at most MAX_SERIES conditions (CompareExperiment), so a series is a condition
        _progression(ax2, steps, trials, goal, colours)
    handles, labels = _legend_handles(colours, sorted(set(summary["max_steps"])))
    figure_legend(fig, handles, labels)
    title = cfg.figure.title or cfg.description or cfg.name
    fig.suptitle(textwrap.fill(title, width=int(fig.get_figwidth() * 12)), fontsize=10)
    return fig


# (reached, legend word, line style, marker, band alpha): the trials that never reached the goal are
# drawn as plainly as the rest, yet told apart at a glance and never hiding a reached line's band.
OUTCOMES = ((True, "reached", "-", "o", 0.2), (False, "not reached", "--", None, 0.08))


def actions_figure(
    cfg: ActionsExperiment, trends: pd.DataFrame, counts: dict[tuple[str, str, bool], int] | None = None
) -> Figure:
    """Rows ell and delta (mm), one column per dough; per series a line and a +-1 std band for the
    trials that reached the goal (solid) and for those that did not (dashed, same colour, fainter
    band; one bin of them, a hollow point). Each panel's legend gives the trials each line averages.
    counts: (series, dough, reached) -> trials run; None: the most trials in any bin of the line."""
    series = list(dict.fromkeys(map(series_label, cfg.series)))
    colours = _colours(series, {series_label(s): s.color for s in cfg.series if s.color})
    size = figure_size(0.6 + 4.4 * len(cfg.doughs), 8.0)
    fig, axes = plt.subplots(2, len(cfg.doughs), figsize=size, dpi=120, squeeze=False, sharex=True,
                             sharey="row", layout="constrained")  # fmt: skip
    for col, dough in enumerate(cfg.doughs):
        # The legend goes under the column's panels: inside one, two entries per series cover lines.
        handles, names, totals = [], [], []
        of_series = {label: trends[(trends.series == label) & (trends.dough == dough)] for label in series}
        for label, of in of_series.items():
            n = {}
            for reached, *_ in OUTCOMES:
                t = of[of.reached == reached]
                most = int(t["n_trials"].max()) if len(t) else 0
                n[reached] = most if counts is None else counts.get((label, dough, reached), 0)
            totals.append(sum(n.values()))
            # Every line, drawn or not: one missing for want of trials says so here.
            for reached, outcome, style, marker, _ in OUTCOMES:
                handles.append(Line2D([], [], color=colours[label], ls=style, marker=marker, ms=3))
                names.append(f"{label}: {outcome} (n = {n[reached]} of {totals[-1]})")
        for row, (name, what) in enumerate(
            (("ell", "gripper throw ell (mm)"), ("delta", "press depth delta (mm)"))
        ):
            ax = axes[row, col]
            for label, of in of_series.items():
                for reached, outcome, style, marker, band in OUTCOMES:
                    t = of[of.reached == reached].sort_values("bin")
                    if t.empty:
                        continue
                    centre = ((t["progress_lo"] + t["progress_hi"]) / 2).to_numpy(float)
                    mean = t[f"{name}_mean"].to_numpy(float) * 1e3
                    std = t[f"{name}_std"].to_numpy(float) * 1e3
                    lone = marker is None and len(t) == 1  # a dashed line through one point draws nothing
                    ax.plot(centre, mean, ls=style, marker="o" if lone else marker, ms=3,
                            mfc="none" if lone else None, color=colours[label],
                            label=f"{label}: {outcome}")  # fmt: skip
                    ax.fill_between(centre, mean - std, mean + std, color=colours[label], alpha=band, lw=0)
            ax.set_xlim(0, 100)
            ax.grid(alpha=0.3)
            ax.set_ylabel(what)
            if row == 0:
                ax.set_title(f"dough {dough} ({trial_count(np.array(totals), 'series')})", fontsize=10)
            else:
                ax.set_xlabel("progress (% of the trial's steps)")
                ax.legend(handles, names, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.15),
                          frameon=False)  # fmt: skip
    title = [cfg.title or cfg.description or cfg.name,
             "mean ± 1 std over all trials, reached (solid) and not reached (dashed) apart"]  # fmt: skip
    # wrapped to the canvas as compare_figure's: one dough's column is narrower than these lines
    fig.suptitle("\n".join(textwrap.fill(t, width=int(fig.get_figwidth() * 12)) for t in title), fontsize=10)
    return fig
