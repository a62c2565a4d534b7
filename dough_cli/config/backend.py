"""Which world the loop talks to: the simulator, a recorded session, or the real rig."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field

from .base import Frozen, Metres, NonNegative, Positive
from .camera import CameraConfig
from .rig_hardware import (
    ArmConfig,
    CameraCalibrationConfig,
    EnvelopeConfig,
    ForceSensorConfig,
    GripperConfig,
    OperatorConfig,
    RealSenseConfig,
)
from .sim import BandConfig, SimNumerics, SimVariation


class SimBackendConfig(Frozen):
    kind: Literal["sim"] = "sim"
    band: BandConfig = Field(default_factory=BandConfig)
    numerics: SimNumerics = Field(default_factory=SimNumerics)
    variation: SimVariation = Field(default_factory=SimVariation)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    press_speed: Positive = Field(0.010, description="hand speed pressing down (m/s)")
    roll_speed: Positive = Field(0.030, description="hand speed rolling (m/s)")
    indenter_radius: Metres = Field(0.015, description="the rigid hemispherical indenter (paper: 30 mm), m")
    force_sensor_noise: NonNegative = Field(0.02, description="force sensor noise std (Axia80-like), N")


class ReplayBackendConfig(Frozen):
    kind: Literal["replay"] = "replay"
    session: Path = Field(..., description="recorded session folder to replay (every frame kept)")


class HardwareBackendConfig(Frozen):
    """The real rig (UR5, Robotiq 2F-85, SR305, Axia80): configs/backends/rig.yaml, docs/hardware.md.
    `dry_run` drives `dry_run_sim` for the frames and prints the rig commands; it connects to nothing."""

    kind: Literal["hardware"] = "hardware"
    arm: ArmConfig
    gripper: GripperConfig
    camera: RealSenseConfig
    force: ForceSensorConfig | None = Field(None, description="the Axia80 under the indenter (optional)")
    envelope: EnvelopeConfig
    camera_calibration: CameraCalibrationConfig = Field(default_factory=CameraCalibrationConfig)
    operator: OperatorConfig = Field(default_factory=OperatorConfig)
    dry_run: bool = Field(False, description="simulate the frames, print the commands, connect to nothing")
    dry_run_sim: SimBackendConfig = Field(default_factory=SimBackendConfig)


BackendConfig = Annotated[
    SimBackendConfig | ReplayBackendConfig | HardwareBackendConfig, Field(discriminator="kind")
]
