"""No number of the report is typed in: change the inputs `write_report` reads (results/, data/,
configs/) and every number of the claims table and of the departures list moves with them; and no
percentage, length in inches or millimetres is typed into the report's strings or the experiments'
titles."""

from __future__ import annotations

import ast
import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import CONFIGS, REPO_ROOT
from test_report import _copy_data, _copy_results

from dough_cli.config.paper import load_paper
from dough_cli.experiments.report import paper_claims, write_report

CLAIMS = paper_claims(load_paper(CONFIGS))

NUMBER = re.compile(r"(?<![A-Za-z_\d.])[+-]?\d+(?:\.\d+)?(?![A-Za-z_\d])")
KEY = ["condition", "dough", "goal_in", "trial"]
CLAIM_EXPERIMENTS = tuple(dict.fromkeys(c.experiment for c in CLAIMS))

# Numbers of the departures that no input moves: simulator measurements typed into report.py's
# `_departures` (docs/simulator.md measures them; no file the report reads holds them).


# ------------------------------------------------------------------------------------ the report read
def _section(lines: list[str], title: str) -> list[str]:
    start = lines.index(title) + 1
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("## ")), len(lines))
    return lines[start:end]


def _claims_and_departures(report: Path) -> tuple[list[str], list[str]]:
    """The claims table's rows (header and rule left out) and the departures' bullets."""
    lines = report.read_text().splitlines()
    claims = [line for line in _section(lines, "## The paper's claims") if line.startswith("| ")][1:]
    departures = [line for line in _section(lines, "## Where the simulator departs from the real rig")
                  if line.startswith("- ")]  # fmt: skip
    return claims, departures


def _unmoved(before: list[str], after: list[str]) -> list[tuple[str, str]]:
    """(line, number) for each number that stayed the same, matching the lines and their numbers by
    position (the alterations keep every row and bullet, so both reports have the same shape; a
    line whose count of numbers changed, e.g. a verdict that now names its interval, has moved)."""
    assert len(before) == len(after), (before, after)
    same = []
    for b, a in zip(before, after, strict=True):
        nb, na = NUMBER.findall(b), NUMBER.findall(a)
        if len(nb) == len(na):
            same += [(b, x) for x, y in zip(nb, na, strict=True) if x == y]
    return same


# ------------------------------------------------------------------------------------ the inputs changed
def _alter_trials(directory: Path, drop_goal: bool, powell_wins: bool | None) -> None:
    """Each condition's first trial toggled (reached <-> not, at half the cap), the better half of
    the conditions' steps cut by a fifth (a tenth can leave a percentage the same to its printed
    digit); for fig2 its longest goal dropped and Powell made to win on every goal (`powell_wins`) or
    on none."""
    trials = pd.read_csv(directory / "trials.csv", keep_default_na=False)
    steps = pd.read_csv(directory / "steps.csv", keep_default_na=False)
    reached = trials["reached"].astype(str).str.lower().eq("true")
    cap = int(trials["steps"].max())
    for i, (condition, g) in enumerate(trials.groupby("condition", sort=True)):
        first = g.index[0]
        trials.loc[first, "steps"] = int(trials.loc[first, "steps"]) if reached[first] else cap // 2
        reached[first] = not reached[first]
        if i % 2:
            cut = (trials.condition == condition) & reached
            trials.loc[cut, "steps"] = (trials.loc[cut, "steps"] * 0.8).round().clip(lower=1).astype(int)
    if drop_goal:
        longest = trials["goal_in"].max()
        keep = trials.goal_in != longest
        trials, reached, steps = trials[keep], reached[keep], steps[steps.goal_in != longest]
    if powell_wins is not None:
        powell = trials.condition == "Powell"
        trials.loc[powell, "steps"] = 1 if powell_wins else cap
        reached[powell] = powell_wins
    trials = trials.assign(reached=reached.map({True: "true", False: "false"}))
    trials.to_csv(directory / "trials.csv", index=False)
    steps.to_csv(directory / "steps.csv", index=False)
    endings_file = directory / "endings.csv"
    if endings_file.is_file():  # why each trial ended: it must agree with trials.csv on reaching
        endings = pd.read_csv(endings_file, keep_default_na=False)
        now = endings.merge(trials[[*KEY, "reached"]], on=KEY, how="inner")
        was = now["reason"].eq("reached")
        now["reason"] = now["reason"].where(was == now["reached"].eq("true"), now["reached"].map(
            {"true": "reached", "false": "step_cap"}))  # fmt: skip
        now[endings.columns].to_csv(endings_file, index=False)


