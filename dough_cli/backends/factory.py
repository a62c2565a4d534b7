"""Building the configured backend: the one place that knows every kind. Imports are lazy, so the
hardware SDKs load only when a hardware backend is asked for."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import ConfigError
from .base import Backend

if TYPE_CHECKING:
    from ..config import ActionBounds, BackendConfig, DoughConfig, WorkspaceConfig


def make_backend(
    cfg: BackendConfig,
    dough: DoughConfig | None,
    bounds: ActionBounds,
    workspace: WorkspaceConfig,
) -> Backend:
    """Build the configured backend (`cfg.kind`: sim, replay or hardware) around balls of `dough`;
    None builds a world without one, for the force sensor's indenter alone (reset is refused, and a
    replay is not checked against the dough it recorded)."""
    if cfg.kind == "sim":
        from .sim import SimBackend

        return SimBackend(cfg, dough, bounds, workspace)
    if cfg.kind == "replay":
        from .replay import ReplayBackend

        return ReplayBackend(cfg, dough, bounds, workspace)
    if cfg.kind == "hardware":
        # The SDKs load when a device is built (hardware/sdk.py); a missing one is a one-line
        # ConfigError with the install command there. A dry run needs none of them.
        from .hardware import HardwareBackend

        return HardwareBackend(cfg, dough, bounds, workspace)
    raise ConfigError(f"backend.kind: unknown kind {cfg.kind!r}; use sim, replay or hardware")
