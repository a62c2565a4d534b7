"""Where things are: the table, the reachable workspace, and the action bounds of the hand."""

from __future__ import annotations

from pydantic import Field, model_validator

from .base import Frozen


class WorkspaceConfig(Frozen):
    """The reachable table area (paper: about 1 ft x 1 ft) and the table height, world frame (m)."""

    table_z: float = Field(0.0, description="height of the table surface in the world frame (m)")
    center: tuple[float, float] = Field((0.45, 0.0), description="centre of the workspace on the table (m)")
    size: tuple[float, float] = Field((0.3048, 0.3048), description="extent along x and y (m)")
    z_clearance: float = Field(0.15, gt=0, description="highest hand position above the table (m)")

    @property
    def x_range(self) -> tuple[float, float]:
        return (self.center[0] - self.size[0] / 2, self.center[0] + self.size[0] / 2)

    @property
    def y_range(self) -> tuple[float, float]:
        return (self.center[1] - self.size[1] / 2, self.center[1] + self.size[1] / 2)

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

    ell_max: float = Field(0.08, gt=0, description="maximum band length = gripper throw (m)")
    delta_min: float = Field(0.005, gt=0, description="minimum press depth, guarantees contact (m)")
    tip_clearance: float = Field(
        0.005,
        ge=0,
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
