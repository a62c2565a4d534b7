"""configs/paper.yaml holds the paper's numbers; the experiment, collect and dough configs that
reproduce the paper agree with it (a number changed on one side only fails here)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
import yaml

from dough_cli.config.paper import load_paper

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def paper():
    return load_paper(CONFIGS)


def _yaml(*parts: str) -> dict:
    return yaml.safe_load((CONFIGS.joinpath(*parts)).read_text())


def test_every_number_stands_in_its_sentence(paper):
    """Each claim's percentages and each palpated stiffness appear, as written, in the sentence
    kept beside them: a typo in either is caught."""
    for name, claim in paper.claims.items():
        for number in (claim.percent, claim.plus_minus):
            if number is not None:
                assert re.search(rf"{number:g}(\\pm|\\%|%)", claim.sentence), (name, number)
    for name, dough in paper.palpation.doughs.items():
        assert f"{dough.stiffness_n_per_mm:g}" in paper.palpation.sentence, name
        assert f"{dough.water_g:g}" in paper.palpation.sentence, name


def test_the_dough_configs_carry_the_paper_s_water_and_build_in_its_stiffness(paper):
    """Each simulated dough is built to read Table I's stiffness (a fixed input, never fitted)."""
    for name, dough in paper.palpation.doughs.items():
        cfg = _yaml("doughs", f"{name}.yaml")
        assert cfg["water_g"] == dough.water_g, name
        assert cfg["material"]["design_stiffness_n_per_mm"] == dough.stiffness_n_per_mm, name


def test_the_collect_configs_are_the_paper_s_exploration(paper):
    for name, explored in paper.exploration.doughs.items():
        protocol = _yaml("collect", f"{name}.yaml")["protocol"]
        assert protocol["initialisations"] == explored.initialisations, name
        assert protocol["rolls_per_init"] == explored.rolls_per_init, name


def test_the_experiment_configs_run_the_paper_s_goals_trials_and_horizons(paper):
    for name, experiment in paper.experiments.items():
        cfg = _yaml("experiments", f"{name}.yaml")
        assert cfg["trials"] == experiment.trials, name
        overrides = cfg["roll"]["overrides"]
        if experiment.horizon is not None:
            assert overrides["horizon"] == experiment.horizon, name
            assert overrides["refit_every"] == experiment.refit_every, name
        if experiment.on_policy_weight is not None:
            assert overrides["on_policy_weight"] == experiment.on_policy_weight, name
        goals = experiment.goals_in
        for condition in cfg["conditions"]:
            want = goals if isinstance(goals, list) else [goals[condition["dough"]]]
            assert condition["goals_in"] == want, (name, condition["label"])
            if experiment.dough is not None:
                assert condition["dough"] == experiment.dough, (name, condition["label"])
        if experiment.cem is not None:
            (cem,) = [c["planner"] for c in cfg["conditions"] if c["planner"]["kind"] == "cem"]
            assert (cem["n_samples"], cem["n_iterations"], cem["smoothing"]) == (
                experiment.cem.samples,
                experiment.cem.iterations,
                experiment.cem.smoothing,
            )


# The paper's LaTeX source, where this machine holds it (not part of the repository).
PAPER_SOURCE = Path(os.environ.get("DOUGH_PAPER_SOURCE", "/work/shared/000_15e62d6268a90e5e.txt"))
WORD = {"low": "low", "high": "high", "max": "maximum"}
SYMBOL = {"ell": r"$\ell$", "delta": r"$\delta$"}


def test_each_fig4_label_stands_in_its_sentence(paper):
    """The conditions, levels and actions each Fig. 4 trend is judged by are the words of its sentence."""
    for dough, trend in paper.fig4_trends.doughs.items():
        assert f"For dough {dough}," in trend.sentence
        if trend.higher is not None:
            rule = trend.higher
            for phrase in (f"{rule.than} model", f"{rule.condition} model",
                           f"{WORD[rule.than_level]} {SYMBOL[rule.action]}",
                           f"higher values for {SYMBOL[rule.action]}"):  # fmt: skip
                assert phrase in trend.sentence, (dough, phrase)
        if trend.modes is not None:
            assert f"{trend.modes.condition} model" in trend.sentence, dough
            for mode in trend.modes.of:
                phrase = f"{WORD[mode.ell]} {SYMBOL['ell']} and {WORD[mode.delta]} {SYMBOL['delta']}"
                assert phrase in " ".join(trend.sentence.split()), (dough, phrase)


@pytest.mark.skipif(not PAPER_SOURCE.is_file(), reason=f"the paper's source is not at {PAPER_SOURCE}")
def test_the_fig4_sentences_stand_in_the_paper_s_text(paper):
    text = " ".join(PAPER_SOURCE.read_text().split())
    for dough, trend in paper.fig4_trends.doughs.items():
        assert " ".join(trend.sentence.split()) in text, dough
