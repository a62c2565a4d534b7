"""The SR305-like depth renderer: geometry (ray casting, occlusion) and the sensor model."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from conftest import box_field

from dough_cli.backends.sim.render import DepthRenderer, HeightField
from dough_cli.config import CameraConfig
from dough_cli.cpu import cpu_has
from dough_cli.errors import ConfigError
from dough_cli.perception.camera import deproject, invert_rigid, pixel_rays, project, transform

EXACT = CameraConfig(noise_std=0.0, invalid_fraction=0.0)  # geometry only: quantisation is the one error




def ball_field(cx, cy, radius, res=0.0007) -> HeightField:
    """The upper half of a ball resting on the table."""

    def z(x, y):
        inside = radius**2 - (x - cx) ** 2 - (y - cy) ** 2
        return np.where(inside > 0, radius + np.sqrt(np.abs(inside)), 0.0)

    half = radius + 3 * res
    return HeightField.from_function(z, (cx - half, cx + half), (cy - half, cy + half), res)


def plane_depth(renderer: DepthRenderer, z: float) -> np.ndarray:
    """Noiseless depth (H, W) of the horizontal plane at world height z, along every pixel's ray."""
    pose = renderer.world_from_camera
    rays = pixel_rays(renderer.intrinsics) @ pose[:3, :3].T
    return (z - pose[2, 3]) / rays[..., 2]


def world_points(frame):
    return transform(frame.world_from_camera, deproject(frame.depth_m(), frame.intrinsics))


def test_empty_table_renders_the_table_depth_within_the_noise():
    cam = CameraConfig()
    renderer = DepthRenderer(cam, table_z=0.0)
    frame = renderer.render(None, np.random.default_rng(1))
    truth = plane_depth(renderer, 0.0)
    error = frame.depth_m() - truth
    valid = np.isfinite(error)
    expected_std = cam.noise_std * (truth / 0.5) ** 2
    z_scores = error[valid] / expected_std[valid]
    assert abs(z_scores.mean()) < 0.02
    assert z_scores.std() == pytest.approx(1.0, abs=0.03)  # quantisation adds (0.125 mm)^2 / 12
    assert np.abs(z_scores).max() < 5
    np.testing.assert_allclose(renderer.table_depth, truth, rtol=1e-6)
    assert frame.depth.dtype == np.uint16 and frame.depth.shape == (cam.height, cam.width)
    np.testing.assert_array_equal(frame.world_from_camera, renderer.world_from_camera)


def test_depth_is_quantised_to_the_depth_scale():
    cam = CameraConfig(noise_std=0.0, invalid_fraction=0.0, depth_scale=0.001)
    renderer = DepthRenderer(cam, table_z=0.0)
    frame = renderer.render(None, np.random.default_rng(0))
    assert frame.depth_scale == 0.001
    np.testing.assert_array_equal(frame.depth, np.round(plane_depth(renderer, 0.0) / 0.001).astype(np.uint16))
    steps = np.unique(np.diff(np.unique(frame.depth_m())))
    np.testing.assert_allclose(steps, 0.001)


def test_box_top_renders_at_its_height():
    """Pixels whose ray meets the top face (2 mm in from its edges) see the top, to half a depth unit."""
    renderer = DepthRenderer(EXACT, table_z=0.0)
    height = 0.03
    frame = renderer.render(box_field(0.45, 0.01, 0.10, 0.05, height, yaw=0.4), np.random.default_rng(0))
    top = plane_depth(renderer, height)
    rays = pixel_rays(renderer.intrinsics) * top[..., None]
    hit = transform(renderer.world_from_camera, rays.reshape(-1, 3))
    c, s = np.cos(0.4), np.sin(0.4)
    along = (hit[:, 0] - 0.45) * c + (hit[:, 1] - 0.01) * s
    across = -(hit[:, 0] - 0.45) * s + (hit[:, 1] - 0.01) * c
    inside = ((np.abs(along) < 0.048) & (np.abs(across) < 0.023)).reshape(top.shape)
    assert inside.sum() > 2000
    error = frame.depth_m()[inside] - top[inside]
    assert np.abs(error).max() <= 0.5 * EXACT.depth_scale + 1e-9


def test_the_dough_hides_the_table_behind_it_and_drops_its_steep_walls():
    renderer = DepthRenderer(EXACT, table_z=0.0)
    frame = renderer.render(box_field(0.45, 0.0, 0.06, 0.06, 0.04), np.random.default_rng(0))
    depth = frame.depth_m()
    table = renderer.table_depth
    # Pixels whose ray reaches the table just behind the box (far side, +y) are blocked by it.
    to_cam = invert_rigid(renderer.world_from_camera)
    behind = np.array([[0.45, y, 0.0] for y in (0.031, 0.035, 0.040)])
    u, v, _ = project(transform(to_cam, behind), renderer.intrinsics)
    for uu, vv in zip(np.round(u).astype(int), np.round(v).astype(int), strict=True):
        assert np.isnan(depth[vv, uu]) or depth[vv, uu] < table[vv, uu] - 0.02
    # The near wall (facing the camera) is vertical: no depth there.
    wall = np.array([[0.45, -0.03 - 1e-4, z] for z in (0.01, 0.02, 0.03)])
    u, v, _ = project(transform(to_cam, wall), renderer.intrinsics)
    assert np.isnan(depth[np.round(v).astype(int), np.round(u).astype(int)]).all()
    # Every valid point lies on the box or on the table: nothing is seen through the box.
    points = world_points(frame)
    on_table = np.abs(points[:, 2]) < 1e-3
    on_top = (np.abs(points[:, 2] - 0.04) < 1e-3) & (np.abs(points[:, 0] - 0.45) <= 0.0306)
    assert (on_table | on_top).all()
    assert on_top.sum() > 1500


