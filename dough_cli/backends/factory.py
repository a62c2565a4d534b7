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
    dough: DoughConfig,
    bounds: ActionBounds,
    workspace: WorkspaceConfig,
) -> Backend:
    """Build the configured backend (`cfg.kind`: sim, replay or hardware)."""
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
                "backend.kind=hardware: this version has no rig drivers yet; use kind sim or replay"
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
