"""Time one roll on the simulator: physics + render (backend.execute) and perception (a Perceiver).

    .venv/bin/python scripts/bench_roll.py [--dough A] [--rolls 30] [--seed 0]

Random actions as in `dough collect`, from a fresh ball; a new ball whenever the collect protocol
would restart. Rendering is timed on its own with a second `observe()` of the same state, so physics
is execute minus render. Perception carries the table plane over each ball's frames, as collect and
every MPC episode do; the same frames are also perceived with a plane fitted to each one alone (the
baseline). Prints the median and p90 per part, the total against the 20 ms target, and the
perception ratio against that baseline. Not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from dough_cli.backends import make_backend
from dough_cli.backends.base import roll_motion
from dough_cli.collect import exploration_policy
from dough_cli.config.collect import load_collect_config
from dough_cli.env.roll_env import EpisodeRules, episode_streams
from dough_cli.errors import DoughError
from dough_cli.perception.features import Perceiver, extract_state

TARGET_MS = 20.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dough", default="A", help="dough name: configs/collect/<dough>.yaml (default A)")
    parser.add_argument("--rolls", type=int, default=30, help="rolls to time (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="session seed (default 0)")
    parser.add_argument("--configs", type=Path, default=Path("configs"), help="configs folder")
    args = parser.parse_args(argv)

    cfg = load_collect_config(args.configs / "collect" / f"{args.dough}.yaml", configs_dir=args.configs)
    times: dict[str, list[float]] = {"physics": [], "render": [], "perception": [], "total": []}
    fit_each: list[float] = []  # the baseline: perception with a table fit of its own per frame
    # The environment's rules and seeding and the exploration policy, driven by hand so that
    # physics, rendering and perception can be timed apart.
    rules = EpisodeRules(
        cfg.bounds, cfg.workspace, max_steps=cfg.protocol.rolls_per_init, restart=cfg.protocol.restart
    )
    policy = exploration_policy(cfg)
    with make_backend(cfg.backend, cfg.dough, cfg.bounds, cfg.workspace) as backend:
        episode, state, lengths, rng = -1, None, [], None
        while len(times["total"]) < args.rolls:
            if state is None or rules.ending(state, len(lengths) - 1, lengths)[0]:
                episode += 1
                seed, rng = episode_streams(args.seed, episode)
                policy.reset(None, rng)
                perceive = Perceiver()
                state = perceive(backend.reset(seed))
                lengths = [state.l]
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

    print(f"dough {args.dough}: {args.rolls} rolls over {episode + 1} balls (times in ms)")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
