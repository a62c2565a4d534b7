"""Time whole plans, Powell's and CEM's, of this checkout against a pinned commit's, in the same run.

    .venv/bin/python scripts/bench_plan.py [--against build/bench/ef4e07e] [--states 20] [--rounds 3]
        [--model data/models/A-gp.json]

The baseline is a commit checked out beside this one with `git worktree`: `--against` names its
folder (`make bench` makes build/bench/$(BENCH_BASE)); without it, build/bench/<--baseline> is made
on first use. Its numba cache is kept there. Each side plans in its own process, with this
checkout's pinned numpy and OpenBLAS kernels, from the same states: the model's own training states
(data/sim/<dough>), the paper's goals of 2 to 10 in, H = 10. A model of the zoo (A-gp.json,
A-mlp.json, ...) plans clipped, as the MPC loop plans with it (BoundedPredictor). One plan of each
planner is made before the clock starts (it loads or compiles the kernels). The rounds alternate the
two sides, so both see the same load on a shared machine; each state's time is the best of
`--repeats` plans, a round's the median over the states, and the result the median over the rounds.
It prints the medians, the ratio this checkout / baseline, whether Powell stays within LIMIT of the
baseline, and how the two sides' Powell objectives compare.
Not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 1.5  # Powell's plan may take at most this many times the baseline's
WORKER_TIMEOUT = 1800  # s one side's plans may take (a GP plan of the baseline takes about a second)
PLANNERS = ("powell", "cem")


def baseline_worktree(commit: str) -> Path:
    """build/bench/<commit>: the commit checked out beside this one (made once, then reused)."""
    path = ROOT / "build" / "bench" / commit
    if not (path / "dough_cli").is_dir():
        path.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), commit],
            check=True, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    return path


def worker(args: argparse.Namespace) -> dict:
    """Plan from the benchmark's states with the dough_cli found first on sys.path (this checkout or
    the baseline's): only names both have are used."""
    import numpy as np

    from dough_cli.geometry import goal_state
    from dough_cli.models import BoundedPredictor, load_model_with_record
    from dough_cli.planning import CEMPlanner, PowellPlanner
    from dough_cli.training import load_training_set
    from dough_cli.types import DoughState
    from dough_cli.units import parse_length

    model, record = load_model_with_record(args.model)
    if record:  # a zoo model: clipped in the MPC loop, as models.initial clips it (A.json is not)
        model = BoundedPredictor(model)
    data = load_training_set(args.data, str(record.get("dough") or args.model.stem))
    rng = np.random.default_rng(args.seed)
    rows = rng.choice(len(data), size=min(args.states, len(data)), replace=False)
    problem = json.loads(args.problem)  # this checkout's dough volume and bounds: one problem, both sides
    goals = [goal_state(parse_length(f"{g}in"), problem["volume_m3"]) for g in (2, 4, 6, 8, 10)]
    common = {k: problem[k] for k in ("ell_max", "delta_min", "tip_clearance")}
    planners = {
        "powell": PowellPlanner(**common, horizon=args.horizon, gamma=0.9),
        "cem": CEMPlanner(**common, horizon=args.horizon, gamma=0.9),
    }
    cases = [
        (DoughState(*data.states[i], x_h=0.0, y_h=0.0), goals[k % len(goals)]) for k, i in enumerate(rows)
    ]
    for planner in planners.values():  # load (or compile) the kernels before the clock starts
        planner.solve(*cases[0], model, np.random.default_rng(0))
    out: dict = {name: [] for name in planners} | {"powell_objective": []}
    for k, (state, goal) in enumerate(cases):
        for name, planner in planners.items():
            best = float("inf")
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                result = planner.solve(state, goal, model, np.random.default_rng(k))
                best = min(best, time.perf_counter() - t0)
            out[name].append(best * 1e3)
            if name == "powell":
                out["powell_objective"].append(result.objective)
    return out


