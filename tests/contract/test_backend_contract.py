"""What every backend promises the loop (the sim and the replay of a recorded sim session; the
hardware backend joins `make` when it exists):

- reset(seed) is deterministic, and the seed matters;
- execute returns a new frame, later on the backend's clock, and observe() afterwards sees the
  dough as execute left it;
- an action outside the bounds of the motion's state raises ActionError before anything moves: the
  world, and what the camera sees next, are as if it had never been asked;
- close is idempotent, the context manager closes, and a closed backend refuses work (an
  OutOfOrderError, not an ActionError: no action was at fault).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from dough_cli.backends import Backend, make_backend
from dough_cli.backends.base import roll_motion
from dough_cli.backends.replay import ReplayBackend
from dough_cli.collect import collect
from dough_cli.config.backend import ReplayBackendConfig, SimBackendConfig
from dough_cli.config.base import load_config
from dough_cli.config.collect import load_collect_config
from dough_cli.config.dough import DoughConfig
from dough_cli.config.rig import ActionBounds, WorkspaceConfig
from dough_cli.errors import ActionError, OutOfOrderError
from dough_cli.perception.features import extract_state
from dough_cli.types import DepthFrame, RollAction, RollMotion

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
BOUNDS = load_config(ActionBounds, CONFIGS / "actions.yaml")
WORKSPACE = load_config(WorkspaceConfig, CONFIGS / "workspace.yaml")


DOUGH = load_config(DoughConfig, CONFIGS / "doughs" / "A.yaml")


def sim() -> Backend:
    return make_backend(SimBackendConfig(), DOUGH, BOUNDS, WORKSPACE)


@pytest.fixture(scope="session")
def recorded_session(tmp_path_factory) -> Path:
    """A short sim session with every frame kept: what the replay backend plays back."""
    cfg = load_collect_config(
        CONFIGS / "collect" / "A.yaml",
        configs_dir=CONFIGS,
        overrides=["protocol.initialisations=2", "protocol.rolls_per_init=3", "frames.every=1"],
    )
    return collect(cfg, data_root=tmp_path_factory.mktemp("replay"), session="rec", resume=False).directory


@pytest.fixture(params=["sim", "replay"])
def make(request, recorded_session) -> Callable[[], Backend]:
    if request.param == "sim":
        return sim
    cfg = ReplayBackendConfig(session=recorded_session)
    return lambda: make_backend(cfg, DOUGH, BOUNDS, WORKSPACE)


def same_frame(a: DepthFrame, b: DepthFrame) -> bool:
    return (
        np.array_equal(a.depth, b.depth)
        and a.depth_scale == b.depth_scale
        and a.intrinsics == b.intrinsics
        and np.array_equal(a.world_from_camera, b.world_from_camera)
        and a.timestamp == b.timestamp
    )


def check_frame(frame: DepthFrame) -> None:
    k = frame.intrinsics
    assert isinstance(frame, DepthFrame) and frame.depth.dtype == np.uint16
    assert frame.depth.shape == (k.height, k.width) and frame.world_from_camera.shape == (4, 4)
    assert (frame.depth > 0).mean() > 0.5  # mostly valid pixels


def test_reset_with_a_seed_is_deterministic(make):
    with make() as one, make() as two:
        first, again = one.reset(11), two.reset(11)
        check_frame(first)
        assert same_frame(first, again)
        assert same_frame(one.execute(in_bounds(one, first)), two.execute(in_bounds(two, again)))
        assert not np.array_equal(one.reset(12).depth, first.depth)


def in_bounds(backend: Backend, frame: DepthFrame, alpha: int = 1) -> RollMotion:
    """A roll the backend can answer: in the bounds of the state, and for a recording the one it
    recorded (it can answer no other)."""
    state = extract_state(frame)
    if isinstance(backend, ReplayBackend):
        ell, delta, _ = backend.recorded_action()
        action = RollAction(ell, delta)
    else:
        action = RollAction(ell=(state.w + BOUNDS.ell_max) / 2, delta=min(0.6 * state.h, state.h - 1e-4))
    return roll_motion(state, action, alpha, BOUNDS, WORKSPACE)


def test_execute_returns_a_new_frame(make):
    with make() as backend:
        before = backend.reset(3)
        truth = backend.ground_truth() if hasattr(backend, "ground_truth") else None
        after = backend.execute(in_bounds(backend, before))
        check_frame(after)
        assert after is not before and after.timestamp > before.timestamp
        assert not np.array_equal(after.depth, before.depth)
        if truth is not None:  # the dough itself changed, not only the camera noise
            assert backend.ground_truth() != truth


def test_observe_after_execute_sees_the_dough_as_execute_left_it(make):
    with make() as backend:
        before = backend.reset(3)
        after = backend.execute(in_bounds(backend, before))
        seen = backend.observe()
        check_frame(seen)
        assert seen.timestamp == after.timestamp  # no time passes by looking
        rolled, looked = extract_state(after), extract_state(seen)
        # The same dough, through camera noise at most (l and w are read at the dough's steep edges,
        # to about 1.5 mm frame to frame; h, a maximum, to ~0.4 mm), while the roll moved it by more.
        np.testing.assert_allclose(looked.lwh, rolled.lwh, atol=2e-3)
        assert np.abs(rolled.lwh - extract_state(before).lwh).max() > 3e-3


OUT_OF_BOUNDS = {
    "ell below w": lambda s: RollAction(ell=0.5 * s.w, delta=0.5 * s.h),
    "ell above ell_max": lambda s: RollAction(ell=BOUNDS.ell_max + 0.01, delta=0.5 * s.h),
    "delta below delta_min": lambda s: RollAction(
        ell=(s.w + BOUNDS.ell_max) / 2, delta=0.5 * BOUNDS.delta_min
    ),
    "delta above h": lambda s: RollAction(ell=(s.w + BOUNDS.ell_max) / 2, delta=s.h + 0.005),
    "fingertips within the tip clearance": lambda s: RollAction(
        ell=(s.w + BOUNDS.ell_max) / 2, delta=s.h - 0.5 * BOUNDS.tip_clearance
    ),
}


@pytest.mark.parametrize("case", sorted(OUT_OF_BOUNDS))
def test_an_action_outside_the_bounds_is_refused_before_anything_moves(make, case):
    with make() as asked, make() as untouched:
        frame = asked.reset(5)
        untouched.reset(5)
        state = extract_state(frame)
        action = OUT_OF_BOUNDS[case](state)
        z_tip = WORKSPACE.table_z + state.h - action.delta
        motion = RollMotion(action, state, state.x_h, state.y_h, z_tip, alpha=1)
        with pytest.raises(ActionError):
            asked.execute(motion)
        if hasattr(asked, "ground_truth"):
            assert asked.ground_truth() == untouched.ground_truth()
        assert same_frame(asked.observe(), untouched.observe())  # nothing moved, no noise was drawn


def test_close_is_idempotent_and_the_context_manager_closes(make):
    backend = make()
    backend.reset(1)
    backend.close()
    backend.close()
    with make() as inside:
        assert inside.reset(1) is not None
    for closed in (backend, inside):
        with pytest.raises(OutOfOrderError):
            closed.observe()
        with pytest.raises(OutOfOrderError):
            closed.reset(1)


def test_a_backend_not_reset_yet_says_so(make):
    with make() as fresh, pytest.raises(OutOfOrderError, match="reset"):
        fresh.observe()
