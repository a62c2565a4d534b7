"""The RealSense SR305 through pyrealsense2 2.54.2 (the last line that supports it): the depth stream,
the depth scale and intrinsics read from the device, librealsense's filter chain, and frames as
the same `DepthFrame` the simulator renders, with the extrinsics from `dough rig calibrate-camera`.

The stream can also be recorded to a `.bag` (`record`), or read back from one instead of the
device (`playback`, not in real time: every recorded frame comes back, in order).

Every frame has a deadline (`frame_timeout`); the timestamp is the host's wall clock at capture
(s), as the session format wants on hardware.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from ...config.rig_hardware import RealSenseConfig
from ...errors import HardwareError
from ...types import CameraIntrinsics, DepthFrame
from ...units import counted
from . import sdk


class RealSenseCamera:
    """A running depth stream. HardwareError, naming the camera and what to check, when no device
    is found, the stream does not start, or no frame arrives within `frame_timeout`."""

    def __init__(self, cfg: RealSenseConfig) -> None:
        rs = sdk.realsense()
        self.cfg, self._rs = cfg, rs
        self.where = "camera " + (
            f"playback {cfg.playback}" if cfg.playback else f"SR305 {cfg.serial or '(the only one)'}"
        )
        self._pipeline = rs.pipeline()
        config = rs.config()
        if cfg.playback is not None:
            if not cfg.playback.is_file():
                raise HardwareError(f"{self.where}: no such .bag file; check camera.playback")
            config.enable_device_from_file(str(cfg.playback), repeat_playback=False)
        else:
            config.enable_device(self._find_device(cfg.serial))
        config.enable_stream(rs.stream.depth, cfg.width, cfg.height, rs.format.z16, cfg.fps)
        if cfg.record is not None:
            config.enable_record_to_file(str(cfg.record))
        try:
            if cfg.playback is not None:
                # Not in real time from the first frame: the pipeline starts the device its config
                # resolved to, so this one is told before it plays. Told after the start, the
                # playback runs in real time until then, and the frames it plays meanwhile are
                # lost on a loaded machine.
                resolved = config.resolve(rs.pipeline_wrapper(self._pipeline))
                resolved.get_device().as_playback().set_real_time(False)
            profile = self._pipeline.start(config)
        except RuntimeError as exc:
            stream = f"{cfg.width}x{cfg.height} Z16 at {cfg.fps} fps"
            if cfg.playback is not None:
                raise HardwareError(
                    f"{self.where}: cannot play it back ({exc}); check that it was recorded with {stream}"
                ) from None
            raise HardwareError(
                f"{self.where}: cannot start the depth stream ({exc}); check the USB 3 cable, that "
                f"`rs-enumerate-devices` lists it, and that it offers {stream}"
            ) from None
        self._running = True
        self._playback = None
        self._frames = 0
        try:
            device = profile.get_device()
            if cfg.playback is not None:
                self._playback = device.as_playback()
            self.name = device.get_info(rs.camera_info.name)
            serial = rs.camera_info.serial_number
            self.serial = device.get_info(serial) if device.supports(serial) else ""
            self.depth_scale = float(device.first_depth_sensor().get_depth_scale())
            video = profile.get_stream(rs.stream.depth).as_video_stream_profile()
            k = video.get_intrinsics()
            self.intrinsics = CameraIntrinsics(
                int(k.width), int(k.height), float(k.fx), float(k.fy), cx=float(k.ppx), cy=float(k.ppy)
            )
            self.distortion = (str(k.model).split(".")[-1], tuple(float(c) for c in k.coeffs))
            for _ in range(cfg.warmup_frames):
                self._wait()
        except BaseException:
            self.close()
            raise

    def _find_device(self, serial: str | None) -> str:
        """The serial number of the camera to open, at once (pipeline.start would wait 15 s for a
        device that is not there)."""
        rs = self._rs
        info = rs.camera_info
        found = {d.get_info(info.serial_number): d.get_info(info.name) for d in rs.context().query_devices()}
        if serial is None and len(found) == 1:
            return next(iter(found))
        if serial is not None and serial in found:
            return serial
        listed = ", ".join(f"{name} {number}" for number, name in found.items()) or "none"
        want = f"serial {serial}" if serial else "exactly one camera"
        raise HardwareError(
            f"{self.where}: {want} needed, found {listed}; check the USB 3 cable and power, and "
            "camera.serial in the rig file"
        )

    def _chain(self) -> list:
        rs, f = self._rs, self.cfg.filters
        threshold = rs.threshold_filter()
        threshold.set_option(rs.option.min_distance, f.threshold_min)
        threshold.set_option(rs.option.max_distance, f.threshold_max)
        chain = [threshold]
        if f.spatial:
            chain.append(rs.spatial_filter())
        if f.temporal:  # a fresh one per observation: it must not carry the dough before the roll
            chain.append(rs.temporal_filter())
        if f.hole_filling:
            chain.append(rs.hole_filling_filter())
        return chain

    def _wait(self):
        ok, frames = self._pipeline.try_wait_for_frames(int(self.cfg.frame_timeout * 1000))
        if not ok:
            raise self._no_frame()
        self._frames += 1
        depth = frames.get_depth_frame()
        if not depth:
            raise HardwareError(f"{self.where}: a frame set without depth; check the stream configuration")
        return depth

    def _no_frame(self) -> HardwareError:
        if self._playback is None:
            return HardwareError(
                f"{self.where}: no depth frame within {self.cfg.frame_timeout:g} s; check the USB cable "
                "(a USB 2 port is too slow) and that nothing else uses the camera"
            )
        if self._playback.current_status() == self._rs.playback_status.stopped:
            return HardwareError(
                f"{self.where}: the recording ended after {counted(self._frames, 'frame')}; record a longer "
                "one, or ask for fewer (camera.warmup_frames, camera.frames_per_observation)"
            )
        return HardwareError(
            f"{self.where}: no frame from the recording within {self.cfg.frame_timeout:g} s; raise "
            "camera.frame_timeout on a loaded machine"
        )

    def capture(self) -> DepthFrame:
        """One observation: `frames_per_observation` frames through the filter chain, the last
        kept, as a DepthFrame in the world frame (uint16 depth, the device's depth scale)."""
        chain = self._chain()
        for _ in range(self.cfg.frames_per_observation):
            frame = self._wait()
            for f in chain:
                frame = f.process(frame)
        stamp = time.time()
        depth = np.array(np.asanyarray(frame.as_depth_frame().get_data()), dtype=np.uint16, copy=True)
        k = self.intrinsics
        if depth.shape != (k.height, k.width):
            raise HardwareError(
                f"{self.where}: frame of {depth.shape[::-1]} pixels, expected {k.width}x{k.height}"
            )
        return DepthFrame(depth, self.depth_scale, k, world_from_camera=self.cfg.pose(), timestamp=stamp)

    def describe(self) -> str:
        k = self.intrinsics
        model, coeffs = self.distortion
        distortion = (
            "no distortion" if not any(coeffs) else f"{model} {', '.join(f'{c:.4g}' for c in coeffs)}"
        )
        return (
            f"{self.name} {self.serial}".strip()
            + f", {k.width}x{k.height} Z16 @ {self.cfg.fps} fps, depth unit {self.depth_scale * 1e3:.4f} mm, "
            f"fx {k.fx:.1f} fy {k.fy:.1f} cx {k.cx:.1f} cy {k.cy:.1f}, {distortion}"
        )

    def close(self) -> None:
        if getattr(self, "_running", False):
            self._running = False
            with contextlib.suppress(RuntimeError):
                self._pipeline.stop()