def problem(args: argparse.Namespace) -> str:
    """The dough's volume and the action bounds, read from --configs with this checkout's schema, as
    the JSON a worker takes: the baseline's config schema may differ, the problem must not."""
    from dough_cli.config import ActionBounds, DoughConfig, load_config

    dough = load_config(DoughConfig, args.configs / "doughs" / f"{args.model.stem.partition('-')[0]}.yaml")
    bounds = load_config(ActionBounds, args.configs / "actions.yaml")
    return json.dumps({"volume_m3": dough.volume_m3, "ell_max": bounds.ell_max, "delta_min": bounds.delta_min,
                       "tip_clearance": bounds.tip_clearance})  # fmt: skip


def run_side(code: Path, args: argparse.Namespace) -> dict:
    """`worker` in a process of its own on the dough_cli of `code`, pinned as this checkout pins."""
    from dough_cli.cpu import pinned_variables

    env = {**os.environ, **pinned_variables(), "PYTHONPATH": str(code)}
    cmd = [
        sys.executable, str(Path(__file__).resolve()), "--worker", "--model", str(args.model),
        "--data", str(args.data), "--configs", str(args.configs), "--states", str(args.states),
        "--horizon", str(args.horizon), "--seed", str(args.seed), "--repeats", str(args.repeats),
        "--problem", args.problem,
    ]  # fmt: skip
    try:
        done = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=WORKER_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise SystemExit(f"error: the benchmark on {code} took over {WORKER_TIMEOUT} s") from None
    if done.returncode != 0:
        raise SystemExit(f"error: the benchmark failed on {code}:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", type=Path, help="the baseline's checkout (default: from --baseline)")
    parser.add_argument("--baseline", default="ef4e07e", help="the commit to compare with (default ef4e07e)")
    parser.add_argument("--model", type=Path, default=ROOT / "data/models/A.json", help="trained model")
    parser.add_argument("--data", type=Path, default=ROOT / "data", help="data folder of its sessions")
    parser.add_argument("--configs", type=Path, default=ROOT / "configs", help="configs folder")
    parser.add_argument("--states", type=int, default=20, help="observed states to plan from (default 20)")
    parser.add_argument("--horizon", type=int, default=10, help="H (default 10, the paper's Fig. 2)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of both sides (default 3)")
    parser.add_argument("--repeats", type=int, default=3, help="plans per state, the best one timed")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--problem", help=argparse.SUPPRESS)  # the worker's: see `problem`
    args = parser.parse_args(argv)
    if args.worker:
        import dough_cli

        print(json.dumps({**worker(args), "code": str(Path(dough_cli.__file__).parents[1])}))
        return 0

    import numpy as np

    args.problem = problem(args)  # read once, handed to every worker
    base = args.against.resolve() if args.against else baseline_worktree(args.baseline)
    sides = {"this checkout": ROOT, f"baseline {base.name}": base}
    rounds: dict[str, list[dict]] = {name: [] for name in sides}
    for _ in range(args.rounds):
        for name, code in sides.items():
            rounds[name].append(run_side(code, args))
    medians = {
        name: {p: float(np.median([np.median(r[p]) for r in runs])) for p in PLANNERS}
        for name, runs in rounds.items()
    }
    (new, base) = medians.values()
    print(f"model {args.model.name}, {args.states} states from its training data, H = {args.horizon}, "
          f"{args.rounds} rounds, best of {args.repeats} plans per state")  # fmt: skip
    for p in PLANNERS:
        ratio = new[p] / base[p]
        print(f"{p:>6} plan: this checkout {new[p]:.2f} ms, baseline {base[p]:.2f} ms -> {ratio:.2f}x")
    ratio = new["powell"] / base["powell"]
    verdict = "within" if ratio <= LIMIT else "ABOVE"
    print(f"Powell plan {ratio:.2f}x the baseline's: {verdict} the {LIMIT}x limit")
    first = [runs[0] for runs in rounds.values()]
    for (name, code), run in zip(sides.items(), first, strict=True):
        if Path(run["code"]) != code:
            raise SystemExit(f"error: {name} ran the dough_cli of {run['code']}, not of {code}")
    diff = np.array(first[0]["powell_objective"]) - np.array(first[1]["powell_objective"])
    print(
        f"Powell objective (m, higher is better), this checkout - baseline: median {np.median(diff):.2e}, "
        f"min {diff.min():.2e}, max {diff.max():.2e}; better on {(diff > 0).sum()}, worse on "
        f"{(diff < 0).sum()} of {diff.size} states"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
