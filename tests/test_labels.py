"""Condition labels that look like numbers or bools ("50", "true"; NAME_PATTERN allows them) read
back from the results as the text the config gave them: `dough compare` prints their summary, draws
them in their configured colours, and an actions experiment picks one as its series."""

from __future__ import annotations

import csv
import json
import shutil

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402
from conftest import CONFIGS, cli  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.container import BarContainer  # noqa: E402

from dough_cli.config.experiments import load_experiment  # noqa: E402
from dough_cli.experiments import run_actions  # noqa: E402
from dough_cli.experiments.figures import compare_figure  # noqa: E402
from dough_cli.experiments.survival import trial_endings  # noqa: E402
from dough_cli.experiments.tables import read_steps, read_trials, summarise  # noqa: E402

LABELS = ("50", "70", "007")  # every label numeric: pandas would read the column as ints
COLOURS = {"50": "#123456", "70": "#abcdef", "007": "#fedcba"}
NUMERIC = {
    "name": "numeric",
    "seed": 5,
    "trials": 1,
    "roll": {"overrides": {"max_steps": 2}},
    "conditions": [
        {"label": label, "dough": "A", "planner": {"kind": "random"}, "refit": False, "goals_in": [3]}
        for label in LABELS
    ],
    "figure": {"colors": COLOURS},
}


@pytest.fixture(scope="module")
def numeric_run(tmp_path_factory):
    """The experiment run through `dough compare`: (its config file, its results folder, the run)."""
    base = tmp_path_factory.mktemp("numeric")
    path = base / "numeric.yaml"
    path.write_text(yaml.safe_dump(NUMERIC, sort_keys=False))
    results = base / "results"
    args = ["--data", str(base / "data"), "--results", str(results), "--configs", str(CONFIGS)]
    return path, results, cli("compare", str(path), *args)


def test_compare_prints_the_summary_of_numeric_labels(numeric_run):
    _, results, result = numeric_run
    assert result.exit_code == 0, (result.output, result.exception)
    summary_lines = [line.split()[0] for line in result.stdout.splitlines() if "  dough A  goal" in line]
    assert summary_lines == list(LABELS)
    assert (results / "numeric" / "numeric.png").is_file()


def test_numeric_labels_read_back_as_text_and_keep_their_colours(numeric_run):
    path, results, _ = numeric_run
    directory = results / "numeric"
    trials, steps = read_trials(directory), read_steps(directory)
    for table in (trials, steps):
        assert list(dict.fromkeys(table["condition"])) == list(LABELS)
        assert list(dict.fromkeys(table["dough"])) == ["A"]
    assert trial_endings(directory, trials).notna().all()
    fig = compare_figure(load_experiment(path, configs_dir=CONFIGS), summarise(trials), trials, steps)
    bars = [c for c in fig.axes[0].containers if isinstance(c, BarContainer)]
    drawn = {c.get_label(): c.patches[0].get_facecolor() for c in bars if c.get_label() in LABELS}
    plt.close(fig)
    assert drawn == {label: to_rgba(colour) for label, colour in COLOURS.items()}


def test_true_and_false_labels_read_back_as_text(numeric_run, tmp_path):
    _, results, _ = numeric_run
    directory = tmp_path / "numeric"
    shutil.copytree(results / "numeric", directory)
    rename = {"50": "true", "70": "false", "007": "false"}
    with (directory / "trials.csv").open() as f:
        rows = list(csv.reader(f))
    column = rows[0].index("condition")
    for row in rows[1:]:
        row[column] = rename[row[column]]
    with (directory / "trials.csv").open("w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    meta = json.loads((directory / "experiment.json").read_text())
    caps = meta["fingerprint"]["caps"]
    meta["fingerprint"]["caps"] = {f"{rename[k.split('/')[0]]}/A": v for k, v in caps.items()}
    (directory / "experiment.json").write_text(json.dumps(meta))
    assert list(dict.fromkeys(read_trials(directory)["condition"])) == ["true", "false"]


def test_an_actions_series_picks_a_numeric_label(numeric_run):
    from dough_cli.config.experiments import ActionsExperiment

    _, results, _ = numeric_run
    cfg = ActionsExperiment(kind="actions", name="acts", doughs=["A"], bins=2,
                            series=[{"source": "numeric", "condition": "50"}])  # fmt: skip
    made = run_actions(cfg, results)
    assert set(made.trends["series"]) == {"numeric/50"}
    assert sum(made.counts.values()) == 1
    assert pd.read_csv(made.table)["source"].eq("numeric").all()