def _alter_settings(directory: Path) -> None:
    """The sub-step, the polar angles, the camera's tilt and the fingertip clearance it ran with."""
    path = directory / "experiment.json"
    meta = json.loads(path.read_text())
    fp = meta["fingerprint"]
    fp["backend"]["numerics"]["max_rotation_per_substep_deg"] /= 2
    fp["backend"]["numerics"]["n_angles"] = fp["backend"]["numerics"]["n_angles"] * 3 // 4
    fp["backend"]["camera"]["position"][1] *= 1.6
    fp["bounds"]["tip_clearance"] *= 0.8
    path.write_text(json.dumps(meta))


def _alter_data(data: Path) -> None:
    """Every session shorter and reaching less far, collected with another seed; every palpation
    estimate stiffer and more spread."""
    for transitions in data.glob("sim/*/*/transitions.csv"):
        rows = pd.read_csv(transitions, keep_default_na=False).iloc[:-10]
        rows["l_next"] *= 0.97
        rows.to_csv(transitions, index=False)
        meta = json.loads((transitions.parent / "meta.json").read_text())
        meta["seed"] = int(meta["seed"]) + 5
        (transitions.parent / "meta.json").write_text(json.dumps(meta))
    path = data / "calibration" / "stiffness.json"
    estimates = json.loads(path.read_text())
    for dough in estimates["doughs"].values():
        dough["mean_n_per_mm"] *= 1.2
        dough["std_n_per_mm"] *= 1.3
    path.write_text(json.dumps(estimates))


def _alter_paper(configs: Path) -> None:
    """The paper's numbers: each claim's percentage, Table I's water and stiffness, the goals; and
    every number of how the report judges them (the `report` group), where it has one."""
    path = configs / "paper.yaml"
    paper = yaml.safe_load(path.read_text())
    for claim in paper["claims"].values():
        for key in ("percent", "plus_minus"):
            if claim.get(key) is not None:
                claim[key] = round(claim[key] * 1.1, 1)
    for dough in paper["palpation"]["doughs"].values():
        dough["water_g"] += 0.5
        dough["stiffness_n_per_mm"] = round(dough["stiffness_n_per_mm"] * 1.1, 2)
    for experiment in paper["experiments"].values():
        goals = experiment["goals_in"]
        experiment["goals_in"] = (
            {d: g + 0.5 for d, g in goals.items()} if isinstance(goals, dict) else [g + 1 for g in goals]
        )
    for key, value in (paper.get("report") or {}).items():
        if isinstance(value, int | float) and not isinstance(value, bool):
            paper["report"][key] = value * 0.9
    path.write_text(yaml.safe_dump(paper, sort_keys=False))
    identify = configs / "identify.yaml"  # Table I's tolerance is the identification's own
    text = identify.read_text()
    identify.write_text(text.replace("tolerance: 0.05", "tolerance: 0.07", 1))


def _reports(tmp_path: Path, configs_dir: Path) -> tuple[Path, Path]:
    """The report of the committed inputs, and that of the same inputs altered."""
    before = write_report(_copy_results(tmp_path / "before"), _copy_data(tmp_path / "before"), CONFIGS)
    claims, _ = _claims_and_departures(before)
    wins = next(r for r in claims if r.startswith("| Powell better than CEM on every goal"))
    results, data = _copy_results(tmp_path / "after"), _copy_data(tmp_path / "after")
    # fig2 loses a goal below: the spread's "of 5 goals" would no longer be these results' count
    shutil.rmtree(results / "spread")
    for name in CLAIM_EXPERIMENTS:
        if (results / name / "trials.csv").is_file():
            fig2 = name == "fig2_planners"
            _alter_trials(results / name, drop_goal=fig2, powell_wins=("on 0 of" in wins) if fig2 else None)
            _alter_settings(results / name)
    _alter_data(data)
    _alter_paper(configs_dir)
    return before, write_report(results, data, configs_dir)


