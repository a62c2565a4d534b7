"""Why refitting the model hurts dough C: controlled runs of the fig3a condition
"iterative, dough C, started from f_A" with one thing changed at a time.

Every condition rolls dough C to 4 in with Powell, H = T = 5, a 100-step cap and the trial seeds of
`configs/experiments/fig3a_fixed_vs_iterative.yaml`'s dough C conditions, so "fixed" and "paper"
reproduce its committed rows. What changes is what the refits fit on: the on-policy weight, the
offline data (A's, as the paper does; C's own; A's plus random rolls of C; none).

For each condition it prints the steps to the goal (a failed trial counts as the cap), how many
reached it, what the plans chose (mean ell, share of rolls at ell_max), and how well the episode's
last model predicts the change of l of dough C's random rolls (data/sim/C), split into rolls near
ell_max and the others: the test of "the refits learn C where they roll, and keep f_A's optimism
elsewhere". Two more conditions start from C's own model, for what an MPC with the right model does.

    .venv/bin/python scripts/refit_study.py [--trials 15] [--workers 2]
"""

from __future__ import annotations

from dough_cli.cpu import pin_kernels

pin_kernels()  # before numpy loads: the same kernels as the `dough` command (dough_cli/cpu.py)

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from dough_cli.config import (
    ActionBounds,
    DoughConfig,
    RollConfig,
    SimBackendConfig,
    WorkspaceConfig,
    load_config,
)
from dough_cli.config.planning import PowellPlannerConfig
from dough_cli.env import make_env
from dough_cli.errors import DataError
from dough_cli.experiments.plan import trial_seed
from dough_cli.loop import run_episode
from dough_cli.models import PolynomialDynamics
from dough_cli.policies import InitialModel, make_policy
from dough_cli.training import TrainingSet, load_training_set

ROOT = Path(__file__).resolve().parents[1]
CONFIGS, DATA = ROOT / "configs", ROOT / "data"
GOAL_M = 4 * 0.0254
NEAR_MAX = 0.079  # m: a roll at (or within a millimetre of) ell_max
EXPERIMENT_SEED, FIXED_INDEX, ITERATIVE_INDEX = 3, 2, 3  # fig3a's seed and its dough C conditions
RANDOM_C_ROWS = 150

# label -> (initial model, refit, on-policy weight, offline data)
CONDITIONS = {
    "fixed f_A (fig3a)": ("A", False, 10.0, "A"),
    "iterative, A's data, x10 (fig3a, the paper)": ("A", True, 10.0, "A"),
    "iterative, A's data, x1": ("A", True, 1.0, "A"),
    "iterative, A's data, x100": ("A", True, 100.0, "A"),
    "iterative, no offline data": ("A", True, 10.0, None),
    f"iterative, A's data + {RANDOM_C_ROWS} random rolls of C, x10": ("A", True, 10.0, "A+C"),
    "iterative, C's own data, x10": ("A", True, 10.0, "C"),
    "fixed f_C (C's own model)": ("C", False, 10.0, "C"),
    "iterative f_C, C's own data, x10": ("C", True, 10.0, "C"),
}


def _offline(which: str | None) -> TrainingSet | None:
    if which is None:
        return None
    if which == "A+C":
        c = load_training_set(DATA, "C")
        return load_training_set(DATA, "A").concat(c.take(np.arange(len(c)) < RANDOM_C_ROWS))
    return load_training_set(DATA, which)


def run_trial(job: tuple[str, int]) -> dict:
    label, trial = job
    start, refit, weight, offline = CONDITIONS[label]
    dough = load_config(DoughConfig, CONFIGS / "doughs" / "C.yaml")
    bounds = load_config(ActionBounds, CONFIGS / "actions.yaml")
    workspace = load_config(WorkspaceConfig, CONFIGS / "workspace.yaml")
    roll = RollConfig(
        planner=PowellPlannerConfig(), horizon=5, refit_every=5, on_policy_weight=weight, max_steps=100,
        refit=refit,
    )  # fmt: skip
    initial = InitialModel(
        start, PolynomialDynamics.load(DATA / "models" / f"{start}.json"), _offline(offline)
    )
    policy = make_policy(roll, bounds, initial)
    seed = trial_seed(EXPERIMENT_SEED, ITERATIVE_INDEX if refit else FIXED_INDEX, 0, trial)
    env = make_env(SimBackendConfig(), dough, bounds, workspace, goal_length=GOAL_M, roll=roll)
    with threadpool_limits(1), env:  # one BLAS thread, as the experiments run
        episode = run_episode(env, policy, seed=seed)
    ells = np.array([s.transition.action.ell for s in episode.steps])
    rolls = [
        (t.state.lwh, t.action.as_array(), t.next_state.lwh) for t in (s.transition for s in episode.steps)
    ]
    return {
        "label": label, "reached": episode.result.reached,
        "steps": episode.result.steps if episode.result.reached else roll.max_steps,
        "ells": ells, "errors": dl_errors(policy.model, load_training_set(DATA, "C")), "rolls": rolls,
        "model": policy.model.to_dict(),
    }  # fmt: skip


