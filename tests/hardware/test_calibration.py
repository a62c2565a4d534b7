"""Camera calibration on simulated frames: the 30 mm indenter rendered at several spots by a camera
with a known pose, its top found in each frame, touched with noise; the fitted world_from_camera
is the known one, its residual is printed, and a bad fit is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dough_cli.backends.hardware.calibration import accept, calibrate_camera, fit_rigid, indenter_top
from dough_cli.backends.sim.render import DepthRenderer, HeightField
from dough_cli.config.camera import CameraConfig
from dough_cli.errors import DataError
from dough_cli.perception.camera import world_from_camera

RADIUS = 0.015  # the paper's 30 mm hemisphere
SPOTS = [(0.38, -0.06), (0.52, -0.05), (0.40, 0.08), (0.53, 0.09), (0.45, 0.0), (0.47, 0.05)]
CAMERA = CameraConfig(position=(0.47, -0.16, 0.56), look_at=(0.44, 0.02, 0.0))  # not the default pose


def indenter_at(x: float, y: float) -> HeightField:
    def z(gx, gy):
        return np.sqrt(np.maximum(RADIUS**2 - (gx - x) ** 2 - (gy - y) ** 2, 0.0))

    return HeightField.from_function(z, (x - 0.02, x + 0.02), (y - 0.02, y + 0.02), 0.0005)


def rotation_error(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1.0, 1.0)))


def test_the_fit_recovers_a_known_camera_pose_from_noisy_touches():
    truth = world_from_camera(CAMERA)
    renderer = DepthRenderer(CAMERA, table_z=0.0)
    rng = np.random.default_rng(7)
    frames = iter([renderer.render(indenter_at(x, y), rng) for x, y in SPOTS])
    touches = iter(
        [np.array([x, y, RADIUS]) + rng.normal(0.0, 0.0005, 3) for x, y in SPOTS]
    )  # 0.5 mm by hand
    prompts: list[str] = []
    fit = calibrate_camera(lambda: next(frames), lambda: next(touches), len(SPOTS), 0.003, prompts.append)
    assert len(prompts) == 2 * len(SPOTS) and "freedrive" in prompts[1]
    assert fit.rms < 0.002 and fit.residuals.shape == (len(SPOTS),)
    assert np.linalg.norm(fit.world_from_camera[:3, 3] - truth[:3, 3]) < 0.005
    assert rotation_error(fit.world_from_camera, truth) < 0.6
    assert fit.yaml_block().startswith("  world_from_camera:\n    - [")


def test_the_top_is_found_in_the_camera_frame_without_extrinsics():
    frame = DepthRenderer(CAMERA, 0.0).render(indenter_at(0.45, 0.0), np.random.default_rng(0))
    top_camera = indenter_top(frame)
    pose = world_from_camera(CAMERA)
    top_world = pose[:3, :3] @ top_camera + pose[:3, 3]
    np.testing.assert_allclose(top_world, [0.45, 0.0, RADIUS], atol=0.0015)


def test_a_fit_above_the_tolerance_and_spots_on_a_line_are_refused():
    rng = np.random.default_rng(3)
    camera = rng.normal(0, 0.1, (6, 3))
    base = camera + [0.4, 0.0, 0.1]
    base[2] += 0.01  # one touch 10 mm off
    fit = fit_rigid(camera, base)
    with pytest.raises(DataError, match=r"RMS residual .* exceeds the tolerance 3.00 mm \(spot 3 is off by"):
        accept(fit, 0.003)
    line = np.outer(np.linspace(0, 0.2, 5), [1.0, 0.5, 0.0])
    with pytest.raises(DataError, match="on one line"):
        fit_rigid(line, line + 0.1)
