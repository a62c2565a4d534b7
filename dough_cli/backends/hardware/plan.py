"""What the rig is told to do, as pure data and pure functions: the paper's roll, a palpation and an
indenter press as UR5 moveL waypoints in the base frame (= the world frame), the gripper position
for the band length, and the checks every waypoint passes before anything is sent.

A roll (paper Sec. IV-B) with its band length ell, fingertip height z_tip = z_h - delta and first
direction alpha, across the dough's perceived axis (unit vector u in the table plane):
from the park position (out of the camera's view) to above the highest point at the dough's top
plus `safe_height`; at approach speed down to `standoff` above the top ("near"); at press speed
down to z_tip; out by alpha * ell / 2 along u; back by ell; return; at press speed up to the
standoff; at approach speed up to the safe height ("clear"); park. So the slow press covers at most
the standoff plus the press depth, not the air above the dough.
The TCP is the fingertip midpoint; its orientation is the configured one turned about world z so
that the fingers open along u (the band spans the roll's direction).

The checks (`check_path`), all before the first command: every waypoint inside the envelope box;
the fingertips at least `tip_clearance` above the table; and the whole straight line of every
move reachable by the UR5 (offline kinematics). The controller's `isPoseWithinSafetyLimits` is
asked on the rig afterwards (arm.py); the dry run cannot ask it and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ...config.rig_hardware import ArmConfig, EnvelopeConfig, GripperConfig
from ...errors import SafetyError
from ...types import RollMotion
from . import kinematics


def pose_text(values, digits: int = 4) -> str:
    """`[+0.4000, -0.1000, ...]`: a pose or vector as the rig's lines print it."""
    return "[" + ", ".join(f"{float(v):+.{digits}f}" for v in values) + "]"


@dataclass(frozen=True)
class Waypoint:
    """One moveL: the TCP pose (x, y, z m, axis-angle rad; base frame), speed (m/s) and
    acceleration (m/s^2); `label` names the step ("above", "down", "out", ...)."""

    label: str
    pose: tuple[float, float, float, float, float, float]
    speed: float
    acceleration: float

    @property
    def position(self) -> np.ndarray:
        return np.asarray(self.pose[:3], dtype=float)

    def describe(self) -> str:
        return (
            f"moveL {self.label:<7} {pose_text(self.pose)} "
            f"v {self.speed:.3f} m/s a {self.acceleration:.2f} m/s^2"
        )


@dataclass(frozen=True)
class RigPlan:
    """What one step sends: the gripper position first (for band length `ell`, m; -1: the gripper
    stays as it is), then the moves. `direction`: the roll's axis in the table plane (rad from
    world +x), 0 for presses."""

    kind: str  # "roll", "palpate" or "press"
    ell: float
    gripper_position: int
    direction: float
    waypoints: tuple[Waypoint, ...]

    def lines(self) -> list[str]:
        """The commands as text, one a line (the dry run prints them)."""
        if self.gripper_position < 0:  # a move of the arm alone (to park)
            head = f"{self.kind}:"
        else:
            head = (
                f"{self.kind}: gripper SET POS {self.gripper_position} (ell {self.ell * 1e3:.1f} mm), "
                f"direction {math.degrees(self.direction):+.1f} deg"
            )
        return [head, *(f"  {w.describe()}" for w in self.waypoints)]


# Which speed class each waypoint label moves at (the summary of a dry run groups by it).
MOVE_KINDS = {
    "above": "approach", "near": "approach", "clear": "approach", "lift": "approach", "park": "approach",
    "down": "press", "up": "press",
    "out": "roll", "back": "roll", "return": "roll",
}  # fmt: skip


def move_kind(label: str) -> str:
    """The speed class of a waypoint's label (approach, press or roll); an unknown label is its own."""
    return MOVE_KINDS.get(label, label)


def move_profile(distance: float, speed: float, acceleration: float) -> tuple[float, float]:
    """(seconds, peak speed m/s) of a straight move of `distance` (m) from rest to rest at the
    commanded `speed` and `acceleration`: trapezoidal, or triangular where the move is too short
    to reach `speed`. Only the translation is timed: the tool turns while it travels."""
    if distance <= 0.0:
        return 0.0, 0.0
    if distance >= speed * speed / acceleration:
        return distance / speed + speed / acceleration, speed
    peak = math.sqrt(distance * acceleration)
    return 2.0 * peak / acceleration, peak


