"""The SR305 driver reading back a .bag the test writes with pyrealsense2's software device: depth
scale and intrinsics from the device, frames as the simulator's DepthFrame (perception reads the
same state from both), the extrinsics from the rig file, a frame timeout as one line, and
the record option's config (recording itself needs a real device: librealsense cannot record a playback)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dough_cli.backends.sim import SimBackend
from dough_cli.config.backend import SimBackendConfig
from dough_cli.errors import HardwareError
from dough_cli.perception.features import extract_state

from .conftest import BOUNDS, DOUGH, SIM_POSE, WORKSPACE, rig_config
from .fakes import write_bag


@pytest.fixture(scope="module")
def rs():
    from dough_cli.backends.hardware import sdk

    try:
        return sdk.realsense()
    except Exception as exc:  # noqa: BLE001 - no pyrealsense2 here: these tests cannot run
        pytest.skip(f"pyrealsense2 is not available: {exc}")


@pytest.fixture(scope="module")
def sim_frames():
    """Frames of a simulated ball and of the same ball after a roll (the sim's SR305-like camera)."""
    with SimBackend(SimBackendConfig(), DOUGH, BOUNDS, WORKSPACE) as sim:
        return [sim.reset(3), sim.observe(), sim.observe()]


def camera_cfg(path, **more):
    filters = {"spatial": False, "temporal": False, "threshold_min": 0.1, "threshold_max": 1.5}
    return rig_config(
        **{"camera.playback": str(path), "camera.warmup_frames": 0, "camera.frames_per_observation": 1,
           "camera.frame_timeout": 0.3, "camera.filters": filters,
           **{f"camera.{k}": v for k, v in more.items()}}
    ).camera  # fmt: skip


def test_frames_from_a_bag_are_the_frames_the_simulator_rendered(rs, tmp_path, sim_frames):
    from dough_cli.backends.hardware.camera import RealSenseCamera

    bag = write_bag(
        tmp_path / "sim.bag", [f.depth for f in sim_frames], depth_scale=sim_frames[0].depth_scale
    )
    camera = RealSenseCamera(camera_cfg(bag))
    try:
        assert camera.depth_scale == pytest.approx(0.000125, rel=1e-6)  # read from the device
        k, expected_k = camera.intrinsics, sim_frames[0].intrinsics
        assert (k.width, k.height) == (expected_k.width, expected_k.height)
        np.testing.assert_allclose(
            [k.fx, k.fy, k.cx, k.cy], [expected_k.fx, expected_k.fy, expected_k.cx, expected_k.cy], rtol=1e-6
        )
        assert "Software-Device" in camera.describe() and "no distortion" in camera.describe()
        for expected in sim_frames:
            t0 = time.time()
            frame = camera.capture()
            assert frame.depth.dtype == np.uint16 and np.array_equal(frame.depth, expected.depth)
            np.testing.assert_allclose(frame.world_from_camera, SIM_POSE)  # the rig file's extrinsics
            assert frame.timestamp >= t0  # the host's wall clock
            as_sim = type(frame)(frame.depth, frame.depth_scale, expected.intrinsics, frame.world_from_camera)
            np.testing.assert_allclose(
                extract_state(as_sim).as_array(), extract_state(expected).as_array(), atol=1e-9
            )
            np.testing.assert_allclose(
                extract_state(frame).as_array(), extract_state(expected).as_array(), atol=1e-5
            )
        with pytest.raises(
            HardwareError, match=r"camera playback .*: the recording ended after 3 frames"
        ) as err:
            camera.capture()  # the bag has ended, which is no USB matter
        assert "USB" not in str(err.value)
    finally:
        camera.close()


def test_every_frame_of_a_recording_comes_back_on_a_machine_slow_to_start(
    rs, tmp_path, sim_frames, monkeypatch
):
    from dough_cli.backends.hardware.camera import RealSenseCamera

    class SlowToStart(rs.pipeline):
        """A pipeline whose start returns late, as on a loaded machine: a playback still in real time
        plays the whole recording meanwhile, and all but its last frame are lost."""

        def start(self, *args):
            profile = super().start(*args)
            time.sleep(0.5)
            return profile

    monkeypatch.setattr(rs, "pipeline", SlowToStart)
    bag = write_bag(tmp_path / "sim.bag", [f.depth for f in sim_frames])
    camera = RealSenseCamera(camera_cfg(bag))
    try:
        for expected in sim_frames:
            assert np.array_equal(camera.capture().depth, expected.depth)
    finally:
        camera.close()


def test_the_filter_chain_runs_on_every_frame(rs, tmp_path, sim_frames):
    from dough_cli.backends.hardware.camera import RealSenseCamera

    bag = write_bag(tmp_path / "sim.bag", [f.depth for f in sim_frames])
    threshold = {"threshold_min": 0.1, "threshold_max": 0.56, "spatial": False, "temporal": False}
    # The whole filter chain on 640 x 480 frames can take longer than the other tests' 0.3 s between
    # two frames on a loaded 2-core machine: this test is not about timeouts.
    slow = {"frame_timeout": 5.0}
    camera = RealSenseCamera(camera_cfg(bag, frames_per_observation=3, filters=threshold, **slow))
    try:
        frame = camera.capture()
    finally:
        camera.close()
    smoothing = {"spatial": True, "temporal": True, "hole_filling": True}
    camera = RealSenseCamera(camera_cfg(bag, frames_per_observation=3, filters=smoothing, **slow))
    try:
        smoothed = camera.capture()  # the whole chain runs; smoothing changes the values a little
    finally:
        camera.close()
    assert smoothed.depth.shape == (480, 640) and (smoothed.depth > 0).mean() > 0.95
    metres = sim_frames[2].depth.astype(float) * 0.000125
    far, near = metres > 0.561, (metres > 0) & (metres < 0.559)
    assert far.any() and near.any()
    assert (frame.depth[far] == 0).all() and (frame.depth[near] == sim_frames[2].depth[near]).all()


def test_a_recording_without_the_stream_asked_for_is_no_usb_matter(rs, tmp_path, sim_frames):
    from dough_cli.backends.hardware.camera import RealSenseCamera

    bag = write_bag(tmp_path / "sim.bag", [sim_frames[0].depth])
    with pytest.raises(HardwareError, match=r"cannot play it back .*recorded with 320x240 Z16") as err:
        RealSenseCamera(camera_cfg(bag, width=320, height=240))
    assert "USB" not in str(err.value)


def test_recording_and_playback_exclude_each_other(tmp_path):
    with pytest.raises(Exception, match="record and playback exclude each other"):
        camera_cfg(tmp_path / "a.bag", record=str(tmp_path / "b.bag"))


def test_no_camera_is_one_line_at_once(rs):
    from dough_cli.backends.hardware.camera import RealSenseCamera

    cfg = rig_config(**{"camera.serial": "000000000000"}).camera
    t0 = time.monotonic()
    with pytest.raises(
        HardwareError, match=r"camera SR305 000000000000: serial 000000000000 needed, found none"
    ):
        RealSenseCamera(cfg)
    assert time.monotonic() - t0 < 1.0