def test_a_ball_renders_onto_its_sphere():
    renderer = DepthRenderer(EXACT, table_z=0.0)
    radius = 0.02
    frame = renderer.render(ball_field(0.42, 0.03, radius), np.random.default_rng(0))
    points = world_points(frame)
    on_ball = points[:, 2] > 0.002
    distance = np.linalg.norm(points[on_ball] - [0.42, 0.03, radius], axis=1)
    assert on_ball.sum() > 500
    # Half a depth unit where the bilinear 0.7 mm grid follows the sphere closely; a little more on
    # the steep flanks, where the grid's chords cut under the curve.
    upper = points[on_ball, 2] > 1.25 * radius
    assert np.abs(distance[upper] - radius).max() < 0.5 * EXACT.depth_scale + 1e-5
    assert np.abs(distance - radius).max() < 2e-4
    assert points[on_ball, 2].max() == pytest.approx(2 * radius, abs=1e-4)


def test_rendering_is_deterministic_given_the_seed():
    renderer = DepthRenderer(CameraConfig(), table_z=0.0)
    field = ball_field(0.45, 0.0, 0.02)
    a = renderer.render(field, np.random.default_rng(7), timestamp=1.5)
    b = renderer.render(field, np.random.default_rng(7), timestamp=1.5)
    c = renderer.render(field, np.random.default_rng(8))
    assert a.depth.tobytes() == b.depth.tobytes() and a.timestamp == 1.5
    assert (a.depth != c.depth).mean() > 0.5


def test_random_invalid_pixels_and_range_limits():
    cam = CameraConfig(invalid_fraction=0.02)
    frame = DepthRenderer(cam, table_z=0.0).render(None, np.random.default_rng(3))
    assert (frame.depth == 0).mean() == pytest.approx(0.02, rel=0.1)
    # A table beyond max_range returns nothing; one in front of min_range neither.
    far = DepthRenderer(CameraConfig(max_range=0.45), table_z=0.0).render(None, np.random.default_rng(0))
    assert (far.depth == 0).all()
    near = DepthRenderer(CameraConfig(min_range=0.8), table_z=0.0).render(None, np.random.default_rng(0))
    assert (near.depth == 0).mean() > 0.5


def test_empty_height_field_renders_like_no_dough():
    renderer = DepthRenderer(CameraConfig(), table_z=0.02)
    flat = HeightField(z=np.zeros((40, 30)), x0=0.4, y0=-0.01, res=0.001)
    a = renderer.render(flat, np.random.default_rng(5))
    b = renderer.render(None, np.random.default_rng(5))
    assert a.depth.tobytes() == b.depth.tobytes()


def test_height_field_checks_its_input():
    with pytest.raises(ValueError, match=">= 0"):
        HeightField(z=-np.ones((3, 3)), x0=0, y0=0, res=0.001)
    with pytest.raises(ValueError, match="2-D"):
        HeightField(z=np.ones(3), x0=0, y0=0, res=0.001)
    with pytest.raises(ValueError, match="res"):
        HeightField(z=np.ones((3, 3)), x0=0, y0=0, res=0.0)
    field = HeightField.from_function(lambda x, y: x * 0 + 0.01, (0.0, 0.01), (0.0, 0.005), 0.001)
    xs, ys = field.cell_centres()
    assert field.z.shape == (6, 11) and xs[-1] == pytest.approx(0.01) and ys[-1] == pytest.approx(0.005)


def test_a_depth_range_that_does_not_fit_uint16_is_refused():
    with pytest.raises(ConfigError, match="uint16"):
        DepthRenderer(CameraConfig(max_range=9.0), table_z=0.0)


# The sha256 of the frames of `golden_frames`, as this renderer made them on an x86-64 CPU with
# AVX2 + FMA (numpy's and OpenBLAS's kernels pinned as `dough` pins them).
GOLDEN_FRAMES = "728660fdd88c6cac4983a2199b5ba631a106580be50c189e89d06da9e1aeb9bd"


def golden_frames() -> bytes:
    """Ten frames with a fixed rng: a ball under the camera's look-at point, a ball the left image
    edge cuts through (rays whose cells lie off the grid), and eight of a wide low slab; their
    uint16 bytes."""
    cam = CameraConfig()
    renderer = DepthRenderer(cam, table_z=0.0)
    rng = np.random.default_rng(12)
    x, y = cam.look_at[0], cam.look_at[1]
    pose = renderer.world_from_camera
    ray = pixel_rays(renderer.intrinsics)[240, 2] @ pose[:3, :3].T  # the left edge, mid-height
    edge = pose[:3, 3] + ray * (-pose[2, 3] / ray[2])
    # Many dough pixels: a change in the last bits of a depth shows where it crosses a depth unit.
    slab = HeightField(z=np.full((120, 120), 0.004), x0=x - 0.06, y0=y - 0.06, res=0.001)
    fields = (ball_field(x, y, 0.022), ball_field(edge[0], edge[1], 0.02), *(slab,) * 8)
    return b"".join(renderer.render(field, rng).depth.tobytes() for field in fields)


@pytest.mark.skipif(not cpu_has("avx2", "fma"), reason="the golden frames were made with AVX2 + FMA kernels")
def test_fixed_fields_render_the_golden_bytes():
    """The frame's float32 arithmetic, ray march, noise, range and rounding, bit for bit: a change of
    any of them (a float64 where the sensor model computes in float32, another first hit) changes
    these bytes."""
    assert hashlib.sha256(golden_frames()).hexdigest() == GOLDEN_FRAMES
