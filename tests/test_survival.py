"""Steps to the goal as time to an event (experiments/survival.py) against lifelines, and the
report's verdicts (experiments/verdicts.py) on the committed results and on made-up trials."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from conftest import CONFIGS, REPO_ROOT
from lifelines import AalenJohansenFitter
from lifelines.statistics import logrank_test

from dough_cli.config.paper import load_paper
from dough_cli.errors import DataError
from dough_cli.experiments.report import Claim, paper_claims
from dough_cli.experiments.survival import (
    CENSORED,
    OTHER,
    REACHED,
    at_risk_to_cap,
    cumulative_incidence,
    event_codes,
    logrank_terms,
    stratified_logrank,
    trial_endings,
    wilson,
)
from dough_cli.experiments.tables import PercentComparison, add_counted_steps, read_trials
from dough_cli.experiments.verdicts import Judged, survival_section

CLAIMS = paper_claims(load_paper(CONFIGS))

RESULTS = REPO_ROOT / "results"
FIGS = ("fig2_planners", "fig3a_fixed_vs_iterative", "fig3b_stiffness_init")


def _lifelines(steps, events) -> AalenJohansenFitter:
    return AalenJohansenFitter(calculate_variance=True).fit(steps, events, event_of_interest=REACHED)


def test_the_incidence_is_lifelines_aalen_johansen_on_untied_steps():
    rng = np.random.default_rng(3)
    steps = rng.permutation(np.arange(1, 60))[:25].astype(float)
    events = rng.integers(0, 3, steps.size)
    ours, theirs = cumulative_incidence(steps, events), _lifelines(steps, events)
    cif = theirs.cumulative_density_.iloc[:, 0].loc[ours.steps].to_numpy()
    variance = theirs.variance_.loc[ours.steps].to_numpy()
    assert ours.cif == pytest.approx(cif, abs=1e-12)
    finite = np.isfinite(variance)
    assert finite.sum() > 10
    assert ours.variance[finite] == pytest.approx(variance[finite], abs=1e-12)


def test_tied_steps_need_no_jitter():
    """Tied events are spread apart by hand (lifelines would jitter them at random): in whatever
    order tied events come, the incidence after them is the same, so ours at each step is
    lifelines' just after it."""
    steps = np.array([3, 3, 3, 5, 5, 7, 7, 7, 7, 9, 12, 12], dtype=float)
    events = np.array([1, 2, 1, 1, 1, 2, 1, 1, 2, 0, 1, 0])
    spread = steps + np.where(events != CENSORED, np.arange(steps.size) * 1e-4, 0.0)
    theirs = _lifelines(spread, events).cumulative_density_.iloc[:, 0]
    ours = cumulative_incidence(steps, events)
    for k in (3, 5, 7, 9):  # 12: lifelines would count the censored trial before the tied event
        assert ours.at(k)[0] == pytest.approx(theirs[theirs.index <= k + 0.01].iloc[-1], abs=1e-12), k


def test_censored_only_at_the_cap_the_incidence_is_the_share_reached_with_a_binomial_interval():
    steps = np.array([4, 9, 9, 20, 3, 100, 100, 100], dtype=float)
    events = np.array([REACHED, REACHED, REACHED, REACHED, OTHER, CENSORED, CENSORED, REACHED])
    inc = cumulative_incidence(steps, events)
    for k, reached in ((3, 0), (8, 1), (9, 3), (99, 4), (100, 5)):
        share, lo, hi = inc.at(k)
        assert share == reached / 8
        assert (lo, hi) == pytest.approx(wilson(share, 8), abs=1e-9)
    assert inc.at(0) == (0.0, *wilson(0.0, 8))
    assert wilson(1.0, 6)[0] == pytest.approx(0.6097, abs=1e-4)  # 6 of 6: at least 61 %


def test_the_mean_restricted_to_the_cap_is_the_cap_as_steps_mean():
    """Why the report gives no restricted mean: sum over k < cap of (1 - F(k)) is the mean of the
    counted steps, a failure counting as the cap, whatever step it ended at."""
    trials = pd.DataFrame({"condition": "x", "dough": "A", "steps": [7, 30, 2, 100, 55, 13],
                           "reached": [True, True, False, False, True, False]})  # fmt: skip
    counted = add_counted_steps(trials, 100)
    events = np.where(trials.reached, REACHED, np.where(trials.steps >= 100, CENSORED, OTHER))
    inc = cumulative_incidence(trials.steps.to_numpy(), events)
    restricted = sum(1 - inc.at(k)[0] for k in range(100))
    assert restricted == pytest.approx(counted.steps_counted.mean(), abs=1e-12)


