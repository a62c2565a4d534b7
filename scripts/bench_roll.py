"""Time one roll on the simulator: physics + render (backend.execute) and perception (a Perceiver).

    .venv/bin/python scripts/bench_roll.py [--dough A] [--rolls 30] [--seed 0]
        [--substep-deg X] [--baseline-substep-deg Y]

Random actions as in `dough collect`, from a fresh ball; a new ball whenever the collect protocol
would restart. Rendering is timed on its own with a second `observe()` of the same state, so physics
is execute minus render. Perception carries the table plane over each ball's frames, as collect and
every MPC episode do; the same frames are also perceived with a plane fitted to each one alone (the
baseline). Prints the median and p90 per part, the total against the 20 ms target, and the
perception ratio against that baseline.

Then the same rolls (the recorded motions, from the same seeds) are replayed for the physics alone on
both paths of the press, the numpy reference and the compiled kernels (DOUGH_SIM_KERNEL), at X
degrees per sub-step (default: the configured max_rotation_per_substep_deg): median and p90 of the
physics time per roll and the ratio numpy / compiled. With --baseline-substep-deg Y the numpy path
also replays them at Y degrees, so "today's roll" (numpy at 30 deg) and a new default (compiled at
X) compare in one run. The first timed part runs on the path DOUGH_SIM_KERNEL picks (compiled
unless it says numpy). Not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from dough_cli.backends import make_backend
from dough_cli.backends.base import roll_motion
from dough_cli.backends.sim import kernels
from dough_cli.collect import exploration_policy
from dough_cli.config.collect import load_collect_config
from dough_cli.env.roll_env import EpisodeRules, episode_streams
from dough_cli.errors import DoughError
from dough_cli.perception.features import Perceiver, extract_state

TARGET_MS = 20.0


def with_substep(backend_cfg, degrees: float | None):
    """The sim backend config with `degrees` per sub-step (None: as configured)."""
    if degrees is None:
        return backend_cfg
    numerics = backend_cfg.numerics.model_copy(update={"max_rotation_per_substep_deg": degrees})
    return backend_cfg.model_copy(update={"numerics": numerics})


def replay_physics(cfg, backend_cfg, balls, path: str) -> np.ndarray:
    """Physics time (s) of each recorded roll, replayed on `path` ("numpy" or "compiled"): execute
    minus a second render of the same state, as in the main loop. balls: [(seed, [motion, ...])]."""
    times = []
    backend = make_backend(backend_cfg, cfg.dough, cfg.bounds, cfg.workspace)
    with kernels.kernel_path(path), backend:
        for seed, motions in balls:
            backend.reset(seed)
            for motion in motions:
                t0 = time.perf_counter()
                backend.execute(motion)
                t1 = time.perf_counter()
                backend.observe()
                times.append(max(t1 - t0 - (time.perf_counter() - t1), 0.0))
    return np.asarray(times)


def side_by_side(cfg, balls, substep: float, baseline: float | None) -> None:
    """Print the physics per roll on both paths (and the numpy baseline sub-step) and the ratios."""
    runs = [("numpy", substep), ("compiled", substep)]
    if baseline is not None:
        runs.append(("numpy", baseline))
    ms = {run: replay_physics(cfg, with_substep(cfg.backend, run[1]), balls, run[0]) * 1e3 for run in runs}
    print(f"physics per roll, the same {sum(len(m) for _, m in balls)} rolls replayed (ms)")
    print(f"{'path':<10}{'substep':>9}{'median':>9}{'p90':>9}")
    for (path, deg), values in ms.items():
        print(f"{path:<10}{deg:>8g}d{np.median(values):9.2f}{np.percentile(values, 90):9.2f}")
    fast = float(np.median(ms["compiled", substep]))
    print(f"numpy / compiled at {substep:g} deg: {np.median(ms['numpy', substep]) / fast:.2f}x (median)")
    if baseline is not None:
        print(
            f"numpy at {baseline:g} deg / compiled at {substep:g} deg: "
            f"{np.median(ms['numpy', baseline]) / fast:.2f}x (median)"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dough", default="A", help="dough name: configs/collect/<dough>.yaml (default A)")
    parser.add_argument("--rolls", type=int, default=30, help="rolls to time (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="session seed (default 0)")
    parser.add_argument("--configs", type=Path, default=Path("configs"), help="configs folder")
    parser.add_argument(
        "--substep-deg", type=float, default=None, help="degrees per sub-step (default: the configured)"
    )
    parser.add_argument(
        "--baseline-substep-deg", type=float, default=None, help="also replay the numpy path at this sub-step"
    )
    args = parser.parse_args(argv)

    cfg = load_collect_config(args.configs / "collect" / f"{args.dough}.yaml", configs_dir=args.configs)
    if cfg.backend.kind != "sim":
        parser.error(f"bench_roll times the simulator; the config's backend is {cfg.backend.kind!r}")
    substep = args.substep_deg or cfg.backend.numerics.max_rotation_per_substep_deg
    backend_cfg = with_substep(cfg.backend, substep)
    ready = kernels.warm_up()  # the compiled kernels' load (or compile) is not a roll's time
    balls: list[tuple[int, list]] = []  # (seed, motions) per ball, replayed for the side-by-side
    times: dict[str, list[float]] = {"physics": [], "render": [], "perception": [], "total": []}
    fit_each: list[float] = []  # the baseline: perception with a table fit of its own per frame
    # The environment's rules and seeding and the exploration policy, driven by hand so that
    # physics, rendering and perception can be timed apart.
    rules = EpisodeRules(
        cfg.bounds, cfg.workspace, max_steps=cfg.protocol.rolls_per_init, restart=cfg.protocol.restart
    )
    policy = exploration_policy(cfg)
    with make_backend(backend_cfg, cfg.dough, cfg.bounds, cfg.workspace) as backend:
        episode, state, lengths, rng = -1, None, [], None
        while len(times["total"]) < args.rolls:
            if state is None or rules.ending(state, len(lengths) - 1, lengths)[0]:
                episode += 1
                seed, rng = episode_streams(args.seed, episode)
                policy.reset(None, rng)
                perceive = Perceiver()
                state = perceive(backend.reset(seed))
                lengths = [state.l]
                balls.append((seed, []))
            action = policy.act(state)
            alpha = int(rng.choice((-1, 1)))
            motion = roll_motion(state, action, alpha, cfg.bounds, cfg.workspace)
            t0 = time.perf_counter()
            try:
                frame = backend.execute(motion)
            except DoughError:  # the roll would leave the workspace: start a new ball
                state = None
                continue
            t1 = time.perf_counter()
            balls[-1][1].append(motion)
            state = perceive(frame)
            t2 = time.perf_counter()
            backend.observe()
            t3 = time.perf_counter()
            extract_state(frame)
            fit_each.append(time.perf_counter() - t3)
            lengths.append(state.l)
            render = t3 - t2
            times["physics"].append(max(t1 - t0 - render, 0.0))
            times["render"].append(render)
            times["perception"].append(t2 - t1)
            times["total"].append(t2 - t0)

    print(
        f"dough {args.dough}: {args.rolls} rolls over {episode + 1} balls, {substep:g} deg per sub-step, "
        f"{kernels.kernel_mode()} press (kernels ready in {ready:.2f} s; times in ms)"
    )
    print(f"{'part':<11}{'median':>9}{'p90':>9}")
    for part, values in times.items():
        ms = np.asarray(values) * 1e3
        print(f"{part:<11}{np.median(ms):9.2f}{np.percentile(ms, 90):9.2f}")
    median = float(np.median(np.asarray(times["total"]) * 1e3))
    print(f"baseline: median total {median:.1f} ms / target {TARGET_MS:.0f} ms = {median / TARGET_MS:.2f}x")
    carried, fitted = np.median(times["perception"]) * 1e3, np.median(fit_each) * 1e3
    print(
        f"perception: {carried:.2f} ms with the plane carried over / {fitted:.2f} ms fitting a plane to "
        f"each frame = {carried / fitted:.2f}x"
    )
    side_by_side(cfg, balls, substep, args.baseline_substep_deg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
