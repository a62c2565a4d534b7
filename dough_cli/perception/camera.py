"""The pinhole depth camera: intrinsics, extrinsics, deprojection and projection (pure functions).

Camera frame: x right, y down, z forward along the optical axis (the RealSense convention). Pixel
(u, v) = (column, row) with integer coordinates at pixel centres, so a 640-wide image centred on the
optical axis has cx = 319.5. Depth is the z coordinate in the camera frame (distance along the
optical axis), not the distance along the ray. All lengths in metres.
"""

from __future__ import annotations

import numpy as np

from ..config.camera import CameraConfig
from ..types import CameraIntrinsics

_WORLD_UP = np.array([0.0, 0.0, 1.0])
_FALLBACK_UP = np.array([0.0, 1.0, 0.0])


def world_from_camera(cfg: CameraConfig) -> np.ndarray:
    """Shape (4, 4): the camera pose in the world frame (maps camera-frame points to world points).

    The optical axis z points from `cfg.position` to `cfg.look_at`. The roll about it is fixed by
    making "up" in the image (-y) the world +z direction projected onto the image plane: a camera
    behind the table (at -y) looking forward and down sees the far side of the table (+y) at the top
    of the image and world +x to the right. A camera looking straight down has no such projection;
    it takes world +y as image up, which is the limit of the tilted case above.
    """
    position = np.asarray(cfg.position, dtype=float)
    forward = np.asarray(cfg.look_at, dtype=float) - position
    z_axis = forward / np.linalg.norm(forward)
    up = _WORLD_UP if abs(z_axis @ _WORLD_UP) < 1.0 - 1e-9 else _FALLBACK_UP
    up_in_image = up - (up @ z_axis) * z_axis
    y_axis = -up_in_image / np.linalg.norm(up_in_image)
    x_axis = np.cross(y_axis, z_axis)
    # Near a vertical view up_in_image is tiny and y_axis carries its rounding; rebuilding y from
    # the unit x and z keeps the frame orthonormal to machine precision.
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    pose = np.eye(4)
    pose[:3, 0] = x_axis
    pose[:3, 1] = y_axis
    pose[:3, 2] = z_axis
    pose[:3, 3] = position
    return pose


def intrinsics(cfg: CameraConfig) -> CameraIntrinsics:
    """The pinhole intrinsics of `cfg` (pixels)."""
    return CameraIntrinsics(
        width=int(cfg.width),
        height=int(cfg.height),
        fx=float(cfg.fx),
        fy=float(cfg.fy),
        cx=float(cfg.cx),
        cy=float(cfg.cy),
    )


def invert_rigid(pose: np.ndarray) -> np.ndarray:
    """Shape (4, 4): the inverse of a rigid transform (R, t) -> (R^T, -R^T t), exact and cheap."""
    rot = pose[:3, :3]
    out = np.eye(4)
    out[:3, :3] = rot.T
    out[:3, 3] = -rot.T @ pose[:3, 3]
    return out


def transform(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply the (4, 4) rigid transform `pose` to `points` of shape (N, 3); returns (N, 3)."""
    points = np.asarray(points)
    return points @ pose[:3, :3].T + pose[:3, 3]


def pixel_rays(intr: CameraIntrinsics) -> np.ndarray:
    """Shape (height, width, 3): the camera-frame ray through every pixel centre, scaled to z = 1,
    so that `depth * ray` is the point seen at that depth."""
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    rays = np.empty((intr.height, intr.width, 3))
    rays[:, :, 0] = u[None, :]
    rays[:, :, 1] = v[:, None]
    rays[:, :, 2] = 1.0
    return rays


def deproject_pixels(u: np.ndarray, v: np.ndarray, depth: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
    """Camera-frame points (N, 3) of pixels at columns `u` (N,), rows `v` (N,) and depth (N,) in m."""
    depth = np.asarray(depth, dtype=float)
    x = (np.asarray(u, dtype=float) - intr.cx) / intr.fx * depth
    y = (np.asarray(v, dtype=float) - intr.cy) / intr.fy * depth
    return np.stack([x, y, depth], axis=1)


def deproject(depth_m: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
    """Camera-frame points (N, 3) of every valid pixel of `depth_m` (height, width) in metres.

    Invalid pixels (NaN, or depth <= 0) are skipped; the points come in row-major pixel order.
    """
    depth_m = np.asarray(depth_m, dtype=float)
    if depth_m.shape != (intr.height, intr.width):
        raise ValueError(f"depth image is {depth_m.shape}, intrinsics expect {(intr.height, intr.width)}")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth_m) & (depth_m > 0)
    v, u = np.nonzero(valid)
    return deproject_pixels(u, v, depth_m[v, u], intr)


def project(points_cam: np.ndarray, intr: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v) and depth z, each (N,), of camera-frame points (N, 3).

    Points at or behind the camera (z <= 0) get u = v = NaN.
    """
    points_cam = np.asarray(points_cam, dtype=float)
    z = points_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(z > 0, points_cam[:, 0] / z * intr.fx + intr.cx, np.nan)
        v = np.where(z > 0, points_cam[:, 1] / z * intr.fy + intr.cy, np.nan)
    return u, v, z
