"""Does one roll's answer depend on the resolution, over many random starts? The convergence
measurement behind docs/simulator.md, "Discretisation", with its sampling error.

    .venv/bin/python scripts/ensemble_study.py [SECTION ...] [--starts 64] [--angles 48] [--slices N]
        [--degs 30,15,...] [--at 7.5,3.75]

SECTION is any of: substep resolution phase guards (default: all). Not a test: prints markdown tables.

convergence_study.py's `operator` protocol sums one roll from each of 12 fixed starts, and a few deep
presses carry most of that sum, so one roll that moves decides the figure. This study draws many
starts instead: hand-rolled balls (seeds 1000, 1002, ...) and round logs of 50-180 mm, half of them
with a 2-8 mm flat, each turned to a random roll angle (so a round log's answer also shows how much
the polygon's phase matters), each rolled once with its own pre-drawn action (a fixed fraction of
its state's range, as convergence_study draws them). The figure of merit is the mean gain of l; two
resolutions are compared start by start, and the interval is a 90 % bootstrap over the starts of
the ratio of the two sums. Every variant is a change of the sim config's numerics (SimNumerics).
"""

from __future__ import annotations

from dough_cli.cpu import pin_kernels

pin_kernels()  # before numpy loads: the same kernels as the `dough` command (dough_cli/cpu.py)

import argparse
import math
import sys
import time

import numpy as np
from convergence_study import roll_each
from sim_study import World, table, world

from dough_cli.backends.sim import physics, warm
from dough_cli.backends.sim.physics import DoughLog

SECTIONS = ("substep", "resolution", "phase", "guards")
DEGS = (30.0, 15.0, 7.5, 3.75, 1.875, 0.9375, 0.46875, 0.234375)


def random_starts(w: World, dough: str, numerics: dict, n: int) -> tuple[list[DoughLog], object]:
    """n start states that every resolution builds alike (the same draws), and the config."""
    cfg = w.with_(numerics=numerics)
    d = w.dough(dough)
    rng = np.random.default_rng(777)
    logs = []
    for j in range(n):
        if j % 2 == 0:
            shape_rng = np.random.default_rng(1000 + j)
            log = DoughLog(d, cfg.band, cfg.numerics, shape_rng, cfg.variation.initial_shape_std)
        else:
            length = float(rng.uniform(0.05, 0.18))
            flat = float(rng.choice([0.0, rng.uniform(0.002, 0.008)]))
            log = physics.cylinder_log(d, cfg.band, cfg.numerics, length, flat)
        log.theta = float(rng.uniform(0.0, 2.0 * math.pi))
        logs.append(log)
    return logs, cfg


def one_roll_gains(w: World, dough: str, numerics: dict, n: int) -> tuple[np.ndarray, float]:
    """Gain of l (m) of one roll from each of n random starts, shape (n,), and the CPU ms per roll."""
    return roll_each(w, *random_starts(w, dough, numerics, n))


def grid(args, **numerics) -> dict:
    """The numerics of a variant: the study's angles and slices, and `numerics` on top."""
    return {"n_angles": args.angles, "n_slices": args.slices, **numerics}


def resolution_of(args) -> str:
    return f"{args.angles} angles, {args.slices} slices"


def paired_change(x: np.ndarray, y: np.ndarray, draws: int = 2000, digits: int = 1) -> str:
    """x's sum against y's (the same starts), with a 90 % bootstrap interval over the starts."""
    rng = np.random.default_rng(0)
    pick = rng.integers(0, x.size, (draws, x.size))
    boot = x[pick].sum(axis=1) / y[pick].sum(axis=1) - 1.0
    low, high = np.percentile(boot, [5, 95]) * 100
    return f"{(x.sum() / y.sum() - 1) * 100:+.{digits}f} % ({low:+.{digits}f} to {high:+.{digits}f})"


def substep(w: World, args) -> None:
    print(f"## One roll from {args.starts} random starts, by sub-step, {resolution_of(args)}\n")
    print("Mean gain of l (mm); against half the step: the change of the sum, 90 % interval.\n")
    results = {d: [one_roll_gains(w, d, grid(args, max_rotation_per_substep_deg=g),
                                  args.starts) for g in args.degs]
               for d in ("A", "C")}  # fmt: skip
    rows = []
    for i, deg in enumerate(args.degs):
        row = [f"{deg:g}"]
        for d in ("A", "C"):
            gains, ms = results[d][i]
            half = paired_change(gains, results[d][i + 1][0]) if i + 1 < len(args.degs) else ""
            row += [f"{gains.mean() * 1e3:.3f}", half, f"{ms:.0f}"]
        rows.append(row)
    table(["deg per sub-step", "A: gain (mm)", "A: against half the step", "A: CPU ms/roll",
           "C: gain (mm)", "C: against half the step", "C: CPU ms/roll"], rows)  # fmt: skip


def resolution(w: World, args) -> None:
    """Angles and slices doubled at each of the steps args.at."""
    slices = args.slices
    print(f"## Angles and slices doubled, one roll from {args.starts} random starts\n")
    rows = []
    for deg in args.at:
        base = grid(args, max_rotation_per_substep_deg=deg)
        for d in ("A", "C"):
            ref, ms = one_roll_gains(w, d, base, args.starts)
            row = [f"{deg:g}", d, f"{ref.mean() * 1e3:.3f}", f"{ms:.0f}"]
            for change in ({"n_angles": 2 * args.angles}, {"n_slices": 2 * slices}):
                row.append(paired_change(one_roll_gains(w, d, {**base, **change}, args.starts)[0], ref))
            rows.append(row)
    table(["deg per sub-step", "dough", f"gain (mm), {args.angles} angles, {slices} slices",
           "CPU ms/roll", f"{2 * args.angles} angles", f"{2 * slices} slices"], rows)  # fmt: skip