def segments(start, plan: RigPlan) -> list[tuple[Waypoint, float]]:
    """Each waypoint of `plan` with the length (m) of the straight move to it from the one before
    (the first from the TCP pose `start`)."""
    points = [np.asarray(start, dtype=float)[:3], *(w.position for w in plan.waypoints)]
    pairs = zip(plan.waypoints, points[:-1], points[1:], strict=True)
    return [(w, float(np.linalg.norm(b - a))) for w, a, b in pairs]


# ---------------------------------------------------------------------------------- the gripper


def gripper_position(ell: float, table: tuple[tuple[float, int], ...]) -> int:
    """The gripper position (0-255) that stretches the band to `ell` (m), interpolated piecewise
    linearly in the calibration `table` of (ell m, position) pairs (ell increasing). SafetyError
    for an ell outside the table: nothing is extrapolated."""
    ells, positions = np.array(table, dtype=float).T
    if not ells[0] - 1e-9 <= ell <= ells[-1] + 1e-9:
        raise SafetyError(
            f"band length ell = {ell * 1e3:.1f} mm is outside the gripper table "
            f"[{ells[0] * 1e3:.1f}, {ells[-1] * 1e3:.1f}] mm; measure more rows of gripper.table"
        )
    return int(round(float(np.interp(ell, ells, positions))))


def gripper_command(position: int, gripper: GripperConfig) -> str:
    """The one line the URCap socket is sent to move to `position` at the configured speed and force."""
    return f"SET POS {int(position)} SPE {gripper.speed} FOR {gripper.force} GTO 1"


def gripper_ell(position: float, table: tuple[tuple[float, int], ...]) -> float:
    """The band length (m) at gripper `position`, the inverse of `gripper_position` (clipped to
    the table)."""
    ells, positions = np.array(table, dtype=float).T
    order = np.argsort(positions)
    return float(np.interp(position, positions[order], ells[order]))


# ---------------------------------------------------------------------------------- geometry


def roll_direction(corners: np.ndarray | None, l: float, w: float, min_aspect: float) -> float:
    """The roll's axis (rad from world +x, in (-pi/2, pi/2]): across the dough's perceived length,
    whose direction is corners[0] -> corners[1] (perception's min-area rectangle, (4, 3) world
    m). A dough rounder than `min_aspect` (l < min_aspect * w) has no axis to speak of: world x,
    the paper's fixed direction."""
    if corners is None or l < min_aspect * w:
        return 0.0
    along = np.asarray(corners[1], dtype=float)[:2] - np.asarray(corners[0], dtype=float)[:2]
    theta = math.atan2(along[1], along[0]) + math.pi / 2
    theta = (theta + math.pi / 2) % math.pi - math.pi / 2  # a roll back and forth: theta ~ theta + pi
    return math.pi / 2 if math.isclose(theta, -math.pi / 2) else theta


def tool_rotvec(direction: float, tool_orientation) -> tuple[float, float, float]:
    """Axis-angle (rad) of the TCP turned about world z by `direction` from `tool_orientation`."""
    rot = Rotation.from_euler("z", direction) * Rotation.from_rotvec(np.asarray(tool_orientation, float))
    return tuple(float(v) for v in rot.as_rotvec())


def roll_plan(
    motion: RollMotion, direction: float, arm: ArmConfig, gripper: GripperConfig, table_z: float
) -> RigPlan:
    """The paper's roll of `motion` across `direction` (rad), as moveL waypoints (see the module
    docstring); `table_z` (m) places the dough's top at table_z + h."""
    rot = tool_rotvec(direction, arm.tool_orientation)
    u = np.array([math.cos(direction), math.sin(direction), 0.0])
    centre = np.array([motion.x, motion.y, motion.z_tip])
    top = table_z + motion.state.h
    above, near = centre.copy(), centre.copy()
    above[2], near[2] = top + arm.safe_height, top + arm.standoff
    half = motion.alpha * motion.action.ell / 2 * u
    fast = arm.approach_speed, arm.approach_acceleration
    press = arm.press_speed, arm.press_acceleration
    roll = arm.roll_speed, arm.roll_acceleration
    # standoff = safe_height: the whole descent at press speed, and no zero-length moves
    in_air = arm.standoff < arm.safe_height
    steps = [
        ("above", above, fast),
        *([("near", near, fast)] if in_air else []),
        ("down", centre, press),
        ("out", centre + half, roll),
        ("back", centre - half, roll),
        ("return", centre, roll),
        ("up", near if in_air else above, press),
        *([("clear", above, fast)] if in_air else []),
        ("park", np.asarray(arm.park, float), fast),
    ]
    return _plan("roll", motion.action.ell, gripper, direction, rot, steps)


