"""Where things are: the table, the reachable workspace, and the action bounds of the hand.

Both are checked against each other, and against the fresh ball, wherever a config holds them
together (`rig_problem`), so action bounds that the workspace or the ball cannot use are refused at
load, not discovered ball by ball as `unsafe` or `no_action` endings."""

from __future__ import annotations

from pydantic import Field, field_validator, model_validator

from ..units import MAX_LENGTH_M
from .base import Frozen, Metres, NonNegative, Positive

# The paper's gripper is a Robotiq 2F-85: its fingertips open at most 85 mm, so the band between
# them can be no longer. `ell_max` (configs/actions.yaml: 80 mm) must not exceed it.
GRIPPER_STROKE_M = 0.085


class WorkspaceConfig(Frozen):
    """The reachable table area (paper: about 1 ft x 1 ft) and the table height, world frame (m)."""

    table_z: float = Field(
        0.0,
        ge=-MAX_LENGTH_M,
        le=MAX_LENGTH_M,
        description="height of the table surface in the world frame (m)",
    )
    center: tuple[float, float] = Field(
        (0.45, 0.0), description=f"centre of the workspace on the table (m; within +-{MAX_LENGTH_M:g} m)"
    )
    size: tuple[float, float] = Field(
        (0.3048, 0.3048), description=f"extent along x and y (m; each in (0, {MAX_LENGTH_M:g}])"
    )
    z_clearance: Metres = Field(0.15, description="highest hand position above the table (m)")

    @field_validator("center")
    @classmethod
    def _center_on_a_table(cls, v: tuple[float, float]) -> tuple[float, float]:
        if any(abs(c) > MAX_LENGTH_M for c in v):
            raise ValueError(f"center must lie within +-{MAX_LENGTH_M:g} m, got {v}")
        return v

    @field_validator("size")
    @classmethod
    def _size_physical(cls, v: tuple[float, float]) -> tuple[float, float]:
        if any(not 0 < s <= MAX_LENGTH_M for s in v):
            raise ValueError(f"each extent must lie in (0, {MAX_LENGTH_M:g}] m, got {v}")
        return v

    @property
    def x_range(self) -> tuple[float, float]:
        return (self.center[0] - self.size[0] / 2, self.center[0] + self.size[0] / 2)

    @property
    def y_range(self) -> tuple[float, float]:
        return (self.center[1] - self.size[1] / 2, self.center[1] + self.size[1] / 2)

    @property
    def longest(self) -> float:
        """The longest log that can lie in the workspace along one of its sides (m)."""
        return max(self.size)

    def contains(self, x: float, y: float) -> bool:
        """Whether the table point (x, y) (m, world) lies in the reachable workspace."""
        (x_lo, x_hi), (y_lo, y_hi) = self.x_range, self.y_range
        return x_lo <= x <= x_hi and y_lo <= y <= y_hi

    def describe(self) -> str:
        """The reachable area for messages: "x in [x_lo, x_hi], y in [y_lo, y_hi]" (m)."""
        (x_lo, x_hi), (y_lo, y_hi) = self.x_range, self.y_range
        return f"x in [{x_lo:.3f}, {x_hi:.3f}], y in [{y_lo:.3f}, {y_hi:.3f}]"


class ActionBounds(Frozen):
    """Global action limits; the state narrows them further (ell >= w, delta <= h - tip_clearance)."""

    ell_max: float = Field(
        0.08,
        gt=0,
        le=GRIPPER_STROKE_M,
        description="maximum band length = gripper throw "
        f"(m; at most the gripper's stroke, {GRIPPER_STROKE_M} m)",
    )
    delta_min: Positive = Field(0.005, description="minimum press depth, guarantees contact (m)")
    tip_clearance: NonNegative = Field(
        0.005,
        description="the fingertips stay this far above the table: delta <= h - tip_clearance (m); "
        "0 is the paper's delta <= h",
    )

    @model_validator(mode="after")
    def _order(self) -> ActionBounds:
        if self.delta_min >= self.ell_max:
            raise ValueError("delta_min must be far below ell_max")
        if self.tip_clearance >= self.ell_max:
            raise ValueError("tip_clearance must be far below ell_max")
        return self


def rig_problem(
    bounds: ActionBounds, workspace: WorkspaceConfig, ball_diameter: float | None = None
) -> str | None:
    """Why these action bounds cannot work in this workspace (or on a fresh ball `ball_diameter` m
    across), or None. The band must fit inside the workspace; the ball must fit in it; and a fresh
    ball must allow a roll: ell >= w needs ell_max above its width, delta_min <= h - tip_clearance
    needs delta_min + tip_clearance below its height."""
    side = min(workspace.size)
    mm = 1e3
    if bounds.ell_max >= side:
        return (
            f"bounds.ell_max ({bounds.ell_max * mm:.1f} mm) does not fit the workspace "
            f"({side * mm:.1f} mm on its shorter side); every roll would leave it"
        )
    if ball_diameter is None:
        return None
    if ball_diameter >= side:
        return (
            f"a fresh ball ({ball_diameter * mm:.1f} mm across) does not fit the workspace "
            f"({side * mm:.1f} mm on its shorter side)"
        )
    if bounds.ell_max <= ball_diameter:
        return (
            f"bounds.ell_max ({bounds.ell_max * mm:.1f} mm) is not wider than a fresh ball "
            f"({ball_diameter * mm:.1f} mm across): no roll is allowed (ell >= w)"
        )
    if bounds.delta_min + bounds.tip_clearance >= ball_diameter:
        return (
            "bounds.delta_min + bounds.tip_clearance "
            f"({(bounds.delta_min + bounds.tip_clearance) * mm:.1f} mm) "
            f"is not below the height of a fresh ball ({ball_diameter * mm:.1f} mm): no press is allowed"
        )
    return None


# The fields a config may give by the name of a file ("actions" -> configs/actions.yaml) or a path
# instead of inline, for `project.load_composed`: field -> (kind, model).
RIG_REFERENCES = {"bounds": ("top", ActionBounds), "workspace": ("top", WorkspaceConfig)}
