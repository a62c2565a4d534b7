"""How close a rolled log can come to each of Fig. 2's goals at all: the goal is a uniform cylinder
of the dough's volume ([l, w, h] with w = h its diameter, `dough_cli.geometry.goal_state`), but a
rolled log has rounded ends. For a capsule (a cylinder with hemispherical ends) of the same volume,
this prints the distance to the goal at the goal's own length and the smallest distance over every
length, and the lengths within epsilon (configs/roll/default.yaml). Not a test: prints a markdown table.

    .venv/bin/python scripts/goal_geometry.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from dough_cli.config import DoughConfig, RollConfig, load_config
from dough_cli.config.paper import load_paper
from dough_cli.geometry import goal_state
from dough_cli.units import METRES_PER

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def capsule_diameter(volume: float, length: float) -> float:
    """Diameter (m) of the capsule of `volume` (m^3) and overall `length` (m)."""
    def excess(r: float) -> float:
        return math.pi * r * r * (length - 2 * r) + 4 / 3 * math.pi * r**3 - volume

    return 2 * brentq(excess, 1e-6, length / 2)


def main() -> None:
    dough = load_config(DoughConfig, CONFIGS / "doughs" / "A.yaml")
    epsilon = load_config(RollConfig, CONFIGS / "roll" / "default.yaml").epsilon
    inch = METRES_PER["in"]
    print(f"dough A, {dough.volume_m3 * 1e6:.1f} cm^3; epsilon {epsilon * 1e3:.2f} mm\n")
    print("| goal (in) | goal diameter (mm) | capsule at the goal's length: distance (mm) | "
          "closest capsule: distance (mm) | at l (mm) | l within epsilon (mm) |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for goal_in in load_paper(CONFIGS).experiments["fig2_planners"].goals_in:
        g = goal_state(goal_in * inch, dough.volume_m3)
        goal = np.array([g.l, g.w, g.h])
        shortest = dough.ball_diameter_m + 1e-4  # a capsule is at least its sphere
        lengths = goal[0] + np.arange(-0.01, 0.02, 1e-5)
        lengths = lengths[lengths > shortest]
        dist = [math.dist((L, d, d), goal) for L in lengths for d in [capsule_diameter(dough.volume_m3, L)]]
        best, at_goal = int(np.argmin(dist)), int(np.argmin(np.abs(lengths - goal[0])))
        inside = lengths[np.asarray(dist) < epsilon]
        window = f"{inside.min() * 1e3:.1f} to {inside.max() * 1e3:.1f}" if inside.size else "none"
        print(f"| {goal_in:g} | {goal[1] * 1e3:.1f} | {dist[at_goal] * 1e3:.2f} | {dist[best] * 1e3:.2f} | "
              f"{lengths[best] * 1e3:.1f} | {window} |")  # fmt: skip


if __name__ == "__main__":
    main()
