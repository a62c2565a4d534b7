"""`dough rig check`: connect to each device of the rig, read its state, move nothing.

The arm is read through the RTDE receive interface only (no control script is uploaded, nothing
can move); the gripper is asked its status (never activated: activation moves the fingers); the
camera streams one observation; the force sensor streams and is averaged. Each device gets one
line, whether it answered or not, and each fails within its configured deadline. The offline
checks (the park position inside the envelope and reachable) need no device.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...config.backend import HardwareBackendConfig
from ...errors import DoughError, HardwareError
from . import kinematics
from .plan import tool_rotvec


@dataclass(frozen=True)
class DeviceReport:
    """One device's line: ok, what it said (or the one-line error), and the error's exit code."""

    device: str
    ok: bool
    text: str
    exit_code: int = 0

    def line(self) -> str:
        return f"{self.device:<7} {'ok  ' if self.ok else 'FAIL'}  {self.text}"


def _arm(cfg: HardwareBackendConfig, receive_factory) -> str:
    from .arm import UR5Arm, build_receive

    arm = UR5Arm(cfg.arm, control=False, receive_factory=receive_factory or build_receive)
    try:
        state = arm.state()
    finally:
        arm.close()
    inside = cfg.envelope.contains(state.pose[:3])
    return state.describe() + ("" if inside else f"; OUTSIDE the envelope {cfg.envelope.describe()}")


def _gripper(cfg: HardwareBackendConfig) -> str:
    from .gripper import RobotiqGripper

    gripper = RobotiqGripper(cfg.gripper)
    try:
        return gripper.status().describe()
    finally:
        gripper.close()


def _camera(cfg: HardwareBackendConfig) -> str:
    from .camera import RealSenseCamera

    camera = RealSenseCamera(cfg.camera)
    try:
        frame = camera.capture()
        valid = float((frame.depth > 0).mean())
        return f"{camera.describe()}; {valid:.0%} of the pixels have depth"
    finally:
        camera.close()


def _force(cfg: HardwareBackendConfig) -> str:
    from .force import Axia80

    sensor = Axia80(cfg.force)
    try:
        return sensor.describe()
    finally:
        sensor.close()


def _offline(cfg: HardwareBackendConfig) -> str:
    park = np.array([*cfg.arm.park, *tool_rotvec(0.0, cfg.arm.tool_orientation)])
    if not cfg.envelope.contains(park[:3]):
        raise HardwareError(
            f"the park position {tuple(cfg.arm.park)} is outside the envelope {cfg.envelope.describe()}"
        )
    if not kinematics.reachable(park, cfg.arm.tcp):
        raise HardwareError(
            f"the UR5 cannot reach the park position {tuple(cfg.arm.park)} with the configured TCP"
        )
    top = cfg.force.indenter_top if cfg.force is not None else None
    note = (
        ""
        if top is None or cfg.envelope.contains(top)
        else f"; the indenter top {top} is OUTSIDE the envelope"
    )
    return f"park position inside the envelope and reachable; envelope {cfg.envelope.describe()}{note}"


def check_rig(cfg: HardwareBackendConfig, *, receive_factory: Callable | None = None) -> list[DeviceReport]:
    """One report per device (arm, gripper, camera, force if configured) and one of the offline
    checks; every device is tried even when an earlier one failed."""
    checks: list[tuple[str, Callable[[], str]]] = [
        ("arm", lambda: _arm(cfg, receive_factory)),
        ("gripper", lambda: _gripper(cfg)),
        ("camera", lambda: _camera(cfg)),
    ]
    if cfg.force is not None:
        checks.append(("force", lambda: _force(cfg)))
    checks.append(("config", lambda: _offline(cfg)))
    reports = []
    for device, run in checks:
        try:
            reports.append(DeviceReport(device, True, run()))
        except DoughError as exc:
            reports.append(DeviceReport(device, False, str(exc), exc.exit_code))
    return reports
