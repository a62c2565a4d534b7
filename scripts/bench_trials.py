"""Steps per CPU-second of `make figures`' trials, this checkout against a pinned commit's, in one run.

    .venv/bin/python scripts/bench_trials.py --against build/bench/ef4e07e [--trials 1]
        [--experiments fig2_planners fig3a_fixed_vs_iterative fig3b_stiffness_init] [--this-substep]

Each tree runs the trials of the experiments that `make figures` runs, `--trials` per condition and
goal (the first ones of the files' own seeds), in a process of its own with PYTHONPATH at that tree,
its own configs and data (the models each tree's `make figures` trained), and this checkout's pinned
numpy and OpenBLAS kernels; one untimed trial of each planner and model first loads the compiled
kernels and the models. A trial is timed by the process's CPU clock around the tree's own
`run_trial` (one BLAS thread, as every executor runs it): the simulator, rendering, perception,
planning and refits, as a trial of `dough compare` spends them. The two trees' doughs were
identified apart, so the step mix differs too: it is printed beside the CPU-ms per step of each
planner. With `--this-substep` both trees' simulators turn the log at this tree's sub-step (as
bench_roll's). Not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

from bench_roll import at_substep, this_substep

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ("fig2_planners", "fig3a_fixed_vs_iterative", "fig3b_stiffness_init")


def worker(args: argparse.Namespace) -> dict:
    """Run and time the trials with the dough_cli found first on sys.path; only names both trees
    have are used."""
    from dough_cli.config.experiments import load_experiment
    from dough_cli.experiments.plan import plan_trials, resolve_conditions
    from dough_cli.experiments.runner import run_trial

    tree = Path.cwd()
    specs = []
    for name in args.experiments:
        path = tree / "configs" / "experiments" / f"{name}.yaml"
        cfg = load_experiment(path, configs_dir=tree / "configs")
        conditions = resolve_conditions(
            cfg, source=str(path), configs_dir=tree / "configs", data_root=tree / "data"
        )
        specs += plan_trials(cfg, conditions, tree / "data", args.trials)
    if args.substep_deg is not None:
        specs = [replace(spec, backend=at_substep(spec.backend, args.substep_deg)) for spec in specs]
    # One untimed trial of each planner and model first: it loads (or compiles) the planner's
    # kernels and the model before the clock starts, as a long `dough compare` has them loaded.
    warmed = set()
    for spec in specs:
        group = (spec.roll.planner.kind, spec.model)
        if group not in warmed:
            warmed.add(group)
            run_trial(spec)
    steps: dict[str, int] = defaultdict(int)
    cpu: dict[str, float] = defaultdict(float)
    for spec in specs:
        t0 = time.process_time()
        result = run_trial(spec)
        cpu[spec.roll.planner.kind] += time.process_time() - t0
        steps[spec.roll.planner.kind] += len(result.steps)
    import dough_cli

    code = str(Path(dough_cli.__file__).resolve().parents[1])
    return {"trials": len(specs), "steps": dict(steps), "cpu_s": dict(cpu), "code": code}


def run_side(tree: Path, args: argparse.Namespace) -> dict:
    from dough_cli.cpu import pinned_variables

    env = {**os.environ, **pinned_variables(), "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--trials", str(args.trials),
           "--experiments", *args.experiments]  # fmt: skip
    if args.substep_deg is not None:
        cmd += ["--substep-deg", repr(args.substep_deg)]
    try:
        done = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, timeout=args.timeout)
    except subprocess.TimeoutExpired:
        raise SystemExit(f"error: the trials of {tree} took over --timeout {args.timeout:g} s") from None
    if done.returncode != 0:
        raise SystemExit(f"error: the trials failed on {tree}:\n{done.stderr[-3000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(out["code"]) != tree:
        raise SystemExit(f"error: the trials of {tree} ran the dough_cli of {out['code']}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", type=Path, help="the baseline's checkout (required)")
    parser.add_argument("--trials", type=int, default=1, help="trials per condition and goal (default 1)")
    parser.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS), help="experiment names")
    parser.add_argument("--timeout", type=float, default=3600.0, help="s a side may take (default 3600)")
    parser.add_argument(
        "--this-substep", action="store_true", help="both trees at this tree's turn per sub-step"
    )
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--substep-deg", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args)))
        return 0
    if args.this_substep:
        args.substep_deg = this_substep()
    if args.against is None:
        parser.error("--against TREE is required: the baseline's checkout (as make bench makes it)")
    sides = {
        "this checkout": run_side(ROOT, args),
        f"baseline {args.against.name}": run_side(args.against.resolve(), args),
    }
    at = "" if args.substep_deg is None else f", both at {args.substep_deg:g} degrees per sub-step"
    names = ", ".join(args.experiments)
    print(f"{names}: {args.trials} trial(s) per condition and goal, CPU time per tree{at}")
    planners = sorted({p for s in sides.values() for p in s["steps"]})
    for name, s in sides.items():
        total_steps, total_cpu = sum(s["steps"].values()), sum(s["cpu_s"].values())
        per_step = {p: 1e3 * s["cpu_s"].get(p, 0.0) / max(s["steps"].get(p, 0), 1) for p in planners}
        mix = ", ".join(f"{p} {s['steps'].get(p, 0)} steps at {per_step[p]:.1f} ms" for p in planners)
        print(f"{name:>20}: {s['trials']} trials, {total_steps} steps in {total_cpu:.1f} CPU-s = "
              f"{total_steps / total_cpu:.1f} steps per CPU-s ({mix})")  # fmt: skip
    new, base = (sum(s["steps"].values()) / sum(s["cpu_s"].values()) for s in sides.values())
    print(f"steps per CPU-second: this checkout {new / base:.2f}x the baseline's")
    return 0


if __name__ == "__main__":
    sys.exit(main())
