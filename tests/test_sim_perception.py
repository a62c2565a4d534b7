"""Perception on the simulator's own frames against its ground truth: within 3 mm on average."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dough_cli.backends import make_backend
from dough_cli.backends.base import roll_motion, state_bounds
from dough_cli.config import ActionBounds, DoughConfig, SimBackendConfig, WorkspaceConfig, load_config
from dough_cli.perception.features import extract_state
from dough_cli.types import RollAction

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
MM = 1e-3


def _errors(dough: str, seeds: range, rolls: int) -> np.ndarray:
    """(perceived - true) l, w, h (m) after each of `rolls` random rolls from fresh balls."""
    bounds, ws = ActionBounds(), WorkspaceConfig()
    cfg = load_config(DoughConfig, CONFIGS / "doughs" / f"{dough}.yaml")
    errs = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        with make_backend(SimBackendConfig(), cfg, bounds, ws) as sim:
            frame = sim.reset(seed)
            for _ in range(rolls):
                seen, truth = extract_state(frame), sim.ground_truth()
                errs.append(seen.lwh - truth.lwh)
                box = state_bounds(seen, bounds)
                if not box.feasible:
                    break
                action = RollAction(
                    rng.uniform(box.ell_lo, box.ell_hi), rng.uniform(box.delta_lo, box.delta_hi)
                )
                frame = sim.execute(roll_motion(seen, action, int(rng.choice((-1, 1))), bounds, ws))
    return np.array(errs)


def test_simulator_frames_match_the_ground_truth():
    errs = np.concatenate([_errors("A", range(3), 8), _errors("C", range(3), 8)])
    mean_abs = np.abs(errs).mean(axis=0)
    # The 15 degree camera tilt hides the far end of a log and its steep flanks: perception reads
    # short by ~2 mm on average, and up to ~6 mm on the worst frames (docs/simulator.md).
    assert (mean_abs < 3 * MM).all(), f"mean |error| l, w, h = {np.round(mean_abs / MM, 2)} mm"
    assert np.abs(errs).max() < 7 * MM, f"worst error {np.abs(errs).max() / MM:.2f} mm"
    assert np.abs(errs[:, 2]).max() < 3 * MM  # the height is seen directly
