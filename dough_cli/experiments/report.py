"""results/REPORT.md and the calibration figures (paper Fig. 5, Table I), from what is on disk.

    python -m dough_cli.experiments.report [--results results] [--data data] [--configs configs]

Every number in the report is computed here from results/<experiment>/trials.csv and steps.csv and
data/calibration/; nothing is typed in except the paper's own numbers, which are labelled as such.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ..config import DoughConfig, load_config  # noqa: E402
from ..config.planning import RollConfig  # noqa: E402
from ..errors import DataError  # noqa: E402
from ..geometry import goal_state  # noqa: E402
from ..stiffness import ForceModel, read_estimates, read_force_data  # noqa: E402
from ..units import METRES_PER  # noqa: E402
from .tables import FAILED_TRIALS_RULE, percent_fewer_steps, read_trials  # noqa: E402

INCH = METRES_PER["in"]
TABLE1 = (("C", 1, 1.23), ("W2", 2, 0.97), ("B", 3, 0.85), ("W4", 4, 0.67), ("A", 5, 0.49))  # paper Table I
EPSILON_FACTORS = (1.0, 1.5, 2.0)


@dataclass(frozen=True)
class Claim:
    text: str
    paper: str
    experiment: str
    better: str
    baseline: str
    by: tuple[str, ...]
    paper_percent: float | None


CLAIMS = (
    Claim("heuristic vs random (fewer steps)", "27.6 +/- 6.1 %", "fig2_planners", "heuristic", "random",
          ("dough", "goal_in"), 27.6),
    Claim("CEM vs heuristic", "33.4 +/- 18 %", "fig2_planners", "CEM", "heuristic",
          ("dough", "goal_in"), 33.4),
    Claim("Powell vs heuristic", "63.1 +/- 18.3 %", "fig2_planners", "Powell", "heuristic",
          ("dough", "goal_in"), 63.1),
    Claim("iterative vs fixed model", "45.8 %", "fig3a_fixed_vs_iterative", "iterative", "fixed",
          ("dough", "goal_in"), 45.8),
    Claim("stiffness init vs incorrect init", "39.6 %", "fig3b_stiffness_init", "stiffness", "incorrect",
          ("dough", "goal_in"), 39.6),
)  # fmt: skip


# ------------------------------------------------------------------------------------ Fig. 5, Table I
def plot_force(data_root: Path, out_dir: Path) -> Path:
    """Force against indentation depth per stretch state: measurements and the fitted model."""
    df = read_force_data(data_root / "calibration" / "force_data.csv")
    model = ForceModel.load(data_root / "calibration" / "force_model.json")
    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
    for ell, group in df.groupby("ell"):
        means = group.groupby("delta")["force"].mean()
        line = ax.plot(means.index * 1e3, means.values, "o", ms=4, label=f"ell = {ell * 1e3:.0f} mm")[0]
        d = np.linspace(0, group["delta"].max(), 60)
        ax.plot(d * 1e3, model.predict(np.full_like(d, ell), d), "-", color=line.get_color(), lw=1)
    ax.set_xlabel("indentation depth delta (mm)")
    ax.set_ylabel("force F (N)")
    ax.set_title(
        "band on the rigid 30 mm hemisphere (simulated)\n"
        f"dots measured, lines F = h(ell, delta): fit RMSE {model.rmse_:.2f} N "
        f"over {model.n_samples_} presses",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "fig5_force.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def table1(data_root: Path, out_dir: Path) -> pd.DataFrame:
    """Water vs palpated stiffness against the paper's Table I; CSV and PNG in out_dir."""
    estimates = read_estimates(data_root / "calibration" / "stiffness.json")
    rows = []
    for dough, water, paper in TABLE1:
        e = estimates.get(dough)
        if e is None:
            raise DataError(f"no palpation of dough {dough}; run dough calibrate-stiffness --dough {dough}")
        rows.append(
            {
                "dough": dough,
                "water_g": water,
                "paper_n_per_mm": paper,
                "estimate_n_per_mm": e["mean_n_per_mm"],
                "std_n_per_mm": e["std_n_per_mm"],
                "n": e["n"],
                "error_percent": 100 * (e["mean_n_per_mm"] - paper) / paper,
            }
        )
    df = pd.DataFrame(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    df.to_csv(out_dir / "table1_stiffness.csv", index=False, float_format="%.4f")
    fig, ax = plt.subplots(figsize=(5.5, 4), dpi=110)
    ax.plot(df.water_g, df.paper_n_per_mm, "s--", color="k", label="paper (real rig)")
    ax.errorbar(
        df.water_g, df.estimate_n_per_mm, yerr=df.std_n_per_mm, fmt="o-", capsize=3, label="simulator"
    )
    ax.set_xlabel("water kneaded into 50 g (g)")
    ax.set_ylabel("proxy stiffness (N/mm)")
    ax.set_title("Table I: palpated stiffness (mean +/- std)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "table1_stiffness.png")
    plt.close(fig)
    return df


# ------------------------------------------------------------------------------------ epsilon
def recount(
    trials: pd.DataFrame, steps: pd.DataFrame, goals: dict[tuple[str, float], np.ndarray], eps: float
):
    """Counted steps had the goal tolerance been `eps` (>= the one run): a trial counts as reached at
    the first recorded step whose state is within eps of its goal; otherwise it keeps the cap. Only
    valid for eps at least the experiment's: a tighter one would have let trials run on."""
    out = trials.copy()
    key = ["condition", "dough", "goal_in", "trial"]
    first = {}
    for k, g in steps.groupby(key):
        goal = goals[(k[1], float(k[2]))]
        d = np.linalg.norm(g[["l_next", "w_next", "h_next"]].to_numpy(float) - goal, axis=1)
        hit = np.flatnonzero(d < eps)
        first[k] = int(g["step"].to_numpy()[hit[0]]) + 1 if hit.size else None
    counted = []
    for row in out.itertuples():
        k = (row.condition, row.dough, row.goal_in, row.trial)
        hit = first.get(k)
        counted.append(hit if hit is not None else row.max_steps)
    out["steps_counted"] = counted
    return out


def _goals(trials: pd.DataFrame, configs: Path) -> dict[tuple[str, float], np.ndarray]:
    goals = {}
    for dough, goal_in in trials[["dough", "goal_in"]].drop_duplicates().itertuples(index=False):
        cfg = load_config(DoughConfig, configs / "doughs" / f"{dough}.yaml")
        goals[(dough, float(goal_in))] = goal_state(goal_in * INCH, cfg.volume_m3).lwh
    return goals


# ------------------------------------------------------------------------------------ the report
def _fmt_pct(value: float, lo: float, hi: float) -> str:
    return f"{value:+.1f} % [{lo:+.1f}, {hi:+.1f}]"


def write_report(results: Path, data_root: Path, configs: Path) -> Path:
    eps = RollConfig().epsilon
    lines = [
        "# Reproducing Matl & Bajcsy on the simulator",
        "",
        "Generated by `make figures` (`python -m dough_cli.experiments.report`) from the files under "
        "`results/` and `data/`. Positive percentages mean the first method needed fewer steps. "
        f"{FAILED_TRIALS_RULE} Brackets: 95 % bootstrap interval over trials. Goal tolerance epsilon = "
        f"{eps * 1e3:.1f} mm ({eps / INCH:.2f} in) over (l, w, h).",
        "",
        "## The paper's claims",
        "",
        "| claim | paper | simulator (95 % CI) | success rate (better / baseline) | direction matches |",
        "|---|---|---|---|---|",
    ]
    per_dough, sens, loaded = [], [], {}
    for claim in CLAIMS:
        directory = results / claim.experiment
        if not (directory / "trials.csv").is_file():
            lines.append(f"| {claim.text} | {claim.paper} | not run ({directory} missing) | | |")
            continue
        trials = loaded.setdefault(claim.experiment, read_trials(directory))
        cmp = percent_fewer_steps(trials, claim.better, claim.baseline, by=claim.by)
        rate = {c: trials[trials.condition == c]["reached"].astype(str).str.lower().eq("true").mean()
                for c in (claim.better, claim.baseline)}  # fmt: skip
        same_sign = (cmp.percent > 0) == (claim.paper_percent > 0)
        clear = cmp.ci_low > 0 if claim.paper_percent > 0 else cmp.ci_high < 0
        match = ("yes" if clear else "yes, but the CI includes 0") if same_sign else "no"
        lines.append(
            f"| {claim.text} | {claim.paper} | {_fmt_pct(cmp.percent, cmp.ci_low, cmp.ci_high)} | "
            f"{rate[claim.better]:.0%} / {rate[claim.baseline]:.0%} | {match} |"
        )
        for dough in dict.fromkeys(trials.dough):
            sub = trials[trials.dough == dough]
            if {claim.better, claim.baseline} <= set(sub.condition):
                c = percent_fewer_steps(sub, claim.better, claim.baseline, by=claim.by)
                per_dough.append(f"| {claim.text} | {dough} | {_fmt_pct(c.percent, c.ci_low, c.ci_high)} |")
        steps = pd.read_csv(directory / "steps.csv")
        goals = _goals(trials, configs)
        row = [claim.text]
        for f in EPSILON_FACTORS:
            c = percent_fewer_steps(
                recount(trials, steps, goals, f * eps), claim.better, claim.baseline, by=claim.by
            )
            row.append(f"{c.percent:+.1f} %")
        sens.append("| " + " | ".join(row) + " |")
    if "fig2_planners" in loaded:
        t = loaded["fig2_planners"]
        means = t.groupby(["condition", "goal_in"])["steps_counted"].mean().unstack(0)
        if {"Powell", "CEM"} <= set(means.columns):
            wins = (means["Powell"] < means["CEM"]).sum()
            lines.append(
                f"| Powell better than CEM on every goal | every goal | on {wins} of {len(means)} goals | | "
                f"{'yes' if wins == len(means) else 'no'} |"
            )
    try:
        tab = table1(data_root, results / "table1_stiffness")
        for r in tab.itertuples():
            ok = abs(r.error_percent) <= 15
            lines.append(
                f"| Table I stiffness, {r.water_g} g water ({r.dough}) | {r.paper_n_per_mm:.2f} N/mm | "
                f"{r.estimate_n_per_mm:.2f} +/- {r.std_n_per_mm:.2f} N/mm ({r.error_percent:+.0f} %) | | "
                f"{'within 15 %' if ok else 'off by more than 15 %'} |"
            )
    except DataError as exc:
        lines.append(f"| Table I | | not available: {exc} | | |")
    lines += ["", "## Per dough", "", "| claim | dough | simulator (95 % CI) |", "|---|---|---|", *per_dough]
    lines += [
        "",
        "## Sensitivity to epsilon",
        "",
        "Recounted from the recorded steps: a trial counts as reached at the first step within the "
        "looser tolerance (a tighter one cannot be recounted: those trials would have rolled on).",
        "",
        "| claim | "
        + " | ".join(f"epsilon x {f:g} ({f * eps * 1e3:.1f} mm)" for f in EPSILON_FACTORS)
        + " |",
        "|---|" + "---|" * len(EPSILON_FACTORS),
        *sens,
        "",
        "## Where the simulator departs from the real rig",
        "",
        'See docs/simulator.md ("Known departures from real dough") and docs/method.md. In short:',
        "",
        "- The dough is a reduced-order slice model, not a continuum.",
        "- A roll is integrated in sub-steps of at most 30 degrees of log rotation, and the "
        "lengthening is not converged there: over 5-40 random rolls the log gains about a quarter (A) "
        "and a third (C) less than with 7.5 degree sub-steps. The sub-step is thus part of the "
        "simulated dough, the same for every planner and trial (docs/simulator.md, \"Discretisation\").",
        "- Its force scale (yield stress and band stiffness together) is set so that simulated "
        "palpation returns the paper's Table I, and the Table I rows above are that check read back. "
        "No planner's result was used to set it.",
        "- The table grip that makes progress die off was set once, against the stall the paper "
        "observed in its random exploration.",
        "- The camera's 15 degree tilt hides the far end of a log, so perception reads l about 2 mm "
        "short.",
        "- The action space departs from the paper's in one bound: the fingertips stay 5 mm above "
        "the table (delta <= h - 5 mm, not delta <= h). With the paper's bound, Powell pressed the "
        "ball flat into a disc that the band cannot roll (docs/method.md).",
        "- Random exploration under that bound stalls early on the stiff dough C, short of its 4 in "
        "goal (docs/simulator.md, \"With the camera and perception in the loop\"), so the model of "
        "C extrapolates near that goal, and the rows for dough C are the least certain.",
        "- Every model-based row rests on one random exploration per dough (`dough collect` seed 0). "
        "`scripts/realisations.py` runs the claims again on other collect seeds; docs/simulator.md "
        "(\"Other data sets\") gives how far each claim moves.",
        "",
        "Figures: " + ", ".join(f"`{p.relative_to(results)}`" for p in sorted(results.glob("*/*.png"))),
        "",
    ]
    path = results / "REPORT.md"
    path.write_text("\n".join(lines))
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--configs", type=Path, default=Path("configs"))
    args = parser.parse_args(argv)
    plot_force(args.data, args.results / "fig5_force")
    print(write_report(args.results, args.data, args.configs))


if __name__ == "__main__":
    main()
