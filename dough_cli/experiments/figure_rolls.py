"""The learning curve as lines (RESULTS/learning_curve/steps_vs_rolls.png): steps to the goal against
the random rolls the model was trained on, one panel per dough and goal, a line per planner.

A point is the mean over trials with a failed trial counted as the step cap; its 95 % CI is cut to
[0, the cap] (`figures.ci_whiskers`), a point with failed trials is drawn hollow and k/n beside it
counts the trials that reached the goal.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from .figures import CI_LABEL, STEPS_LABEL, ci_whiskers, figure_legend, figure_size, trial_count  # noqa: E402

DODGE = 1.05  # x factor (log axis) between the planners' points at one N
ROLLS_LABEL = r"n\d+-.*[^-]"  # a learning curve's condition label, n<N>-<planner>, that rolls_table reads


def rolls_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The learning curve's summary rows with `rolls` (the N of a condition label n<N>-<planner>,
    ROLLS_LABEL) and `planner_label` (the label's last part), by dough, planner and rolls."""
    out = summary.assign(
        rolls=summary.condition.str.extract(r"^n(\d+)-")[0].astype(int),
        planner_label=summary.condition.str.rsplit("-", n=1).str[1],
    )
    return out.sort_values(["dough", "goal_in", "planner_label", "rolls"], kind="stable")


def rolls_figure(summary: pd.DataFrame) -> Figure:
    """Steps to the goal (count) against the random rolls the model was trained on (count, log
    scale): a panel per (dough, goal), a line per planner, whiskers and k/n as in the module's
    docstring; one legend under the panels."""
    table = rolls_table(summary)
    panels = list(dict.fromkeys(zip(table.dough, table.goal_in, strict=True)))
    planners = list(dict.fromkeys(table.planner_label))
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = {p: cycle[i % len(cycle)] for i, p in enumerate(planners)}
    fig, axes = plt.subplots(1, len(panels), squeeze=False, sharey=True, dpi=120, layout="constrained",
                             figsize=figure_size(0.8 + 4.2 * len(panels), 4.9))  # fmt: skip
    cap = float(table.max_steps.max())
    for ax, (dough, goal) in zip(axes[0], panels, strict=True):
        rows = table[(table.dough == dough) & (table.goal_in == goal)]
        for j, planner in enumerate(planners):
            g = rows[rows.planner_label == planner]
            if g.empty:
                continue
            below, above = ci_whiskers(g)
            colour = colours[planner]
            # The planners side by side around each N, so that neither's whiskers hide the other's.
            x = g.rolls.to_numpy(float) * DODGE ** (j - (len(planners) - 1) / 2)
            ax.errorbar(x, g.mean_steps, yerr=[below, above], color=colour, marker="none", capsize=3,
                        lw=1.3, label=planner)  # fmt: skip
            failed = (g.reached < g.n).to_numpy()
            ax.plot(x[~failed], g.mean_steps[~failed], "o", color=colour, ms=6)
            ax.plot(x[failed], g.mean_steps[failed], "o", mfc="white", mec=colour, mew=1.5, ms=6)
            for xi, r in zip(x, g.itertuples(), strict=True):  # the planners' notes on either side
                ax.annotate(f"{int(r.reached)}/{int(r.n)}", (xi, r.mean_steps), fontsize=7, color=colour,
                            textcoords="offset points", xytext=(-6 if j % 2 == 0 else 6, 3),
                            ha="right" if j % 2 == 0 else "left")  # fmt: skip
        ax.axhline(cap, ls=":", lw=1, color="0.35", zorder=0)
        ax.set_xscale("log")
        ax.set_xticks(sorted(set(rows.rolls)), [str(n) for n in sorted(set(rows.rolls))])
        ax.minorticks_off()
        ax.set_xlim(rows.rolls.min() / 1.3, rows.rolls.max() * 1.3)
        ax.set_ylim(0, cap * 1.12)
        ax.grid(alpha=0.3)
        ax.set_xlabel("random rolls the model was trained on (count)")
        ax.set_ylabel(STEPS_LABEL)
        ax.set_title(f"dough {dough}, goal {goal:g} in: {trial_count(rows.n, 'point')}", fontsize=9)
    handles = [Line2D([], [], color=colours[p], lw=1.3) for p in planners]
    handles += [Line2D([], [], ls="none", marker="o", color="0.3", ms=6),
                Line2D([], [], ls="none", marker="o", mfc="white", mec="0.3", mew=1.5, ms=6),
                Line2D([], [], color="black", marker="_", ms=8, lw=1),
                Line2D([], [], color="0.35", ls=":", lw=1)]  # fmt: skip
    labels = [*planners, "every trial reached the goal", "some trials failed (each counted as the cap)",
              CI_LABEL, f"step cap: {cap:g} steps; k/n: trials reached / run"]  # fmt: skip
    figure_legend(fig, handles, labels)
    fig.suptitle("Steps to the goal against the random rolls the model was trained on", fontsize=10)
    return fig
