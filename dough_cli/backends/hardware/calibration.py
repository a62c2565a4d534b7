"""Camera calibration (`dough rig calibrate-camera`): world_from_camera from the indenter (the 30 mm
hemisphere) placed at several spots on the table, its top found by the camera and touched by the
arm's TCP. A rigid transform is fitted to the pairs (Kabsch, through
`scipy.spatial.transform.Rotation.align_vectors`), its residual reported, and refused above a
tolerance. Pure functions but `calibrate_camera`, which runs the procedure on the devices.

Frames: camera points in the camera frame (x right, y down, z forward; m), base points in the
robot's base frame (= world; m).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ...errors import DataError, PerceptionError
from ...perception.features import extract_features
from ...types import DepthFrame

MIN_SPREAD = 0.02  # m: the spots must span at least this in two directions (not on one line)


@dataclass(frozen=True)
class ExtrinsicsFit:
    """world_from_camera (4, 4), the residual of each pair (N,) m and their RMS (m)."""

    world_from_camera: np.ndarray
    residuals: np.ndarray
    rms: float

    def yaml_block(self) -> str:
        """The rig.yaml lines for camera.world_from_camera."""
        rows = ["  world_from_camera:"]
        rows += ["    - [" + ", ".join(f"{v:.6f}" for v in row) + "]" for row in self.world_from_camera]
        return "\n".join(rows)


def fit_rigid(camera_points: np.ndarray, base_points: np.ndarray) -> ExtrinsicsFit:
    """The rigid transform T (4, 4) minimising sum |T p_i - q_i|^2 for camera points p (N, 3) and
    base points q (N, 3), N >= 3 not on one line (Kabsch). DataError for too few or collinear
    points."""
    p = np.asarray(camera_points, dtype=float).reshape(-1, 3)
    q = np.asarray(base_points, dtype=float).reshape(-1, 3)
    if p.shape != q.shape or len(p) < 3:
        raise DataError(f"camera calibration needs at least 3 pairs of points, got {len(p)} and {len(q)}")
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    spread = np.linalg.svd(q - qc, compute_uv=False)
    if spread[1] / np.sqrt(len(q)) < MIN_SPREAD / 2:
        raise DataError(
            "camera calibration: the touched spots lie (nearly) on one line; spread them over the view"
        )
    rotation, _ = Rotation.align_vectors(q - qc, p - pc)
    pose = np.eye(4)
    pose[:3, :3] = rotation.as_matrix()
    pose[:3, 3] = qc - rotation.apply(pc)
    residuals = np.linalg.norm(rotation.apply(p) + pose[:3, 3] - q, axis=1)
    return ExtrinsicsFit(pose, residuals, float(np.sqrt(np.mean(residuals**2))))


def accept(fit: ExtrinsicsFit, tolerance: float) -> ExtrinsicsFit:
    """`fit`, or DataError if its RMS residual exceeds `tolerance` (m), naming the worst spot."""
    if fit.rms > tolerance:
        worst = int(np.argmax(fit.residuals))
        raise DataError(
            f"camera calibration refused: RMS residual {fit.rms * 1e3:.2f} mm exceeds the tolerance "
            f"{tolerance * 1e3:.2f} mm (spot {worst + 1} is off by {fit.residuals[worst] * 1e3:.1f} mm); "
            "redo the touches, or check that the arm was out of view when each frame was taken"
        )
    return fit


def indenter_top(frame: DepthFrame) -> np.ndarray:
    """Shape (3,): the top of the one object on the table, in the camera frame (m): perception's
    highest point, found in the frame taken as if the camera were the world (identity pose), so
    no extrinsics are needed. PerceptionError if nothing stands on the table."""
    try:
        return np.asarray(extract_features(replace(frame, world_from_camera=np.eye(4))).highest_point, float)
    except PerceptionError as exc:
        raise PerceptionError(f"camera calibration: the indenter was not found ({exc})") from None


def calibrate_camera(
    capture: Callable[[], DepthFrame],
    touch: Callable[[], np.ndarray],
    spots: int,
    tolerance: float,
    prompt: Callable[[str], None],
) -> ExtrinsicsFit:
    """The procedure: for each of `spots` placements, `prompt` the operator to place the indenter
    and clear the view, `capture` a frame and find the top; `prompt` to touch the top with the
    TCP (freedrive), read it with `touch` ((3,) base frame, m). Fit, and refuse above
    `tolerance` (m)."""
    camera_points, base_points = [], []
    for i in range(spots):
        prompt(
            f"spot {i + 1}/{spots}: place the indenter on the table (spread the spots over the view), move "
            "the arm out of the camera's view, then press Enter"
        )
        camera_points.append(indenter_top(capture()))
        prompt(
            f"spot {i + 1}/{spots}: in freedrive, put the TCP (the fingertip midpoint) on the indenter's "
            "top, then press Enter"
        )
        base_points.append(np.asarray(touch(), dtype=float)[:3])
    return accept(fit_rigid(np.array(camera_points), np.array(base_points)), tolerance)
