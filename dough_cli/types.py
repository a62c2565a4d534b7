"""Value types shared by every layer. All lengths in metres, forces in newtons, times in seconds."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# The names of a state's and an action's numbers, in their order (the session format's columns).
STATE_FIELDS = ("l", "w", "h", "x_h", "y_h")
ACTION_FIELDS = ("ell", "delta")


@dataclass(frozen=True)
class DoughState:
    """Observed dough state.

    l, w: length and width of the minimum-area bounding rectangle in the table plane (m), l >= w.
    h: height of the highest point above the table (m).
    x_h, y_h: world-frame position of the highest point (m).
    """

    l: float
    w: float
    h: float
    x_h: float
    y_h: float

    def as_array(self) -> np.ndarray:
        """Shape (5,): [l, w, h, x_h, y_h] in metres."""
        return np.array([self.l, self.w, self.h, self.x_h, self.y_h], dtype=float)

    @property
    def lwh(self) -> np.ndarray:
        """Shape (3,): [l, w, h] in metres, the part the dynamics model sees."""
        return np.array([self.l, self.w, self.h], dtype=float)


@dataclass(frozen=True)
class RollAction:
    """A roll: ell = band length between the fingertips = roll distance (m); delta = press depth below
    the highest point (m)."""

    ell: float
    delta: float

    def as_array(self) -> np.ndarray:
        """Shape (2,): [ell, delta] in metres."""
        return np.array([self.ell, self.delta], dtype=float)


@dataclass(frozen=True)
class ActionBoundsBox:
    """The action box a state allows: ell in [ell_lo, ell_hi], delta in [delta_lo, delta_hi] (m)."""

    ell_lo: float
    ell_hi: float
    delta_lo: float
    delta_hi: float

    @property
    def feasible(self) -> bool:
        return self.ell_lo <= self.ell_hi and self.delta_lo <= self.delta_hi

    def contains(self, action: RollAction, tol: float = 1e-9) -> bool:
        return (
            self.ell_lo - tol <= action.ell <= self.ell_hi + tol
            and self.delta_lo - tol <= action.delta <= self.delta_hi + tol
        )


@dataclass(frozen=True)
class RollMotion:
    """A roll as the hand executes it, in the world frame.

    The hand starts at (x, y, z_tip), moves to x + alpha*ell/2, then to x - alpha*ell/2, and back to x
    (paper Sec. IV-B). z_tip is the fingertip height: z_h - delta. `state` is the observation the
    action was chosen from; backends refuse a motion whose action lies outside that state's bounds.
    """

    action: RollAction
    state: DoughState
    x: float
    y: float
    z_tip: float
    alpha: int

    @property
    def distance(self) -> float:
        """Roll distance d (m); the paper ties it to the band length: d = ell."""
        return self.action.ell

    def waypoints(self) -> np.ndarray:
        """Shape (4, 3): the hand's path [start, +alpha*d/2, -alpha*d/2, start] in metres."""
        x, y, z, half = self.x, self.y, self.z_tip, self.alpha * self.distance / 2
        return np.array([[x, y, z], [x + half, y, z], [x - half, y, z], [x, y, z]])


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; image of `width` x `height` pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One depth image and what is needed to turn it into world points.

    depth: shape (height, width), uint16 raw units; 0 marks an invalid pixel.
    depth_scale: metres per raw unit (SR305: 0.000125 m).
    world_from_camera: shape (4, 4), the camera pose in the world frame (camera axes: x right,
        y down, z forward along the optical axis).
    table: None for a frame straight from a camera; for a recorded frame, shape (6,), the table
        plane perception read it with (unit normal (3,), offset (m), noise_ref (m), inlier
        fraction), so that reading it again gives the recorded state whatever was cropped away.
    """

    depth: np.ndarray
    depth_scale: float
    intrinsics: CameraIntrinsics
    world_from_camera: np.ndarray
    timestamp: float = 0.0
    table: np.ndarray | None = None

    def depth_m(self) -> np.ndarray:
        """Shape (height, width) float64 depth in metres; NaN where invalid."""
        d = self.depth.astype(float) * self.depth_scale
        d[self.depth == 0] = np.nan
        return d


@dataclass(frozen=True)
class Transition:
    """One recorded roll: the state before, the action, the state after, and when it happened."""

    state: DoughState
    action: RollAction
    alpha: int
    next_state: DoughState
    t_start: float
    t_end: float


@dataclass(frozen=True)
class EpisodeResult:
    """What an MPC episode ended with."""

    steps: int
    reached: bool
    final_state: DoughState
    goal: DoughState
    final_distance: float
    plan_times_s: tuple[float, ...] = field(default_factory=tuple)
    reason: str = ""
    detail: str = ""  # for left_workspace and unsafe: where, and what the safety check said


@dataclass(frozen=True)
class RigReading:
    """What the rig (or its dry run) reports of one roll, for the session's rig.csv and the viewer:
    its moves in order, `labels` (K,) and `commanded` (K, 3), the TCP positions sent (m, base frame
    = world frame); `actual` (K, 3), the TCP position the arm reported once each move ended (NaN in
    a dry run, which moves nothing, and for the moves a fault cut off). The gripper: `requested`
    (0-255) for the band length, and on the rig where it stopped (`position`, 0-255) and its object
    flag (`object`, OBJ 0-3); None in a dry run. The Axia80 sits under the indenter, not under the
    dough: a roll has no force reading (the indenter presses of `dough calibrate-stiffness
    --force-model` read it)."""

    labels: tuple[str, ...]
    commanded: np.ndarray
    actual: np.ndarray
    requested: int
    position: int | None = None
    object: int | None = None