@pytest.fixture(scope="module")
def unmoved(tmp_path_factory) -> list[tuple[str, str]]:
    import shutil

    tmp = tmp_path_factory.mktemp("numbers")
    configs = Path(shutil.copytree(CONFIGS, tmp / "configs"))
    before, after = _reports(tmp, configs)
    (b_claims, b_dep), (a_claims, a_dep) = _claims_and_departures(before), _claims_and_departures(after)
    assert b_claims and b_dep
    return _unmoved(b_claims, a_claims) + _unmoved(b_dep, a_dep)


def test_no_number_of_the_claims_and_departures_is_typed_in(unmoved):
    assert unmoved == []


# ------------------------------------------------------------------------------------ typed in the code
# A percentage, inches, millimetres, centimetres or metres written as text (not a format field).
TYPED = re.compile(r"(?<![A-Za-z_\d.{])\d+(?:\.\d+)?\s*(?:%|in\b|mm\b|cm\b|m\b)")
EXPERIMENTS_DIR = REPO_ROOT / "dough_cli" / "experiments"
# Files that still type such numbers into their text, and which ones: the lead or their owner makes
# each come from a file (then its entry goes, and the xfail with it).
STILL_TYPED: dict[str, str] = {}


def _text_literals(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every string literal of `path` but docstrings; of an f-string, its literal
    parts only (a format field is computed, not typed)."""
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
        and node.body and isinstance(node.body[0], ast.Expr) and isinstance(node.body[0].value, ast.Constant)
    }  # fmt: skip
    parts = set(docstrings)  # an f-string's pieces and format specs: read with the f-string, or not at all
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            parts |= {id(v) for v in node.values}
        elif isinstance(node, ast.FormattedValue) and node.format_spec is not None:
            parts |= {id(n) for n in ast.walk(node.format_spec)}
    out = []
    for node in ast.walk(tree):
        if id(node) in parts:
            continue
        if isinstance(node, ast.JoinedStr):
            out.append((node.lineno, "{}".join(v.value for v in node.values if isinstance(v, ast.Constant))))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.append((node.lineno, node.value))
    return sorted(out)


def _typed(path: Path) -> list[tuple[int, str]]:
    return [(n, m.group()) for n, text in _text_literals(path) for m in TYPED.finditer(text)]


REPORT_FILES = sorted([*EXPERIMENTS_DIR.glob("report*.py"), EXPERIMENTS_DIR / "trends.py"])


@pytest.mark.parametrize(
    "path",
    [
        pytest.param(p, id=p.name, marks=pytest.mark.xfail(strict=True, reason=STILL_TYPED[p.name]))
        if p.name in STILL_TYPED else pytest.param(p, id=p.name)
        for p in REPORT_FILES
    ],
)  # fmt: skip
def test_no_percentage_or_length_is_typed_into_the_report_s_text(path):
    assert _typed(path) == []


def test_the_typed_number_check_finds_them_and_skips_format_fields(tmp_path):
    code = tmp_path / "x.py"
    code.write_text(
        '"""Docs may say 95 %."""\n'
        'a = f"{x:.0%} and {y:g} mm, by {z * 1e3:.1f} mm"\n'
        'b = "under 3 %" + f"short by about 2 mm, {n} in" + "to 6 in"\n'
        'c = "poly2, f_A, fig3a, 10-step"\n'
    )
    assert sorted(t for _, t in _typed(code)) == ["2 mm", "3 %", "6 in"]


def _titles(cfg: dict) -> list[str]:
    figure = cfg.get("figure") or {}
    return [t for t in (cfg.get("description"), cfg.get("title"), figure.get("title")) if t]


def test_the_experiments_titles_type_no_number():
    """Titles name what is compared; a goal, a count or a measurement in a title would not follow
    the config's own fields (or the results) when they change. A figure's number (paper Fig. 3a) and
    names holding digits (poly2, f_A) are not numbers."""
    found = {}
    for path in sorted((CONFIGS / "experiments").glob("*.yaml")):
        for title in _titles(yaml.safe_load(path.read_text())):
            text = re.sub(r"\b(?:Fig|Sec|Table|Eq)\.\s*\d+[a-z]?", "", title)
            if re.search(r"(?<![A-Za-z_\d])\d", text):
                found[path.name] = title
    assert found == {}
