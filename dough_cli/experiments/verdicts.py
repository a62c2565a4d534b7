"""The report's section on steps to the goal as time to an event, and one verdict per claim and
dough (`survival_section`).

For each claim of the paper: its number; ours as the paper counts (a failure counts as the step
cap); the mean and SD of that percentage over the claim's goals (the paper's +/- does not say which
spread it is); its spread over the data sets of RESULTS/spread (claims that use a learned model);
the Aalen-Johansen share of trials reaching the goal by the cap; and a log-rank test stratified by
goal (survival.py). Then a verdict, from those numbers alone:

- "as the paper": the pooled bootstrap 95 % interval lies on the paper's side of 0 and every dough
  pooled keeps the paper's sign on at least `share` of the data sets run (configs/paper.yaml,
  report.as_the_paper_share);
- "opposite": the interval lies on the other side and every dough keeps the opposite sign as often;
- "mixed" otherwise, naming what falls short.

A claim that uses no model (no condition has a model_init) does not depend on the data set, so it
is judged on its one measurement, not on a count over data sets that can only repeat it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .spread import OVERALL, PERCENT, POWELL_VS_CEM, claim_value, read_spread, uses_model
from .survival import (
    OTHER,
    at_risk_to_cap,
    cumulative_incidence,
    event_codes,
    stratified_logrank,
    trial_endings,
)
from .tables import Claim, PercentComparison, md_header, md_row

STEP_FRACTIONS = (0.25, 0.5, 1.0)  # of the cap: the steps the cumulative incidence is read at


def comparisons(claims: Sequence[Claim]) -> list[Claim]:
    """The report's claims, and Powell against CEM, which the paper states for every goal of fig2
    (the spread table's POWELL_VS_CEM)."""
    out = list(claims)
    fig2 = next((c for c in out if {c.better, c.baseline} == {"Powell", "heuristic"}), None)
    if fig2 is not None:
        out.append(Claim(POWELL_VS_CEM, "every goal", fig2.experiment, "Powell", "CEM", None, fig2.by, True))
    return out


NO_INTERVAL = "one trial a side gives no interval"


def pct(c: PercentComparison) -> str:
    if not c.has_interval:
        return f"{c.percent:+.1f} % [no interval: one trial a side]"
    return f"{c.percent:+.1f} % [{c.ci_low:+.1f}, {c.ci_high:+.1f}]"


def _share(f: float, lo: float, hi: float) -> str:
    return f"{100 * f:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def _incidence(trials: pd.DataFrame):
    return cumulative_incidence(trials["steps"].to_numpy(), trials["event"].to_numpy())


def _wins(trials: pd.DataFrame, c: Claim) -> tuple[int, int]:
    """On how many of the goals `better` took fewer counted steps on average, of how many."""
    means = trials.groupby([*c.by, "condition"])["steps_counted"].mean().unstack("condition")
    means = means[[c.better, c.baseline]].dropna()
    return int((means[c.better] < means[c.baseline]).sum()), len(means)


@dataclass(frozen=True)
class Judged:
    """One claim on one dough (or OVERALL): its comparison, values over data sets, verdict."""

    dough: str
    cmp: PercentComparison
    values: list[float]  # seed 0 first, then RESULTS/spread's seeds; every_goal: goals won
    goals: int  # every_goal: how many goals there are
    uses_model: bool
    share: float  # the verdict's threshold

    def kept(self, c: Claim) -> int:
        """On how many data sets the claim holds as the paper has it (every_goal: on every goal)."""
        return sum(v == self.goals if c.every_goal else v * c.sign > 0 for v in self.values)

    def opposed(self, c: Claim) -> int:
        """On how many data sets the opposite holds (every_goal: `baseline` fewer steps on every goal)."""
        return sum(v == 0 if c.every_goal else v * c.sign < 0 for v in self.values)

    def clear(self, c: Claim) -> int:
        """+1: the interval lies on the paper's side of 0, -1: on the other, 0: it holds 0."""
        lo, hi = self.cmp.ci_low * c.sign, self.cmp.ci_high * c.sign
        return 1 if lo > 0 else -1 if hi < 0 else 0

    def sign_count(self, c: Claim) -> str:
        if not self.uses_model:
            return "one measurement (no model)"
        return f"{self.kept(c)} of {len(self.values)} data sets"

    def verdict(self, c: Claim) -> str:
        side, n = self.clear(c), len(self.values)
        if side > 0 and self.kept(c) >= self.share * n:
            return "as the paper"
        if side < 0 and self.opposed(c) >= self.share * n:
            return "opposite"
        return "mixed"


def _unpaired(c: Claim, trials: pd.DataFrame) -> dict[str, str]:
    """Dough -> the condition of the claim it lacks, for each dough of `trials` that holds only one of
    the two (a run cut short): there is nothing to compare on it."""
    pair = trials[trials.condition.isin([c.better, c.baseline])]
    out = {}
    for dough, g in pair.groupby("dough", sort=False):
        lacking = [x for x in (c.better, c.baseline) if x not in set(g.condition)]
        if lacking:
            out[dough] = lacking[0]
    return out


def _judge(c: Claim, trials: pd.DataFrame, spread: tuple, share: float) -> list[Judged]:
    """OVERALL and then each dough of `trials` that holds both conditions, judged. `spread`: the
    table of RESULTS/spread and its seeds, (None, []) where there is none."""
    table, seeds = spread
    pair = trials[trials.condition.isin([c.better, c.baseline])]
    with_model = uses_model(trials, c.better, c.baseline)
    left_out = _unpaired(c, trials)
    doughs = [d for d in dict.fromkeys(pair.dough) if d not in left_out]
    out = []
    for dough in [OVERALL, *doughs] if len(doughs) > 1 else [OVERALL]:
        sub = pair if dough == OVERALL else pair[pair.dough == dough]
        cmp = c.compare(sub)
        wins, goals = _wins(sub, c)
        here = float(wins) if c.every_goal else cmp.percent
        unit = f"of {goals} goals" if c.every_goal else PERCENT
        on_seeds = [claim_value(table, s, c.text, dough, unit) for s in seeds] if with_model else []
        values = [here, *(v for v in on_seeds if v == v)]  # the seeds of RESULTS/spread that hold it
        out.append(Judged(dough, cmp, values, goals, with_model, share))
    if len(doughs) == 1:  # the one dough is the pool
        out.append(replace(out[0], dough=doughs[0]))
    return out


def _claim_verdict(c: Claim, judged: list[Judged]) -> str:
    """The pooled claim's verdict; where it is not "as the paper", what falls short, by dough."""
    pooled, doughs = judged[0], judged[1:]
    side = pooled.clear(c)
    if side > 0 and all(d.kept(c) >= d.share * len(d.values) for d in doughs):
        return "as the paper"
    opposite = side < 0 and all(d.opposed(c) >= d.share * len(d.values) for d in doughs)
    why = []
    if side <= 0:
        held = "the pooled interval holds 0" if side == 0 else "the pooled interval is opposite"
        why.append(held if pooled.cmp.has_interval else NO_INTERVAL)
    why += [f"{d.dough} ({d.verdict(c)}: {pct(d.cmp)}, the paper's way on {d.sign_count(c)})"
            for d in doughs if d.verdict(c) != "as the paper"]  # fmt: skip
    return ("opposite: " if opposite else "mixed: ") + "; ".join(why)


def _not_judged(c: Claim, trials: pd.DataFrame) -> str:
    """What the verdict leaves out: the doughs that lack one of the claim's conditions."""
    left_out = _unpaired(c, trials)
    if not left_out:
        return ""
    return "; not judged: " + ", ".join(f"dough {d} (no {m} trials)" for d, m in left_out.items())


def _over_data_sets(c: Claim, j: Judged) -> str:
    if not j.uses_model:
        return "one measurement (no model)"
    v, n = np.asarray(j.values), len(j.values)
    if c.every_goal:
        return f"{v.min():g} to {v.max():g} of {j.goals} goals ({n} data sets)"
    sd = f" +/- {v.std(ddof=1):.1f}" if n > 1 else ""
    return f"{v.mean():+.1f}{sd} % ({v.min():+.1f} to {v.max():+.1f}, {n} data sets)"


def _over_goals(cmp: PercentComparison) -> str:
    p = cmp.per_group["percent"].to_numpy(float)
    sd = f" +/- {p.std(ddof=1):.1f}" if p.size > 1 else ""
    return f"{p.mean():+.1f}{sd} % ({p.size} goals)"


def _logrank(c: Claim, trials: pd.DataFrame) -> str:
    strata = []
    for _, cell in trials[trials.condition.isin([c.better, c.baseline])].groupby(list(c.by)):
        x, y = cell[cell.condition == c.better], cell[cell.condition == c.baseline]
        if len(x) and len(y):
            strata.append((*at_risk_to_cap(x.steps, x.event, x.max_steps),
                           *at_risk_to_cap(y.steps, y.event, y.max_steps)))  # fmt: skip
    test = stratified_logrank(strata)
    if test.p != test.p:
        return "no trial reached the goal"
    return f"{test.p:.2g} ({c.better if test.o_minus_e > 0 else c.baseline} ahead)"


def _cells_table(experiments: Mapping[str, pd.DataFrame]) -> list[str]:
    caps = sorted({int(m) for t in experiments.values() for m in t.max_steps})
    cols = [f"by step {f * caps[0]:g}" if len(caps) == 1 else f"by {f:g} x cap" for f in STEP_FRACTIONS]
    lines = md_header("experiment", "dough, goal", "condition", "n", "ended otherwise", *cols,
                      "median steps to the goal")  # fmt: skip
    for name, trials in experiments.items():
        for (dough, goal), cell in trials.groupby(["dough", "goal_in"], sort=False):
            for condition, t in cell.groupby("condition", sort=False):
                inc, cap = _incidence(t), int(t.max_steps.max())
                other = t[t.event == OTHER]["reason"].value_counts(sort=False)
                median = inc.median()
                lines.append(md_row(
                    name, f"{dough}, {goal:g} in", condition, len(t),
                    ", ".join(f"{n} {r}" for r, n in other.items()),
                    *(_share(*inc.at(f * cap)) for f in STEP_FRACTIONS),
                    "" if median is None else median,
                ))  # fmt: skip
    return lines


def survival_section(
    results: Path | str, claims, trials_of: Mapping[str, pd.DataFrame], share: float
) -> list[str]:
    """Markdown lines: the claims as time to the goal with a verdict each, the verdict per dough,
    and the cumulative incidence per condition and goal. `trials_of`: experiment -> read_trials of
    it (the experiments run); `share`: see the module docstring."""
    results = Path(results)
    found = read_spread(results)
    spread = (found[0], sorted(int(s) for s in found[0].seed.unique())) if found is not None else (None, [])
    run = {}  # experiment -> its trials with why each ended and that ending's event code
    for name, t in trials_of.items():
        reason = trial_endings(results / name, t)
        run[name] = t.assign(reason=reason, event=event_codes(reason))
    rows, per_dough = [], []
    for c in comparisons(claims):
        if c.experiment not in run:
            continue
        trials = run[c.experiment]
        judged = _judge(c, trials, spread, share)
        pooled = judged[0]
        sides = [trials[trials.condition == label] for label in (c.better, c.baseline)]
        reached = [_share(*_incidence(t).at(int(t.max_steps.max()))) for t in sides]
        ours = pct(pooled.cmp) + (f", {pooled.values[0]:g} of {pooled.goals} goals" if c.every_goal else "")
        rows.append(md_row(c.text, c.paper, ours, _over_goals(pooled.cmp), _over_data_sets(c, pooled),
                           " / ".join(reached), _logrank(c, trials), _claim_verdict(c, judged)
                           + _not_judged(c, trials)))  # fmt: skip
        per_dough += [md_row(c.text, j.dough, pct(j.cmp), j.sign_count(c), j.verdict(c)) for j in judged[1:]]
    if not rows:
        return []
    return [
        "## Steps to the goal as time to an event",
        "",
        "A trial reaches the goal (the event), or ends otherwise first (overshot, left the workspace, no "
        "feasible action, unsafe, dough lost from view: a competing event, after which it can never reach "
        "the goal), or is cut at the step cap (censored). Reached: the Aalen-Johansen cumulative incidence "
        "of reaching the goal, the share of trials that reached it by then, with a 95 % Wilson interval. "
        "p: log-rank test of the two conditions stratified by goal (observed minus expected and variances "
        "summed over each dough's goals), a trial that ended otherwise kept at risk to its cap (Fine and "
        'Gray\'s risk set), so it compares the chances of reaching the goal; "ahead" names the condition '
        "that reaches it sooner or more often. A mean restricted to the cap, the sum over k below the cap "
        "of 1 - F(k), is the cap-as-steps mean, so it is no new number.",
        "",
        "Cap as steps: the paper's way of counting (above), a failure counting as the cap, with its 95 % "
        "bootstrap interval over trials; +/- over goals: mean and SD of the per-goal percentages (the "
        "paper does not say which spread its +/- is); data sets: mean +/- SD and range over collect seed "
        '0 and RESULTS/spread\'s seeds. Verdict: "as the paper" where the pooled interval excludes the '
        f"opposite sign and every dough keeps the paper's sign (Powell vs CEM: fewer steps on every goal) on "
        f'at least {share:.0%} of the data sets run, "opposite" where both hold the other way round, '
        '"mixed" otherwise; a claim that uses no model is judged on its one measurement.',
        "",
        *md_header(
            "claim",
            "paper",
            "ours, cap as steps [95 % CI]",
            "+/- over goals (SD)",
            "over data sets",
            "reached by the cap, better / baseline",
            "log-rank p (by goal)",
            "verdict",
        ),  # fmt: skip
        *rows,
        "",
        *md_header("claim", "dough", "ours, cap as steps [95 % CI]", "as the paper on", "verdict"),
        *per_dough,
        "",
        *_cells_table(run),
        "",
    ]
