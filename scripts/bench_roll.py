"""Time the simulator's roll in this tree against another commit's, the same rolls in the same run.

    .venv/bin/python scripts/bench_roll.py --against TREE [--rolls 30] [--rounds 3] [--dough A] [--seed 0]
        [--this-substep]

TREE is a checkout of the commit to compare with (`make bench` checks out a pinned one with `git
worktree` under build/bench/). Each tree's rolls run in a subprocess of this venv with PYTHONPATH at
that tree and its own configs, the two trees taking turns `--rounds` times so that a busy spell of
the machine falls on both. A subprocess plays the paper's random exploration from fresh balls (ell ~
U[w, ell_max], delta ~ U[delta_min, h - tip clearance], alpha = +-1, a new ball every 12 rolls or
when a roll would leave the workspace), through the backend and a Perceiver as `dough collect` does,
after one untimed ball that loads the compiled kernels. The render is timed on its own by a second
`observe()` of the same state, so physics is execute minus render. Prints the median and p90 of each
part per tree in ms, and the ratios this tree / TREE. With `--this-substep` both trees roll at this
tree's sub-step (its `max_rotation_per_substep_deg`), so that a TREE whose default is coarser does
the same number of presses a roll: the same work at the same resolution. Not a test: timings
depend on the machine.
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
PARTS = ("physics", "render", "perception", "total")
ROLLS_PER_BALL = 12
WORKER_TIMEOUT = 1800  # s one tree's rolls may take


def worker(args) -> int:
    """Time args.rolls rolls with whatever dough_cli is on the path; print the times as JSON."""
    try:  # before numpy loads: the kernels `dough` pins (a tree whose package pins on import has no cpu.py)
        from dough_cli.cpu import pin_kernels
    except ImportError:
        pass
    else:
        pin_kernels()
    import numpy as np

    import dough_cli
    from dough_cli.backends import make_backend
    from dough_cli.backends.base import roll_motion
    from dough_cli.config.collect import load_collect_config
    from dough_cli.errors import DoughError
    from dough_cli.perception.features import Perceiver
    from dough_cli.types import RollAction

    configs = Path(args.tree) / "configs"
    cfg = load_collect_config(configs / "collect" / f"{args.dough}.yaml", configs_dir=configs)
    if args.substep_deg is not None:
        cfg = cfg.model_copy(update={"backend": at_substep(cfg.backend, args.substep_deg)})
    bounds, rng = cfg.bounds, np.random.default_rng(args.seed)
    times: dict[str, list[float]] = {part: [] for part in PARTS}
    with make_backend(cfg.backend, cfg.dough, bounds, cfg.workspace) as backend:
        ball, state, rolls, timed = 0, None, 0, False
        while len(times["total"]) < args.rolls:
            if state is None or rolls == ROLLS_PER_BALL:
                timed = ball > 0  # the first ball loads the kernels
                ball, rolls = ball + 1, 0
                perceive = Perceiver()
                state = perceive(backend.reset(args.seed * 1000 + ball))
            top = max(state.h - bounds.tip_clearance, bounds.delta_min)
            action = RollAction(ell=rng.uniform(min(state.w, bounds.ell_max), bounds.ell_max),
                                delta=rng.uniform(bounds.delta_min, top))  # fmt: skip
            try:
                motion = roll_motion(state, action, int(rng.choice((-1, 1))), bounds, cfg.workspace)
                t0 = time.perf_counter()
                frame = backend.execute(motion)
            except DoughError:  # out of bounds, or the roll would leave the workspace: a new ball
                state = None
                continue
            t1 = time.perf_counter()
            state = perceive(frame)
            t2 = time.perf_counter()
            backend.observe()
            render = time.perf_counter() - t2
            rolls += 1
            if timed:
                for part, seconds in zip(PARTS, (t1 - t0 - render, render, t2 - t1, t2 - t0), strict=True):
                    times[part].append(seconds * 1e3)
    print(json.dumps({"package": dough_cli.__file__, **times}))
    return 0


def at_substep(backend, degrees: float):
    """The sim backend's config `backend` (either tree's) with `degrees` of turn per sub-step."""
    numerics = backend.numerics.model_copy(update={"max_rotation_per_substep_deg": degrees})
    return backend.model_copy(update={"numerics": numerics})


def this_substep() -> float:
    """This tree's default turn per sub-step (degrees)."""
    from dough_cli.config.sim import SimNumerics

    return SimNumerics().max_rotation_per_substep_deg


def run_tree(tree: Path, args) -> dict[str, list[float]]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--tree", str(tree),
           "--rolls", str(args.rolls), "--dough", args.dough, "--seed", str(args.seed)]  # fmt: skip
    if args.substep_deg is not None:
        cmd += ["--substep-deg", repr(args.substep_deg)]
    try:
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=WORKER_TIMEOUT)
    except subprocess.TimeoutExpired:
        sys.exit(f"bench_roll: the rolls in {tree} took over {WORKER_TIMEOUT} s")
    if out.returncode != 0:
        sys.exit(f"bench_roll: the rolls in {tree} failed:\n{out.stderr[-3000:]}")
    times = json.loads(out.stdout.strip().splitlines()[-1])
    package = Path(times.pop("package"))
    if not package.is_relative_to(tree):
        sys.exit(f"bench_roll: PYTHONPATH={tree} ran the package in {package.parent}")
    return times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", type=Path, help="the other tree (a checkout of another commit)")
    parser.add_argument("--rolls", type=int, default=30, help="timed rolls per tree and round (default 30)")
    parser.add_argument("--rounds", type=int, default=3, help="turns each tree takes (default 3)")
    parser.add_argument("--dough", default="A", help="dough name: configs/collect/<dough>.yaml (default A)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the balls and the actions (default 0)")
    parser.add_argument(
        "--this-substep", action="store_true", help="both trees at this tree's turn per sub-step"
    )
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--tree", type=Path, default=ROOT, help=argparse.SUPPRESS)
    parser.add_argument("--substep-deg", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker(args)
    if args.this_substep:
        args.substep_deg = this_substep()
    if args.against is None or not (args.against / "dough_cli").is_dir():
        parser.error("--against needs a checkout of dough (a folder with dough_cli/ in it)")
    import numpy as np

    trees = {"this tree": ROOT, str(args.against): args.against.resolve()}
    ms: dict[str, dict[str, list[float]]] = {name: {part: [] for part in PARTS} for name in trees}
    for _ in range(args.rounds):
        for name, tree in trees.items():
            for part, values in run_tree(tree, args).items():
                ms[name][part] += values
    rolls = len(ms["this tree"]["total"])
    at = "" if args.substep_deg is None else f", both at {args.substep_deg:g} degrees per sub-step"
    print(f"dough {args.dough}: {rolls} rolls per tree ({args.rounds} rounds, alternating{at}), ms per roll")
    print(f"{'tree':<32}" + "".join(f"{part:>11}{'p90':>8}" for part in PARTS))
    for name, parts in ms.items():
        cells = "".join(f"{np.median(v):11.2f}{np.percentile(v, 90):8.2f}" for v in parts.values())
        print(f"{name[-32:]:<32}{cells}")
    this, other = ms["this tree"], ms[str(args.against)]
    ratios = ", ".join(f"{part} {np.median(this[part]) / np.median(other[part]):.2f}x" for part in PARTS)
    print(f"this tree / {args.against}: {ratios} (medians)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
