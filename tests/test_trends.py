"""Paper Fig. 4 judged (dough_cli/experiments/trends.py): where an action sits in the state's box,
each trial's trend over its own rollout, the verdict on each dough's sentence, and the section read
from the committed results."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest
from conftest import CONFIGS, REPO_ROOT

from dough_cli.config.paper import ActionMode, HigherAction, load_paper
from dough_cli.config.rig import ActionBounds
from dough_cli.errors import ConfigError
from dough_cli.experiments.trends import (
    binned,
    box_shares,
    fig4_lines,
    fig4_section,
    judge_higher,
    judge_modes,
    per_trial,
)

BOUNDS = ActionBounds(ell_max=0.08, delta_min=0.005, tip_clearance=0.005)
W, H = 0.03, 0.02  # every synthetic step's log: ell in [30, 80] mm, delta in [5, 15] mm
HIGH_LOW = ActionMode(ell="high", delta="low")
LOW_MAX = ActionMode(ell="low", delta="max")


def _trial(condition, dough, trial, ell, delta, reached=True):
    """(steps rows, trials row) of one trial taking the actions `ell`, `delta` (m), one per step."""
    ell, delta = np.broadcast_arrays(np.asarray(ell, float), np.asarray(delta, float))
    steps = pd.DataFrame({"condition": condition, "dough": dough, "goal_in": 6.0, "trial": trial,
                          "step": np.arange(ell.size), "w": W, "h": H, "ell": ell,
                          "delta": delta})  # fmt: skip
    row = {"condition": condition, "dough": dough, "goal_in": 6.0, "trial": trial, "reached": reached}
    return steps, row


def _frames(*made):
    return pd.concat([s for s, _ in made], ignore_index=True), pd.DataFrame([r for _, r in made])


def test_box_shares_place_each_action_between_its_state_s_bounds():
    steps = pd.DataFrame({"w": [W, W, W], "h": [H, H, H], "ell": [0.055, 0.03, 0.08],
                          "delta": [0.015, 0.009, 0.011]})  # fmt: skip
    shares = box_shares(steps, BOUNDS)
    assert shares["ell_share"].tolist() == pytest.approx([0.5, 0.0, 1.0])
    assert shares["delta_share"].tolist() == pytest.approx([1.0, 0.4, 0.6])
    # max: within delta_min (5 mm) of h - tip_clearance (15 mm), so from 10 mm up
    assert shares["delta_max"].tolist() == [True, False, True]
    assert shares["ell_max"].tolist() == [False, False, True]


def test_a_trial_s_slope_is_its_change_over_its_own_rollout():
    """ell rising 20 mm over a 10-step and over a 40-step trial: the same slope, per whole rollout."""
    short = _trial("iterative", "A", 0, 0.04 + 0.02 * (np.arange(10) + 0.5) / 10, 0.01)
    long = _trial("iterative", "A", 1, 0.04 + 0.02 * (np.arange(40) + 0.5) / 40, 0.01, reached=False)
    rows = per_trial(*_frames(short, long), BOUNDS, [HIGH_LOW])
    assert rows["ell_slope"].tolist() == pytest.approx([0.02, 0.02])
    assert rows["delta_slope"].tolist() == pytest.approx([0.0, 0.0])
    assert rows["n_steps"].tolist() == [10, 40] and rows["reached"].tolist() == [True, False]


def _higher(fixed_ell, iterative_ell, n=6, seed=1):
    rng = np.random.default_rng(seed)
    made = [_trial(c, "A", i, e + rng.normal(0, 0.002, 20), 0.014)
            for c, e in (("fixed", fixed_ell), ("iterative", iterative_ell)) for i in range(n)]  # fmt: skip
    rows = per_trial(*_frames(*made), BOUNDS)
    rule = HigherAction(action="ell", condition="iterative", than="fixed", than_level="low")
    return judge_higher("A", rule, rows, seed=0, n_boot=500)


def test_dough_a_is_as_the_paper_only_when_iterative_ell_is_clearly_above_a_low_fixed_ell():
    assert _higher(0.035, 0.070).verdict == "as the paper"
    assert _higher(0.070, 0.035).verdict == "opposite"
    assert _higher(0.070, 0.075).verdict == "mixed"  # higher, but the fixed ell is not low
    assert _higher(0.060, 0.060).verdict == "not seen"
    because = _higher(0.035, 0.070).because
    assert because.startswith("iterative's ell is +3") and "100% of fixed's actions have low ell" in because


def _modes(*kinds):
    """Iterative trials on C, each all of one kind: high-low, low-max or neither (high ell, max delta)."""
    action = {"high-low": (0.075, 0.006), "low-max": (0.035, 0.015), "neither": (0.075, 0.015)}
    made = [_trial("iterative", "C", i, *action[k]) for i, k in enumerate(kinds)]
    rows = per_trial(*_frames(*made), BOUNDS, [HIGH_LOW, LOW_MAX])
    return judge_modes("C", "iterative", [HIGH_LOW, LOW_MAX], rows)


def test_dough_c_needs_both_modes_and_most_trials_keeping_to_one():
    assert _modes("high-low", "low-max", "high-low", "neither").verdict == "as the paper"
    assert _modes("high-low", "high-low", "high-low").verdict == "mixed"  # one mode alone
    assert _modes("high-low", "low-max", "neither", "neither", "neither").verdict == "mixed"  # a minority
    seen = _modes("neither", "neither")
    assert seen.verdict == "not seen"
    assert "0 mostly high ell & low delta" in seen.because
    assert seen.because.endswith("most of its actions have high ell and high delta (100%)")


def test_each_dough_s_modes_are_read_from_their_own_columns(configs_dir):
    """Dough A naming a mode of its own puts it first among the table's modes: dough C's verdict
    still reads its own two modes' shares."""

    def dough_c():
        return next(x for x in fig4_section(RESULTS, configs_dir) if x.startswith("- Dough C"))

    alone = dough_c()
    paper = configs_dir / "paper.yaml"
    paper.write_text(paper.read_text().replace(
        "higher: {action: ell, condition: iterative, than: fixed, than_level: low}",
        "modes: {condition: fixed, of: [{ell: low, delta: low}]}"))  # fmt: skip
    assert dough_c() == alone
    steps, trials = _frames(_trial("iterative", "C", 0, 0.035, 0.015))
    rows = per_trial(steps, trials, BOUNDS, [HIGH_LOW, LOW_MAX])
    assert "1 mostly low ell & max delta" in judge_modes("C", "iterative", [LOW_MAX], rows,
                                                          [HIGH_LOW, LOW_MAX]).because  # fmt: skip