def dl_errors(model, data: TrainingSet) -> tuple[float, float]:
    """Mean predicted minus true change of l (mm) on C's random rolls near ell_max and elsewhere:
    positive = the model expects more lengthening than C gives."""
    pred = model.predict(data.states, data.actions)[:, 0] - data.states[:, 0]
    true = data.next_states[:, 0] - data.states[:, 0]
    near = data.actions[:, 0] >= NEAR_MAX
    return float((pred - true)[near].mean() * 1e3), float((pred - true)[~near].mean() * 1e3)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=15, help="trials per condition (fig3a: 15)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--only", nargs="*", help="run only the conditions whose label starts so")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    labels = [c for c in CONDITIONS if not args.only or any(c.startswith(o) for o in args.only)]
    jobs = [(label, t) for label in labels for t in range(args.trials)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_trial, jobs))
    c_data = load_training_set(DATA, "C")
    f_a = PolynomialDynamics.load(DATA / "models" / "A.json")
    near_a, far_a = dl_errors(f_a, c_data)
    print(
        f"f_A on C's random rolls: mean predicted - true dl {near_a:+.2f} mm at ell >= "
        f"{NEAR_MAX * 1e3:.0f} mm, {far_a:+.2f} mm elsewhere ({len(c_data)} rolls)"
    )
    print("| condition | steps (mean, failed = 100) | reached | mean ell (mm) | rolls at ell_max | "
          "last model: dl error at ell_max / elsewhere (mm) |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for label in labels:
        rows = [r for r in results if r["label"] == label]
        ells = np.concatenate([r["ells"] for r in rows])
        errors = np.array([r["errors"] for r in rows])
        print(
            f"| {label} | {np.mean([r['steps'] for r in rows]):.1f} | "
            f"{sum(r['reached'] for r in rows)}/{len(rows)} | "
            f"{ells.mean() * 1e3:.1f} | {np.mean(ells >= NEAR_MAX):.0%} | "
            f"{errors[:, 0].mean():+.2f} / {errors[:, 1].mean():+.2f} |"
        )
    print(f"({len(jobs)} trials in {time.perf_counter() - started:.0f} s)")
    coverage(results, c_data, labels)


def coverage(results: list[dict], c_data: TrainingSet, labels: list[str]) -> None:
    """How f_A and f_C predict the rolls the trials made on long logs, where C's random data end."""
    rolls = [r for res in results for r in res["rolls"]]
    states = np.array([r[0] for r in rolls])
    actions = np.array([r[1] for r in rolls])
    nxt = np.array([r[2] for r in rolls])
    edge = float(c_data.next_states[:, 0].max())
    long = states[:, 0] > edge
    print(
        f"C's random rolls end at l = {edge * 1e3:.1f} mm; the trials rolled {int(long.sum())} times "
        "beyond it"
    )
    if not long.any():
        return
    trials = TrainingSet(
        states[long], actions[long], nxt[long], np.zeros(int(long.sum())), np.zeros(int(long.sum()))
    )
    print(
        f"| model | rolls beyond it | true dl at ell >= {NEAR_MAX * 1e3:.0f} mm / shorter (mm) | "
        "predicted - true, same split (mm) |"
    )
    print("|---|---|---|---|")
    near = trials.actions[:, 0] >= NEAR_MAX
    true = (trials.next_states[:, 0] - trials.states[:, 0]) * 1e3
    for name in ("A", "C"):
        model = PolynomialDynamics.load(DATA / "models" / f"{name}.json")
        at_max, shorter = dl_errors(model, trials)
        print(
            f"| f_{name} | {len(trials)} ({int(near.sum())} at ell_max) | {true[near].mean():.2f} / "
            f"{true[~near].mean():.2f} | {at_max:+.2f} / {shorter:+.2f} |"
        )
    print("What each condition's last model predicts for those rolls (mean over its trials):")
    print(f"| condition | predicted dl at ell >= {NEAR_MAX * 1e3:.0f} mm / shorter (mm) |")
    print("|---|---|")
    for label in labels:
        predicted = []
        refused = 0
        for res in (r for r in results if r["label"] == label):
            try:
                model = PolynomialDynamics.from_dict(res["model"])
            except DataError:  # the plausibility check a model file gets at load
                refused += 1
                continue
            dl = (model.predict(trials.states, trials.actions)[:, 0] - trials.states[:, 0]) * 1e3
            predicted.append((dl[near].mean(), dl[~near].mean()))
        note = f" ({refused} implausible models left out)" if refused else ""
        if not predicted:
            print(f"| {label} | every last model implausible{note} |")
            continue
        at_max, shorter = np.mean(predicted, axis=0)
        print(f"| {label} | {at_max:.2f} / {shorter:.2f}{note} |")


if __name__ == "__main__":
    main()