def test_the_median_is_the_first_step_by_which_half_reached_where_more_than_half_did():
    four = cumulative_incidence(np.array([5, 8, 11, 40, 100, 3]), np.array([1, 1, 1, 1, 0, 2]))
    assert four.median() == 11
    three = cumulative_incidence(np.array([5, 8, 11, 100, 100, 3]), np.array([1, 1, 1, 0, 0, 2]))
    assert three.median() is None


def test_one_stratum_of_the_stratified_logrank_is_lifelines_logrank_test():
    rng = np.random.default_rng(0)
    tx, ty = rng.integers(1, 30, 12), rng.integers(5, 40, 12)  # many ties
    ex, ey = rng.random(12) < 0.7, rng.random(12) < 0.5
    test, theirs = stratified_logrank([(tx, ex, ty, ey)]), logrank_test(tx, ty, ex, ey)
    assert test.statistic == pytest.approx(theirs.test_statistic, rel=1e-12)
    assert test.p == pytest.approx(theirs.p_value, rel=1e-9)
    assert test.o_minus_e > 0  # x reaches the goal sooner and more often: ahead


def test_the_strata_add_their_observed_minus_expected_and_variances():
    a = (
        np.array([3, 5, 9]),
        np.array([True, True, False]),
        np.array([6, 8, 9]),
        np.array([True, True, False]),
    )
    b = (np.array([20, 40]), np.array([True, True]), np.array([10, 30]), np.array([True, False]))
    (oa, va), (ob, vb) = logrank_terms(*a), logrank_terms(*b)
    both = stratified_logrank([a, b])
    assert (both.o_minus_e, both.variance) == pytest.approx((oa + ob, va + vb))
    pooled = stratified_logrank([tuple(np.concatenate(p) for p in zip(a, b, strict=True))])
    assert pooled.statistic != pytest.approx(both.statistic)
    never = (np.array([100, 100]), np.array([False, False]))
    assert math.isnan(stratified_logrank([(*never, *never)]).p)  # no trial reached: no test


def test_a_trial_that_ended_otherwise_stays_at_risk_to_its_cap():
    durations, reached = at_risk_to_cap(np.array([3, 20, 100]), np.array([OTHER, REACHED, CENSORED]),
                                        np.array([100, 100, 100]))  # fmt: skip
    assert durations.tolist() == [100, 20, 100] and reached.tolist() == [False, True, False]
    # Early overshoots are failures, not trials that were never run: five of six overshooting
    # against six of six reaching later is a clear difference.
    x = at_risk_to_cap(np.array([2, 2, 3, 3, 4, 10]), np.array([2, 2, 2, 2, 2, 1]), np.full(6, 100))
    y = at_risk_to_cap(np.full(6, 50), np.ones(6, dtype=int), np.full(6, 100))
    assert stratified_logrank([(*x, *y)]).p < 0.05


def test_endings_come_from_endings_csv_and_must_agree_with_trials(tmp_path):
    trials = add_counted_steps(read_trials(RESULTS / "fig2_planners").drop(columns=["max_steps"]), 100)
    codes = event_codes(trial_endings(RESULTS / "fig2_planners", trials))
    assert (codes == REACHED).sum() == trials.reached.sum()
    assert (codes == OTHER).sum() > 0 and (codes == CENSORED).sum() > 0
    made = trial_endings(tmp_path, trials)  # no endings.csv: from steps and the cap
    assert (event_codes(made) == codes).all()
    endings = pd.read_csv(RESULTS / "fig2_planners" / "endings.csv")
    endings.loc[endings.reason == "reached", "reason"] = "step_cap"
    endings.to_csv(tmp_path / "endings.csv", index=False)
    with pytest.raises(DataError, match="disagrees with trials.csv"):
        trial_endings(tmp_path, trials)
    endings.iloc[1:].to_csv(tmp_path / "endings.csv", index=False)
    with pytest.raises(DataError, match="one ending for every trial"):
        trial_endings(tmp_path, trials)


@pytest.fixture(scope="module")
def committed():
    return {name: read_trials(RESULTS / name) for name in FIGS}


def _row(lines: list[str], start: str) -> list[str]:
    return next(line for line in lines if line.startswith(f"| {start} |")).split(" | ")


