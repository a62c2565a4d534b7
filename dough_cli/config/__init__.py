"""Typed configuration. Every model is frozen and forbids unknown fields; see `base.load_config`."""

from .backend import BackendConfig, ReplayBackendConfig, SimBackendConfig
from .base import load_config, read_yaml, validate
from .camera import CameraConfig
from .collect import FramePolicy
from .dough import DoughConfig
from .planning import RollConfig
from .rig import ActionBounds, WorkspaceConfig
from .sim import BandConfig, MaterialConfig, SimNumerics

__all__ = [
    "FramePolicy",
    "RollConfig",
    "ActionBounds",
    "BackendConfig",
    "BandConfig",
    "CameraConfig",
    "DoughConfig",
    "MaterialConfig",
    "ReplayBackendConfig",
    "SimBackendConfig",
    "SimNumerics",
    "WorkspaceConfig",
    "load_config",
    "read_yaml",
    "validate",
]
