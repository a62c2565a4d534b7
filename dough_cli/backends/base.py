"""The one interface between the loop and a world (simulated, recorded, or real).

A backend hands back depth frames, never states: perception runs on every path. Only the simulator
can also report ground truth, and only tests and reports may look at it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

from ..errors import ActionError, ConfigError
from ..planning.base import action_box, feasible_box
from ..types import ActionBoundsBox, DepthFrame, DoughState, RollAction, RollMotion

if TYPE_CHECKING:
    from ..config import ActionBounds, BackendConfig, DoughConfig, WorkspaceConfig


@runtime_checkable
class Backend(Protocol):
    """reset(seed) starts a fresh dough ball; execute(motion) rolls it and returns the frame after."""

    name: str

    def reset(self, seed: int) -> DepthFrame: ...

    def observe(self) -> DepthFrame: ...

    def execute(self, motion: RollMotion) -> DepthFrame: ...

    def close(self) -> None: ...

    def __enter__(self) -> Backend: ...

    def __exit__(self, *exc) -> None: ...


def state_bounds(state: DoughState, bounds: ActionBounds) -> ActionBoundsBox:
    """The action box `state` allows: ell in [w, ell_max], delta in [delta_min, h - tip_clearance]."""
    return action_box(state, bounds.ell_max, bounds.delta_min, bounds.tip_clearance)


def check_action(action: RollAction, state: DoughState, bounds: ActionBounds) -> None:
    """Raise ActionError (before anything moves) unless `action` lies in the state's bounds."""
    box = feasible_box(state, bounds.ell_max, bounds.delta_min, bounds.tip_clearance)
    if not box.contains(action):
        raise ActionError(
            f"action ell = {action.ell * 1e3:.2f} mm, delta = {action.delta * 1e3:.2f} mm is outside the "
            f"bounds of this state: ell in [{box.ell_lo * 1e3:.2f}, {box.ell_hi * 1e3:.2f}] mm, "
            f"delta in [{box.delta_lo * 1e3:.2f}, {box.delta_hi * 1e3:.2f}] mm"
        )


def roll_motion(
    state: DoughState, action: RollAction, alpha: int, bounds: ActionBounds, workspace: WorkspaceConfig
) -> RollMotion:
    """The paper's roll m(ell, ell, x_h, y_h, z_h - delta), after checking the action's bounds."""
    if alpha not in (-1, 1):
        raise ActionError(f"alpha must be +1 or -1, got {alpha}")
    check_action(action, state, bounds)
    z_top = workspace.table_z + state.h
    return RollMotion(
        action=action, state=state, x=state.x_h, y=state.y_h, z_tip=z_top - action.delta, alpha=alpha
    )


def make_backend(
    cfg: BackendConfig,
    dough: DoughConfig,
    bounds: ActionBounds,
    workspace: WorkspaceConfig,
) -> Backend:
    """Build the configured backend. Imports are lazy: the hardware SDKs load only when asked for."""
    if cfg.kind == "sim":
        from .sim import SimBackend

        return SimBackend(cfg, dough, bounds, workspace)
    if cfg.kind == "replay":
        from .replay import ReplayBackend

        return ReplayBackend(cfg, dough, bounds, workspace)
    if cfg.kind == "hardware":
        import importlib.util

        if importlib.util.find_spec(f"{__package__}.hardware") is None:
            raise ConfigError(
                "backend.kind=hardware: this version has no rig drivers yet (see shared/HARDWARE.md for "
                "the planned ones); use kind sim or replay"
            )
        try:
            from .hardware import HardwareBackend
        except ImportError as exc:
            raise ConfigError(
                f"backend.kind=hardware: the rig drivers are not available ({exc}); install the extra: "
                "pip install -e '.[hardware]'"
            ) from None
        return HardwareBackend(cfg, dough, bounds, workspace)
    raise ConfigError(f"backend.kind: unknown kind {cfg.kind!r}; use sim, replay or hardware")