def test_the_committed_claims_get_a_verdict_each(committed):
    share = load_paper(CONFIGS).report.as_the_paper_share
    lines = survival_section(RESULTS, CLAIMS, committed, share)
    assert lines[0] == "## Steps to the goal as time to an event"
    data_sets = 1 + pd.read_csv(RESULTS / "spread" / "claims.csv").seed.nunique()
    for claim in CLAIMS:
        row = _row(lines, claim.text)
        assert row[1] == claim.paper
        assert row[-1].rstrip(" |").startswith(("as the paper", "mixed: ", "opposite: ")), row[-1]
    heuristic = _row(lines, "heuristic vs random (fewer steps)")
    assert heuristic[4] == "one measurement (no model)"  # its data sets only repeat it
    assert f"{data_sets} data sets)" in _row(lines, "CEM vs heuristic")[4]
    assert "(5 goals)" in heuristic[3]
    assert survival_section(RESULTS, CLAIMS, committed, share) == lines  # deterministic


@pytest.mark.parametrize(("share", "verdict"), [(0.75, "opposite"), (1.0, "mixed")])
def test_the_configured_share_decides_a_dough_against_the_paper_on_three_of_four_data_sets(share, verdict):
    """A dough whose interval lies against the paper and whose claim goes against it on 3 of its 4
    data sets: opposite where 3/4 of them must agree, mixed where all four must."""
    claim = Claim("x vs y", "10 %", "e", "x", "y", 10.0, ("goal_in",))
    cmp = PercentComparison("x", "y", -20.0, -35.0, -5.0, float("nan"), 1, pd.DataFrame())
    judged = Judged("C", cmp, [-20.0, -8.0, -3.0, 4.0], goals=1, uses_model=True, share=share)
    assert judged.sign_count(claim) == "1 of 4 data sets"
    assert judged.verdict(claim) == verdict


def _made_up(tmp_path, steps_a_x, steps_b_x):
    """Two doughs, one goal each, x against y (y reaches at step 20 everywhere)."""
    rows = []
    for dough, steps_x in (("A", steps_a_x), ("B", steps_b_x)):
        for label, steps in (("x", steps_x), ("y", [20] * len(steps_x))):
            for trial, s in enumerate(steps):
                rows.append({"experiment": "e", "condition": label, "dough": dough, "model_init": dough,
                             "goal_in": 4.0, "trial": trial, "steps": s, "reached": s < 100})  # fmt: skip
    (tmp_path / "e").mkdir(parents=True)
    return {"e": add_counted_steps(pd.DataFrame(rows), 100)}


def test_a_claim_against_the_paper_on_every_dough_is_opposite(tmp_path):
    claim = Claim("x vs y", "10 %", "e", "x", "y", 10.0)
    trials = _made_up(tmp_path, [40, 45, 50, 100], [30, 35, 40, 100])
    lines = survival_section(tmp_path, [claim], trials, 0.75)
    assert _row(lines, "x vs y")[-1].startswith("opposite: the pooled interval is opposite; A (")
    assert _row(lines, "x vs y")[6].endswith("(y ahead)")
    mixed = tmp_path / "m"
    lines = survival_section(mixed, [claim], _made_up(mixed, [5, 6, 7, 8], [30, 35, 40, 100]), 0.75)
    verdict = _row(lines, "x vs y")[-1]
    assert verdict.startswith("mixed: ") and "; B (opposite: " in verdict and " A (" not in verdict
    per_dough = [line for line in lines if line.startswith("| x vs y | ")][1:]
    assert [line.rsplit(" | ", 2)[-1] for line in per_dough] == ["as the paper |", "opposite |"]


def test_a_dough_with_one_condition_only_is_left_out_of_the_verdict_and_named(tmp_path):
    """A run cut short: dough B has trials of y alone. A is judged, B is counted as neither keeping
    nor opposing the claim, and the verdict says so."""
    claim = Claim("x vs y", "10 %", "e", "x", "y", 10.0)
    trials = _made_up(tmp_path, [5, 6, 7, 8], [30, 35, 40, 100])
    trials["e"] = trials["e"][~((trials["e"].dough == "B") & (trials["e"].condition == "x"))]
    lines = survival_section(tmp_path, [claim], trials, 0.75)
    assert _row(lines, "x vs y")[-1] == "as the paper; not judged: dough B (no x trials) |"
    per_dough = [line for line in lines if line.startswith("| x vs y | ")][1:]
    assert [line.split(" | ")[1] for line in per_dough] == ["A"]