def _plan(kind: str, ell: float, gripper: GripperConfig, direction: float, rot, steps: list) -> RigPlan:
    """The step `kind` for band length `ell`: a move to each (label, point, (speed, acceleration))
    of `steps`, the tool turned to `rot`."""
    return RigPlan(
        kind=kind,
        ell=ell,
        gripper_position=gripper_position(ell, gripper.table),
        direction=direction,
        waypoints=tuple(Waypoint(label, (*map(float, p), *rot), v, a) for label, p, (v, a) in steps),
    )


def press_plan(
    kind: str, x: float, y: float, z_tip: float, z_above: float, ell: float, arm: ArmConfig,
    gripper: GripperConfig, park: bool,
) -> RigPlan:  # fmt: skip
    """Straight down at (x, y) from `z_above` to fingertip height `z_tip` and back up (m), the
    fingers along world x; then to the park position if `park`. The "down" waypoint is where the
    frame (palpation) or the force (indenter) is read."""
    rot = tool_rotvec(0.0, arm.tool_orientation)
    fast, slow = (arm.approach_speed, arm.approach_acceleration), (arm.press_speed, arm.press_acceleration)
    steps = [("above", (x, y, z_above), fast), ("down", (x, y, z_tip), slow), ("up", (x, y, z_above), slow)]
    if park:
        steps.append(("park", tuple(arm.park), fast))
    return _plan(kind, ell, gripper, 0.0, rot, steps)


# What to do about a waypoint of each kind of step outside the envelope: a roll or a palpation goes
# where the dough is; the indenter press goes where the rig file says the indenter is.
ENVELOPE_FIX = {
    "roll": "re-centre the dough",
    "palpate": "re-centre the dough",
    "press": "check force.indenter_top (the indenter's apex, m) and that the envelope holds it",
}


def check_path(
    start, plan: RigPlan, envelope: EnvelopeConfig, table_z: float, tip_clearance: float, tcp_offset
) -> None:
    """SafetyError, naming the waypoint and the rule, unless every move of `plan` from the TCP
    pose `start` (6,) stays inside `envelope`, keeps the fingertips `tip_clearance` (m) above the
    table at `table_z` (m), and is reachable by the UR5 along its whole straight line."""
    floor = table_z + tip_clearance
    previous = np.asarray(start, dtype=float)
    if not envelope.contains(previous[:3]):
        raise SafetyError(
            f"the arm's TCP is at ({previous[0]:.3f}, {previous[1]:.3f}, {previous[2]:.3f}) m, outside "
            f"the envelope {envelope.describe()}; jog it into the envelope on the pendant first"
        )
    for w in plan.waypoints:
        x, y, z = w.position
        where = f"{plan.kind} waypoint {w.label} ({x:.3f}, {y:.3f}, {z:.3f}) m"
        if not envelope.contains(w.position):
            raise SafetyError(f"{where} leaves the envelope {envelope.describe()}; {ENVELOPE_FIX[plan.kind]}")
        if z < floor - 1e-9:
            raise SafetyError(
                f"{where}: the fingertips would be {(z - table_z) * 1e3:.1f} mm above the table, "
                f"below the tip clearance of {tip_clearance * 1e3:.1f} mm"
            )
        if not kinematics.segment_reachable(previous, np.asarray(w.pose), tcp_offset):
            raise SafetyError(f"{where}: the UR5 cannot reach the move there (out of reach or singular)")
        previous = np.asarray(w.pose, dtype=float)
