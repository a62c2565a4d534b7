"""The report's "Models" section (beyond the paper): the model zoo and the learning curve in the MPC
loop, from RESULTS/models and RESULTS/learning_curve (`make models`; their trials.csv and
experiment.json, summarised as `dough compare` summarises them), with each model's training errors
from DATA/models/<name>.report.json."""

from __future__ import annotations

import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import pandas as pd  # noqa: E402

from ..errors import DataError  # noqa: E402
from ..plots import save_figure  # noqa: E402
from .figure_rolls import ROLLS_LABEL, rolls_figure, rolls_table  # noqa: E402
from .store import TRIALS_FILE  # noqa: E402
from .tables import CI, md_header, md_row, read_trials, summarise  # noqa: E402

MODEL_EXPERIMENTS = ("models", "learning_curve")  # beyond the paper: `make models`
# The condition labels each of them is read by: (full-match pattern, the shape a user reads).
LABELS = {
    "models": (r".+-[^-]+-[^-]+", "<kind>-<source>-<planner> (e.g. poly2-own-Powell)"),
    "learning_curve": (ROLLS_LABEL, "n<N>-<planner> (e.g. n50-Powell)"),
}
STEPS = f"steps to goal [{CI} CI]"
ERRORS = ("one-step RMSE l", "10-step MAE l")


def _ci(row) -> str:
    """mean steps [Student-t interval, cut to 0..max_steps] over trials (one trial has none)."""
    if pd.isna(row.ci95_steps):
        return f"{row.mean_steps:.1f} [no interval: one trial]"
    half = float(row.ci95_steps)
    lo, hi = max(0.0, row.mean_steps - half), min(float(row.max_steps), row.mean_steps + half)
    return f"{row.mean_steps:.1f} [{lo:.1f}, {hi:.1f}]"


def _train_errors(data_root: Path, row) -> tuple[str, str]:
    """(one-step RMSE of l, 10-step MAE of l) in mm of the model of a summary row (its model_init),
    from DATA/models/<model_init>.report.json, or blanks."""
    path = data_root / "models" / f"{row.model_init}.report.json"
    try:
        rep = json.loads(path.read_text())
    except (OSError, ValueError):
        return "", ""
    rmse = (rep.get("one_step_rmse_m") or {}).get("dl")
    mae_l = ((rep.get("multi_step_mae_m") or {}).get("10") or {}).get("dl")
    one = "" if rmse is None else f"{rmse * 1e3:.2f}"
    if mae_l is None or mae_l > 1.0:  # past a metre on a table a third of that: the chain ran away
        multi = "diverged" if rmse is not None else ""
    else:
        multi = f"{mae_l * 1e3:.2f}"
    return one, multi


def _read_summary(results: Path, name: str) -> pd.DataFrame:
    """The summary of RESULTS/<name>/trials.csv (what summary.csv holds once a run has finished); a
    DataError where a condition label is not of the shape the section reads it by (an experiment of
    the user's own that shares the name)."""
    path = results / name / TRIALS_FILE
    s = summarise(read_trials(results / name))
    pattern, shape = LABELS[name]
    bad = next((str(c) for c in s.condition if not re.fullmatch(pattern, str(c))), None)
    if bad is not None:
        raise DataError(
            f"{path}: condition {bad!r} is not {shape}, as the report's Models section reads "
            f"RESULTS/{name}; give the experiment a name other than {name}, or its conditions labels "
            "of that shape"
        )
    return s


def models_section(results: Path, data_root: Path) -> list[str]:
    """The "Models" section (beyond the paper): only where RESULTS/models or RESULTS/learning_curve
    hold a trials.csv, so the paper's report is unchanged without them."""
    have = [n for n in MODEL_EXPERIMENTS if (results / n / TRIALS_FILE).is_file()]
    if not have:
        return []
    out = [
        "## Models (beyond the paper)",
        "",
        "From `make models`: the dynamics models of `dough_cli.models` in the MPC loop "
        "(configs/experiments/models.yaml, learning_curve.yaml). Steps: mean over trials to the goal "
        f"[{CI} Student-t interval, cut to 0..max_steps]; a failed trial counts as max_steps. "
        "Plan time: mean wall-clock seconds per planning step. Model errors (mm, change of l): "
        "one-step RMSE over folds of initialisations and 10-step MAE on held-out initialisations, "
        "from `dough train`, of the model on the dough it was trained on (for `other` rows, the other "
        "dough's). Models in the loop are clipped to 0..10 m (`models.BoundedPredictor`), so a runaway "
        "cannot overflow Powell.",
        "",
    ]
    notes: list[str] = []
    if "models" in have:
        s = _read_summary(results, "models")
        out += md_header("dough (goal)", "model (data)", "planner", STEPS, "success", "plan s/step", *ERRORS)
        for r in s.itertuples():
            kind, source, planner = str(r.condition).rsplit("-", 2)
            out.append(
                md_row(f"{r.dough} ({r.goal_in:g} in)", f"{kind} ({source}: {r.model_init})", planner, _ci(r),
                       f"{r.success_rate:.0%}", f"{r.mean_plan_time_s:.4f}", *_train_errors(data_root, r))
            )  # fmt: skip
        out.append("")
        own = s[s.condition.str.contains("-own-")]
        for (dough, planner), g in own.groupby(
            [own.dough, own.condition.str.rsplit("-", n=1).str[1]], sort=False
        ):
            if (g.success_rate == 0).all():
                notes.append(f"- Dough {dough}, {planner}: no model reaches the goal on its own data.")
                continue
            best = g.sort_values("mean_steps").iloc[0]
            poly2_time = g[g.condition.str.startswith("poly2-")].mean_plan_time_s.mean()
            notes.append(
                f"- Dough {dough}, {planner}: {best.condition.split('-')[0]} wins, {_ci(best)} steps at "
                f"{best.mean_plan_time_s:.4f} s per plan (poly2: {poly2_time:.4f} s)."
            )
    if "learning_curve" in have:
        s = _read_summary(results, "learning_curve")
        out += md_header("dough (goal)", "random rolls trained on", "planner", STEPS, "success", *ERRORS)
        table = rolls_table(s)  # by dough, goal, planner and rolls
        goals = table.groupby("dough")["goal_in"].nunique()
        for (dough, goal, planner), g in table.groupby(["dough", "goal_in", "planner_label"], sort=False):
            out += [md_row(f"{dough} ({r.goal_in:g} in)", r.rolls, planner, _ci(r), f"{r.success_rate:.0%}",
                           *_train_errors(data_root, r)) for r in g.itertuples()]  # fmt: skip
            full = g.iloc[-1]
            # A dough run to several goals has a curve per goal: its last row is the full data's.
            where = f"dough {dough} ({goal:g} in)" if goals[dough] > 1 else f"dough {dough}"
            head = f"- Learning curve, {where}, {planner}:"
            if full.success_rate == 0:
                notes.append(f"{head} not even {full.rolls} rolls reach the goal.")
                continue
            top = full.mean_steps + (0.0 if pd.isna(full.ci95_steps) else full.ci95_steps)
            enough = next(
                r for r in g.itertuples() if r.mean_steps <= top and r.success_rate >= full.success_rate
            )  # the full data's own row qualifies, so there always is one
            notes.append(
                f"{head} {enough.rolls} random rolls are enough (mean steps within the {CI} interval "
                f"of {full.rolls} rolls', success {enough.success_rate:.0%})."
            )
        save_figure(rolls_figure(s), results / "learning_curve" / "steps_vs_rolls.png", dpi=120)
        out.append("")
    if notes:
        out += ["Closing note (computed from the tables above):", "", *notes, ""]
    return out
