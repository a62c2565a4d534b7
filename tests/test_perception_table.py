"""The table plane carried over the frames of an episode, and the depth limit that finds the dough."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import tiny_collect_config

from dough_cli.backends import make_backend
from dough_cli.backends.base import roll_motion
from dough_cli.collect import exploration_policy
from dough_cli.config import CameraConfig
from dough_cli.perception import features as pf
from dough_cli.perception.params import DEFAULT_PARAMS
from dough_cli.perception.table import plane_still_fits

MM = 0.001


@pytest.fixture(scope="module")
def episode_frames():
    """The frames of one sim episode of dough A: a fresh ball, then five random rolls."""
    cfg = tiny_collect_config()
    rng = np.random.default_rng(3)
    policy = exploration_policy(cfg)
    policy.reset(None, rng)
    with make_backend(cfg.backend, cfg.dough, cfg.bounds, cfg.workspace) as sim:
        frames = [sim.reset(11)]
        for _ in range(5):
            state = pf.extract_state(frames[-1])
            action, alpha = policy.act(state), int(rng.choice((-1, 1)))
            frames.append(sim.execute(roll_motion(state, action, alpha, cfg.bounds, cfg.workspace)))
    return frames


def test_a_perceiver_fits_the_table_once_and_measures_as_a_fit_per_frame_does(episode_frames):
    perceiver = pf.Perceiver()
    seen = [perceiver.features(frame) for frame in episode_frames]
    assert all(f.plane is seen[0].plane for f in seen)
    for frame, carried in zip(episode_frames, seen, strict=True):
        fitted = pf.extract_state(frame)
        # The plane of another frame of the same table moves h by the plane's own fit noise.
        np.testing.assert_allclose(carried.state.lwh, fitted.lwh, atol=0.05 * MM)
    again = pf.Perceiver()
    assert [again(frame) for frame in episode_frames] == [f.state for f in seen]


def _raised(frame, dz):
    pose = frame.world_from_camera.copy()
    pose[2, 3] += dz
    return dataclasses.replace(frame, world_from_camera=pose)


def test_a_moved_camera_gets_its_table_fitted_again(episode_frames):
    first, later = episode_frames[0], episode_frames[-1]
    perceiver = pf.Perceiver()
    table = perceiver.features(first).plane
    intr, scale = later.intrinsics, later.depth_scale
    assert plane_still_fits(table, later.depth, scale, intr, later.world_from_camera, DEFAULT_PARAMS)
    # The camera's mount slipped by 1 mm: most of the table still lies within 3 noise sigmas of the
    # old plane, but the scatter about it has grown past plane_recheck_ratio times its noise.
    moved = _raised(later, 1 * MM)
    assert not plane_still_fits(table, moved.depth, scale, intr, moved.world_from_camera, DEFAULT_PARAMS)
    features = perceiver.features(moved)
    assert features.plane is not table and features.plane.offset == pytest.approx(
        table.offset + 1 * MM, abs=0.1 * MM
    )
    assert features.state == pf.extract_state(moved)


@pytest.mark.parametrize(
    "camera",
    [CameraConfig(), CameraConfig(position=(0.40, -0.22, 0.62), look_at=(0.47, 0.03, 0.0))],
    ids=["default", "oblique"],
)
def test_the_depth_limit_finds_every_pixel_a_height_image_would(episode_frames, camera):
    """The dough's candidate pixels come from one comparison of the raw codes with the plane's depth
    limit; they must be exactly those of the height image they replace, heights bit for bit."""
    from dough_cli.backends.sim.render import DepthRenderer

    cfg = tiny_collect_config()
    with make_backend(cfg.backend, cfg.dough, cfg.bounds, cfg.workspace) as sim:
        sim.reset(5)
        frame = DepthRenderer(camera, cfg.workspace.table_z).render(
            sim.heightfield(), np.random.default_rng(1)
        )
    plane = pf.extract_features(frame).plane
    intr, pose, scale = frame.intrinsics, frame.world_from_camera, frame.depth_scale
    m, c = plane.height_coefficients(pose)
    ray_u = ((np.arange(intr.width) - intr.cx) / intr.fx).astype(np.float32)
    ray_v = ((np.arange(intr.height) - intr.cy) / intr.fy).astype(np.float32)
    depth = frame.depth.astype(np.float32) * np.float32(scale)
    height = depth * (m[0] * ray_u[None, :] + (m[1] * ray_v[:, None] + m[2]))
    height += c
    floor = DEFAULT_PARAMS.margin_floor
    rows, cols = np.nonzero((frame.depth > 0) & (height > np.float32(floor)))
    got = pf._candidates(frame.depth, scale, intr, pose, plane, DEFAULT_PARAMS)
    assert rows.size > 500
    np.testing.assert_array_equal(got[0], rows)
    np.testing.assert_array_equal(got[1], cols)
    np.testing.assert_array_equal(got[2], depth[rows, cols])
    np.testing.assert_array_equal(got[3], height[rows, cols])
    # Nowhere too strict: every valid pixel above the floor has a code under its limit.
    limit = plane.depth_limit(intr, pose, scale, floor)
    assert (frame.depth[rows, cols] < limit[rows, cols]).all()
