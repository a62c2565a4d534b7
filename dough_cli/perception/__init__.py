"""Perception: the camera model (`camera`), the table plane (`table`) and the depth frame -> dough state
featurisation (`features`)."""

from .camera import deproject, intrinsics, project, transform, world_from_camera
from .features import Features, Perceiver, PerceptionParams, TablePlane, extract_features, extract_state

__all__ = [
    "Features",
    "PerceptionParams",
    "Perceiver",
    "TablePlane",
    "deproject",
    "extract_features",
    "extract_state",
    "intrinsics",
    "project",
    "transform",
    "world_from_camera",
]