def phase(w: World, args) -> None:
    """One deep roll of a round 90 mm C log (ell 60 mm, fingertips at 0.26 h, 1.875 deg per
    sub-step) with the polygon turned by eighths of its angular step: a round log is the same log at
    every phase, so the spread of its gain is the discretisation's. And the membrane radius along
    the roll: how often its change flips sign from one sub-step to the next."""
    print("## A round 90 mm C log, one roll, by the phase of the polygon\n")
    gains, flips, swings, radius_all, chord_all = [], [], [], [], []
    for eighth in range(8):
        cfg = w.with_(numerics=grid(args, max_rotation_per_substep_deg=1.875))
        log = physics.cylinder_log(w.dough("C"), cfg.band, cfg.numerics, 0.09)
        log.theta = eighth / 8 * 2 * math.pi / args.angles
        _, _, height, s_h, _ = log.local_state()
        radii, chords = [], []
        press = log.press

        def recording(*a, _press=press, _log=log, _radii=radii, _chords=chords, **k):
            contact = _press(*a, **k)
            _radii.append(_log.band_radius)
            _chords.append(contact.chord.max() if contact is not None else 0.0)
            return contact

        log.press = recording
        l0 = log.length
        log.roll(s_h, 0.26 * height, 0.06, 1, cfg.press_speed, cfg.roll_speed)
        gains.append(log.length - l0)
        change = np.diff(np.array(radii[1:]))
        flips.append(np.mean(np.sign(change[1:]) * np.sign(change[:-1]) < 0))
        swings.append(np.median(np.abs(change) / np.array(radii[1:-1])))
        radius_all += radii[1:]
        chord_all += chords[1:]
    gains = np.array(gains) * 1e3
    r10, r90 = np.percentile(radius_all, [10, 90]) * 1e3
    c10, c90 = np.percentile(chord_all, [10, 90]) * 1e3
    row = [f"{gains.min():.2f} to {gains.max():.2f}", f"{gains.mean():.2f}",
           f"{np.mean(flips) * 100:.0f} %", f"{np.mean(swings) * 100:.1f} %",
           f"{r10:.1f} to {r90:.1f}", f"{c10:.1f} to {c90:.1f}"]  # fmt: skip
    print(f"(The log is {2 * math.sqrt(w.dough('C').volume_m3 / (math.pi * 0.09)) * 1e3:.1f} mm across.)\n")
    table(["gain of l over 8 phases (mm)", "mean (mm)", "sub-steps whose change of R flips sign",
           "median change of R per sub-step", "R, 10th to 90th percentile (mm)",
           "widest contact chord, 10th to 90th percentile (mm)"], [row])  # fmt: skip


GUARD_CASES = (
    ("no cap on the section cut per sub-step (max_cut_share 1)", {"max_cut_share": 1.0}),
    ("min_radius 2e-6 m (not 2e-5)", {"min_radius": 2e-6}),
    ("min_squeeze 0.002 (not 0.02)", {"min_squeeze": 0.002}),
    ("membrane radius cap 100 R0 (not 10)", {"radius_cap": 100.0}),
    ("wall slope 1e4 (not 1e3)", {"wall_slope": 1e4}),
    ("plastic_min 1e-8 m (not 1e-7)", {"plastic_min": 1e-8}),
)


def guards(w: World, args) -> None:
    """Each numerical guard switched off or made 10x weaker, at each step of args.at and
    args.angles: the change of the sum against the guards as configured."""
    print(f"## Numerical guards, one roll from {args.starts} random starts, {resolution_of(args)}\n")
    rows = []
    for deg in args.at:
        numerics = grid(args, max_rotation_per_substep_deg=deg)
        ref = {d: one_roll_gains(w, d, numerics, args.starts)[0] for d in ("A", "C")}
        for label, guard in GUARD_CASES:
            row = [label, f"{deg:g}"]
            for d in ("A", "C"):
                gains = one_roll_gains(w, d, {**numerics, **guard}, args.starts)[0]
                row.append(paired_change(gains, ref[d], digits=3))
            rows.append(row)
    table(["guard", "deg per sub-step", "A: against the configured", "C: against the configured"], rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sections", nargs="*", metavar="SECTION", help=f"any of {', '.join(SECTIONS)}")
    parser.add_argument("--starts", type=int, default=64, help="random starts per dough (default 64)")
    parser.add_argument("--angles", type=int, default=48, help="polar angles of a section (default 48)")
    parser.add_argument("--slices", type=int, help="slices along the log (default: the configured number)")
    parser.add_argument(
        "--degs", default=",".join(f"{d:g}" for d in DEGS), help="sub-steps (deg) for `substep`"
    )
    parser.add_argument(
        "--at", default="7.5,3.75", help="sub-steps (deg) for `resolution` (default 7.5,3.75)"
    )
    args = parser.parse_args(argv)
    args.degs = [float(x) for x in args.degs.split(",")]
    args.at = [float(x) for x in args.at.split(",")]
    unknown = set(args.sections) - set(SECTIONS)
    if unknown:
        parser.error(f"unknown section(s) {sorted(unknown)}")
    w = world()
    args.slices = args.slices or w.sim.numerics.n_slices
    warm.warm_up()  # loaded before the clock starts, so the first CPU ms/roll is a roll's
    for name in args.sections or SECTIONS:
        t0 = time.perf_counter()
        {"substep": substep, "resolution": resolution, "phase": phase, "guards": guards}[name](w, args)
        print(f"[{name}: {time.perf_counter() - t0:.0f} s]", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