def test_binning_keeps_every_trial_with_reached_and_not_reached_apart():
    made = (_trial("fixed", "A", 0, [0.04] * 4, 0.01),
            _trial("fixed", "A", 1, [0.06] * 2, 0.01, reached=False),
            _trial("fixed", "A", 2, [0.05, 0.07], 0.01, reached=False))  # fmt: skip
    b = binned(*_frames(*made), bins=2)
    reached, missed = b[b.reached], b[~b.reached]
    assert reached["n_trials"].tolist() == [1, 1] and reached["ell"].tolist() == pytest.approx([0.04, 0.04])
    assert missed["n_trials"].tolist() == [2, 2]
    assert missed["ell"].tolist() == pytest.approx([0.055, 0.065])  # each trial weighs the same


RESULTS = REPO_ROOT / "results"
EXPERIMENT = "fig3a_fixed_vs_iterative"


def test_the_section_from_the_committed_results_judges_each_sentence_of_the_paper():
    lines = fig4_section(RESULTS, CONFIGS)
    assert lines[0] == "## Fig. 4: the actions"
    assert fig4_section(RESULTS, CONFIGS) == lines  # seeded: the same numbers every time
    paper = load_paper(CONFIGS).fig4_trends
    verdicts = [line for line in lines if line.startswith("- Dough ")]
    assert [v.split(":")[0] for v in verdicts] == [f"- Dough {d}" for d in paper.doughs]
    for v, trend in zip(verdicts, paper.doughs.values(), strict=True):
        assert any(f"**{w}**" in v for w in ("as the paper", "mixed", "opposite", "not seen"))
        assert v.endswith(f'"{trend.sentence}"')
    trials = pd.read_csv(RESULTS / EXPERIMENT / "trials.csv")
    binned_rows = [line for line in lines if line.count(" | ") > 12]
    for (dough, condition), g in trials.groupby(["dough", "condition"]):
        for reached, outcome in ((True, "reached"), (False, "not reached")):
            n = int((g.reached == reached).sum())
            row = [r for r in binned_rows if r.startswith(f"| {dough} | {condition} | {outcome} | ")]
            assert (row[0].split(" | ")[3] == str(n)) if n else not row, (dough, condition, outcome)


