"""Which world the loop talks to: the simulator, a recorded session, or the real rig."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field

from .base import Frozen
from .camera import CameraConfig
from .sim import BandConfig, SimNumerics, SimVariation


class SimBackendConfig(Frozen):
    kind: Literal["sim"] = "sim"
    band: BandConfig = Field(default_factory=BandConfig)
    numerics: SimNumerics = Field(default_factory=SimNumerics)
    variation: SimVariation = Field(default_factory=SimVariation)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    press_speed: float = Field(0.010, gt=0, description="hand speed pressing down (m/s)")
    roll_speed: float = Field(0.030, gt=0, description="hand speed rolling (m/s)")
    indenter_radius: float = Field(
        0.015, gt=0, description="the rigid hemispherical indenter (paper: 30 mm), m"
    )
    force_sensor_noise: float = Field(0.02, ge=0, description="force sensor noise std (Axia80-like), N")


class ReplayBackendConfig(Frozen):
    kind: Literal["replay"] = "replay"
    session: Path = Field(..., description="recorded session folder to replay (every frame kept)")


class HardwareBackendConfig(Frozen):
    kind: Literal["hardware"] = "hardware"
    rig: Path = Field(..., description="rig description (hosts, calibration, envelope)")


BackendConfig = Annotated[
    SimBackendConfig | ReplayBackendConfig | HardwareBackendConfig, Field(discriminator="kind")
]
