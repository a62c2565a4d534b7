"""Depth frames on disk: one compressed .npz of plain arrays per frame, no pickle."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..types import CameraIntrinsics, DepthFrame
from .schema import FRAME_FORMAT, FRAMES_DIR


def frame_path(directory: Path | str, episode: int, step: int) -> Path:
    return Path(directory) / FRAMES_DIR / f"e{episode:03d}_s{step:03d}.npz"


def crop_frame(frame: DepthFrame, u0: int, v0: int, u1: int, v1: int) -> DepthFrame:
    """Pixels [v0:v1, u0:u1] of `frame` as a frame of their own: the principal point moves by
    (-u0, -v0), so every pixel still deprojects to the same ray. Bounds are clipped to the image."""
    k = frame.intrinsics
    u0, v0 = max(0, int(u0)), max(0, int(v0))
    u1, v1 = min(k.width, int(u1)), min(k.height, int(v1))
    if u1 <= u0 or v1 <= v0:
        raise ValueError(f"empty crop [{u0}:{u1}] x [{v0}:{v1}] of a {k.width}x{k.height} frame")
    cropped = CameraIntrinsics(width=u1 - u0, height=v1 - v0, fx=k.fx, fy=k.fy, cx=k.cx - u0, cy=k.cy - v0)
    return DepthFrame(
        depth=np.ascontiguousarray(frame.depth[v0:v1, u0:u1]),
        depth_scale=frame.depth_scale,
        intrinsics=cropped,
        world_from_camera=frame.world_from_camera,
        timestamp=frame.timestamp,
    )


def save_frame(path: Path | str, frame: DepthFrame) -> Path:
    """Write `frame` as a compressed .npz of plain arrays (no pickle), atomically."""
    path = Path(path)
    k = frame.intrinsics
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            format=np.array(FRAME_FORMAT),
            depth=np.asarray(frame.depth, dtype=np.uint16),
            depth_scale=np.float64(frame.depth_scale),
            intrinsics=np.array([k.width, k.height, k.fx, k.fy, k.cx, k.cy], dtype=np.float64),
            world_from_camera=np.asarray(frame.world_from_camera, dtype=np.float64),
            timestamp=np.float64(frame.timestamp),
        )
    os.replace(tmp, path)
    return path


def load_frame(path: Path | str) -> DepthFrame:
    """Read a frame written by `save_frame`; DataError if it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except FileNotFoundError:
        raise DataError(f"{path}: frame not found") from None
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: not a readable .npz frame ({exc})") from None
    missing = {"format", "depth", "depth_scale", "intrinsics", "world_from_camera", "timestamp"} - set(arrays)
    if missing:
        raise DataError(f"{path}: missing arrays {sorted(missing)}; not a {FRAME_FORMAT} file")
    depth, intr, pose = arrays["depth"], arrays["intrinsics"], arrays["world_from_camera"]
    if str(arrays["format"]) != FRAME_FORMAT or depth.dtype != np.uint16 or depth.ndim != 2:
        raise DataError(f"{path}: expected a {FRAME_FORMAT} file with a 2-D uint16 depth image")
    if intr.shape != (6,) or pose.shape != (4, 4) or (int(intr[1]), int(intr[0])) != depth.shape:
        raise DataError(f"{path}: intrinsics {intr.shape} or pose {pose.shape} do not match the depth image")
    return DepthFrame(
        depth=depth,
        depth_scale=float(arrays["depth_scale"]),
        intrinsics=CameraIntrinsics(int(intr[0]), int(intr[1]), *(float(v) for v in intr[2:])),
        world_from_camera=pose,
        timestamp=float(arrays["timestamp"]),
    )