def test_the_verdict_follows_the_recorded_actions(tmp_path):
    """Dough A's fixed steps at the shortest band the log allows and its iterative ones at the
    longest: as the paper; the other way round: opposite."""
    results = tmp_path / "results"
    shutil.copytree(RESULTS / EXPERIMENT, results / EXPERIMENT)
    steps = pd.read_csv(RESULTS / EXPERIMENT / "steps.csv")
    on_a = steps.dough == "A"
    verdicts = []
    for low, high in (("fixed", "iterative"), ("iterative", "fixed")):
        steps.loc[on_a & (steps.condition == low), "ell"] = steps["w"]
        steps.loc[on_a & (steps.condition == high), "ell"] = BOUNDS.ell_max
        steps.to_csv(results / EXPERIMENT / "steps.csv", index=False)
        verdicts.append(next(x for x in fig4_section(results, CONFIGS) if x.startswith("- Dough A")))
    assert "**as the paper**" in verdicts[0] and "**opposite**" in verdicts[1]


def test_the_section_says_when_the_experiment_is_not_run(tmp_path):
    assert fig4_section(tmp_path, CONFIGS)[2].startswith("Not run (")


def test_trials_of_one_step_have_no_slope_and_say_so():
    trends = load_paper(CONFIGS).fig4_trends
    steps, trials = _frames(
        *(_trial(c, "A", i, [0.04], 0.01) for c in ("fixed", "iterative") for i in range(3))
    )
    lines = fig4_lines(trends, trials, steps, BOUNDS, 4, n_boot=50)
    assert not any("nan" in line for line in lines)
    row = next(line for line in lines if line.startswith("| A | iterative | 3 (3) |"))
    assert row.split(" | ")[4] == row.split(" | ")[6] == "n/a (fewer than 2 steps)"
    verdict = next(line for line in lines if line.startswith("- Dough A"))
    assert "how its ell moves over its rollout cannot be judged (no trial took 2 steps)" in verdict


def test_the_bounds_come_from_the_experiment_and_name_the_thresholds():
    trends = load_paper(CONFIGS).fig4_trends
    steps, trials = _frames(_trial("fixed", "A", 0, 0.04, 0.01), _trial("iterative", "A", 0, 0.07, 0.01))
    wide = ActionBounds(ell_max=0.085, delta_min=0.004, tip_clearance=0.002)
    text = fig4_lines(trends, trials, steps, wide, 4, n_boot=50)[2]
    assert "ell from w to 85 mm, delta from 4 mm to h - 2 mm" in text and "within 4 mm" in text


def test_a_fig4_trend_names_exactly_one_kind(configs_dir):
    paper = configs_dir / "paper.yaml"
    text = paper.read_text()
    paper.write_text(text.replace("      higher: {action: ell", "      modes: {condition: fixed, of: "
                                  "[{ell: low, delta: low}]}\n      higher: {action: ell"))  # fmt: skip
    with pytest.raises(ConfigError, match="exactly one of higher and modes"):
        load_paper(configs_dir)
    paper.write_text(text.replace("than_level: low", "than_level: lowest"))
    with pytest.raises(ConfigError, match="than_level"):
        load_paper(configs_dir)
