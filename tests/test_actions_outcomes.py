"""The actions figure (paper Fig. 4) bins every trial, reached and not reached apart: a method that
never reaches the goal on a dough is drawn dashed, not left out."""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from dough_cli.config.experiments import ActionsExperiment, load_experiment  # noqa: E402
from dough_cli.errors import ConfigError  # noqa: E402
from dough_cli.experiments.actions import TREND_COLUMNS, action_trends, run_actions  # noqa: E402
from dough_cli.experiments.figures import actions_figure  # noqa: E402
from dough_cli.experiments.tables import read_steps, read_trials  # noqa: E402
from dough_cli.experiments.trends import binned  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS, CONFIGS = ROOT / "results", ROOT / "configs"
SOURCE = "fig3a_fixed_vs_iterative"


def _source_with_outcomes(tmp_path: Path, reached: dict[str, bool]) -> pd.DataFrame:
    """A copy of the committed SOURCE results whose trials of each condition in `reached` all end
    so; the rewritten trials.csv as read back."""
    directory = Path(shutil.copytree(RESULTS / SOURCE, tmp_path / SOURCE))
    trials = pd.read_csv(directory / "trials.csv", true_values=["true"], false_values=["false"],
                         keep_default_na=False, na_values=[""])  # fmt: skip
    for condition, outcome in reached.items():
        trials.loc[trials.condition == condition, "reached"] = outcome
    trials["reached"] = trials["reached"].map({True: "true", False: "false"})
    trials.to_csv(directory / "trials.csv", index=False, lineterminator="\n")
    return read_trials(directory)


def _config(doughs: list[str]) -> ActionsExperiment:
    series = [{"source": SOURCE, "condition": "fixed", "label": "never"},
              {"source": SOURCE, "condition": "iterative", "label": "always"}]  # fmt: skip
    return ActionsExperiment(kind="actions", name="acts", doughs=doughs, bins=5, series=series)


def test_a_series_that_never_reached_the_goal_is_drawn_dashed(tmp_path):
    trials = _source_with_outcomes(tmp_path, {"fixed": False, "iterative": True})
    doughs = sorted(set(trials.dough))
    cfg = _config(doughs)
    made = run_actions(cfg, tmp_path)
    assert list(made.trends.columns) == list(TREND_COLUMNS)
    never = made.trends[made.trends.series == "never"]
    assert not never.empty and not never["reached"].any()
    # counts: every trial of trials.csv, split by outcome.
    for label, condition in (("never", "fixed"), ("always", "iterative")):
        for dough in doughs:
            of = trials[(trials.condition == condition) & (trials.dough == dough)]
            assert made.counts[(label, dough, True)] == int(of.reached.sum())
            assert made.counts[(label, dough, False)] == int((~of.reached).sum())
    fig = actions_figure(cfg, made.trends, made.counts)
    axes = np.array(fig.axes).reshape(2, len(doughs))
    for col, dough in enumerate(doughs):
        of = never[never.dough == dough].sort_values("bin")
        for row, name in enumerate(("ell", "delta")):
            lines = {line.get_label(): line for line in axes[row, col].get_lines()}
            assert "never: reached" not in lines and "always: not reached" not in lines
            dashed = lines["never: not reached"]
            assert dashed.get_linestyle() == "--" and lines["always: reached"].get_linestyle() == "-"
            x, y = dashed.get_data()
            np.testing.assert_allclose(x, (of["progress_lo"] + of["progress_hi"]) / 2)
            np.testing.assert_allclose(y, of[f"{name}_mean"] * 1e3)
        n = int(((trials.condition == "fixed") & (trials.dough == dough)).sum())
        legend = [t.get_text() for t in axes[1, col].get_legend().get_texts()]
        assert f"never: not reached (n = {n} of {n})" in legend
        assert f"never: reached (n = 0 of {n})" in legend
    assert "reached (solid) and not reached (dashed) apart" in fig._suptitle.get_text()
    plt.close(fig)


def test_the_not_reached_line_keeps_its_series_colour_with_a_fainter_band(tmp_path):
    _source_with_outcomes(tmp_path, {})
    series = [{"source": SOURCE, "condition": "fixed", "color": "tab:red"}]
    cfg = ActionsExperiment(kind="actions", name="acts", doughs=["A", "C"], bins=5, series=series)
    made = run_actions(cfg, tmp_path)
    fig = actions_figure(cfg, made.trends)
    for ax in fig.axes:
        styles = {line.get_linestyle() for line in ax.get_lines()}
        assert {line.get_color() for line in ax.get_lines()} == {"tab:red"}
        bands = sorted(c.get_alpha() for c in ax.collections)
        assert len(bands) == len(styles) and len(set(bands)) == len(bands)
        if styles == {"-", "--"}:
            assert bands[0] < bands[1]
    plt.close(fig)


def test_the_figure_bins_as_the_report_table():
    steps, trials = read_steps(RESULTS / SOURCE), read_trials(RESULTS / SOURCE)
    ours = action_trends(steps, trials, bins=10)
    theirs = binned(steps, trials, 10)
    key = ["condition", "dough", "reached", "bin"]
    joined = ours.merge(theirs, on=key, how="outer", validate="one_to_one", indicator=True)
    assert (joined["_merge"] == "both").all()
    assert (joined["n_trials_x"] == joined["n_trials_y"]).all()
    np.testing.assert_allclose(joined["ell_mean"], joined["ell"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(joined["delta_mean"], joined["delta"], rtol=0, atol=1e-15)
    # Every trial counts: both outcomes are there wherever trials.csv has both.
    for (condition, dough), g in trials.groupby(["condition", "dough"]):
        drawn = set(ours.loc[(ours.condition == condition) & (ours.dough == dough), "reached"])
        assert drawn == set(g["reached"].astype(bool))


def test_include_failed_is_no_field_of_an_actions_experiment(tmp_path):
    text = (CONFIGS / "experiments" / "fig4_actions.yaml").read_text()
    assert "include_failed" not in text
    path = tmp_path / "fig4_actions.yaml"
    path.write_text(text + "include_failed: true\n")
    with pytest.raises(ConfigError, match="include_failed"):
        load_experiment(path, configs_dir=CONFIGS)
