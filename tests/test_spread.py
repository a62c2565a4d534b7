"""The spread over data sets: each claim per collect seed written by `make spread`, shown by the
report beside the committed data set, and a damaged table refused in one line."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest
from conftest import CONFIGS, REPO_ROOT

from dough_cli.config.paper import load_paper
from dough_cli.errors import DataError
from dough_cli.experiments.report import paper_claims
from dough_cli.experiments.spread import (
    OVERALL,
    POWELL_VS_CEM,
    SPREAD_DIR,
    SPREAD_FILE,
    claim_value,
    claim_values,
    read_spread,
    spread_section,
    write_spread,
)

CLAIMS = paper_claims(load_paper(CONFIGS))
RESULTS = REPO_ROOT / "results"
EXPERIMENTS = ("fig2_planners", "fig3a_fixed_vs_iterative", "fig3b_stiffness_init")


@pytest.fixture
def results(tmp_path):
    out = tmp_path / "results"
    for name in EXPERIMENTS:
        shutil.copytree(RESULTS / name, out / name)
    return out


def test_every_claim_is_counted_overall_and_per_dough(results):
    rows = claim_values(results, CLAIMS)
    texts = {(text, dough) for text, dough, _, _ in rows}
    assert {(c.text, OVERALL) for c in CLAIMS} <= texts
    assert ("iterative vs fixed model", "C") in texts and ("stiffness init vs incorrect init", "B") in texts
    value = {(t, d): v for t, d, v, _ in rows}
    assert value[("iterative vs fixed model", "A")] != value[("iterative vs fixed model", "C")]
    wins = next(r for r in rows if r[0] == POWELL_VS_CEM)
    assert wins[3] == "of 5 goals" and 0 <= wins[2] <= 5


def test_the_spread_is_written_per_seed_and_shown_beside_seed_0(results, tmp_path):
    # A second data set whose fig3a trials took one step more each: its claim must differ.
    other = tmp_path / "seed1"
    shutil.copytree(results, other)
    trials = pd.read_csv(other / "fig3a_fixed_vs_iterative" / "trials.csv")
    trials.loc[trials.condition == "iterative", "steps"] += 1
    trials.to_csv(other / "fig3a_fixed_vs_iterative" / "trials.csv", index=False)
    values = {1: claim_values(other, CLAIMS), 2: claim_values(results, CLAIMS)}
    write_spread(results / SPREAD_DIR, values, argv=["test"])
    table, manifest = read_spread(results)
    assert sorted(table.seed.unique()) == [1, 2] and manifest["collect_seeds"] == [1, 2]
    lines = spread_section(results, CLAIMS)
    assert lines[0] == "## Spread over data sets"
    row = next(line for line in lines if line.startswith("| iterative vs fixed model | all |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    seed0, seed1, seed2 = cells[2:5]
    assert seed0 == seed2 and seed1 != seed0
    assert cells[5].startswith(min(seed0, seed1, key=lambda s: float(s.rstrip(" %")))[:-2])
    assert cells[6].endswith("of 3")
    goals = next(line for line in lines if line.startswith(f"| {POWELL_VS_CEM} |"))
    wins = next(value for text, _, value, _ in values[2] if text == POWELL_VS_CEM)
    holds = 3 if wins == 5 else 0  # the three data sets are alike in fig2: all hold it or none
    assert goals.count("of 5 goals") == 4 and goals.endswith(f"| {holds} of 3 |")  # seeds 0-2, the range


def test_without_make_spread_there_is_no_section(results):
    assert read_spread(results) is None
    assert spread_section(results, CLAIMS) == []


def test_a_damaged_spread_table_is_one_line_naming_the_file(results):
    (results / SPREAD_DIR).mkdir()
    (results / SPREAD_DIR / SPREAD_FILE).write_text("seed,claim\n1,x\n")
    with pytest.raises(DataError, match=r"claims\.csv: missing column.*make spread"):
        read_spread(results)


def test_a_dough_named_with_digits_is_found_in_the_spread_table(tmp_path):
    write_spread(tmp_path / SPREAD_DIR, {1: [("a claim", "7", 12.5, "%")]}, argv=["test"])
    table, _ = read_spread(tmp_path)
    assert claim_value(table, 1, "a claim", "7", "%") == 12.5
