"""The real rig behind the Backend protocol: the UR5, the Robotiq 2F-85 with the band hand, the SR305
and the Axia80 (`Palpates`, `PressesIndenter`), or, with `dry_run`, the simulator for the frames
and the rig's commands printed instead of sent (no connection is opened, no SDK imported).

Every step is planned (plan.py) and checked before anything is sent: the action against the
state's bounds (ActionError), then every waypoint against the workspace, the envelope, the tip
clearance and the UR5's reach (SafetyError), then, on the rig, the controller's own safety limits
(SafetyError); only then the gripper moves and the arm runs. A fault on the way (a protective
stop, a silent device, a gripper fault) is a one-line HardwareError naming the device; what was
recorded before stays recorded.

The roll runs across the dough's perceived axis: the backend perceives the frame it handed out
last (the one the motion was chosen from) and rolls perpendicular to its min-area rectangle's
length (plan.roll_direction), not along world x as the simulator does.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...config import ActionBounds, DoughConfig, WorkspaceConfig
from ...config.backend import HardwareBackendConfig
from ...config.rig_hardware import OperatorConfig
from ...errors import ConfigError, HardwareError, PerceptionError, SafetyError
from ...perception.features import extract_features
from ...perception.params import DEFAULT_PARAMS
from ...perception.table import fit_frame_plane
from ...types import DepthFrame, RigReading, RollMotion
from ..base import Lifecycle, check_action
from . import plan as rig_plan
from .dry_run import DryRunLog

MAX_TABLE_TILT = np.radians(2.0)  # the camera's table must be this level in the base frame


@dataclass
class RigDevices:
    """The connected devices; `force` is None without a force sensor."""

    arm: object
    gripper: object
    camera: object
    force: object | None = None

    def close(self) -> None:
        for device in (self.camera, self.gripper, self.force, self.arm):
            if device is not None:
                with contextlib.suppress(Exception):  # closing everything that was opened matters more
                    device.close()


def connect_rig(cfg: HardwareBackendConfig) -> RigDevices:
    """Connect every device of `cfg`, each within its deadline; on the first failure the ones
    already connected are closed and its HardwareError (or ConfigError: a missing SDK) goes on."""
    from .arm import UR5Arm
    from .camera import RealSenseCamera
    from .force import Axia80
    from .gripper import RobotiqGripper

    devices = RigDevices(arm=None, gripper=None, camera=None)  # filled in as each one connects
    try:
        devices.arm = UR5Arm(cfg.arm)
        devices.gripper = RobotiqGripper(cfg.gripper)
        if cfg.gripper.activate:
            devices.gripper.activate()
        devices.camera = RealSenseCamera(cfg.camera)
        devices.force = Axia80(cfg.force) if cfg.force is not None else None
        return devices
    except BaseException:
        devices.close()
        raise


def terminal_operator(cfg: OperatorConfig) -> Callable[[str], None]:
    """How a reset waits for the person at the rig: Enter on a terminal (`prompt`), or not at all.
    ConfigError at once (before anything connects or moves) for `prompt` without a terminal."""
    if cfg.reset == "none":
        return lambda message: None
    if not sys.stdin or not sys.stdin.isatty():
        raise ConfigError(
            "operator.reset = prompt needs a terminal to wait on; run from one, or set operator.reset: "
            "none in the rig file to start without waiting"
        )

    return lambda message: press_enter(f"{message} [Enter]")


def press_enter(prompt: str) -> None:
    """Show `prompt` and wait for Enter; ConfigError when the input ends instead (Ctrl-D, or stdin
    not a terminal), which Python would raise as an EOFError."""
    try:
        input(f"{prompt} ")
    except EOFError:
        raise ConfigError(
            f"the input ended (Ctrl-D, or no terminal) while waiting for Enter: {prompt}; run it again "
            "from a terminal"
        ) from None


def _check_envelope(cfg: HardwareBackendConfig, workspace: WorkspaceConfig, bounds: ActionBounds) -> None:
    """ConfigError, before anything connects or moves, for an envelope that leaves out the park
    position (every step ends there) or the workspace's centre at the lowest fingertip height (where
    the operator puts each fresh ball: every roll would be refused)."""
    envelope, park = cfg.envelope, cfg.arm.park
    if not envelope.contains(park):
        raise ConfigError(
            f"arm.park ({park[0]:.3f}, {park[1]:.3f}, {park[2]:.3f}) m is outside the envelope "
            f"{envelope.describe()}; move arm.park into the envelope or widen it, both in metres "
            "(docs/hardware.md, step 9)"
        )
    x, y = workspace.center
    z = workspace.table_z + bounds.tip_clearance
    if not envelope.contains((x, y, z)):
        raise ConfigError(
            f"the envelope {envelope.describe()} leaves out the workspace centre ({x:.3f}, {y:.3f}) m at "
            f"the lowest fingertip height {z:.3f} m, where every roll begins; widen it to hold the "
            f"workspace {workspace.describe()} and room for the rolls (docs/hardware.md, step 9)"
        )


class HardwareBackend(Lifecycle):
    """The rig (or its dry run). Built by `make_backend` for `kind: hardware`; connecting happens
    here, unless `devices` are given (tests give loopback fakes behind the real clients)."""

    name = "hardware"

    def __init__(
        self, cfg: HardwareBackendConfig, dough: DoughConfig | None, bounds: ActionBounds,
        workspace: WorkspaceConfig, *, devices: RigDevices | None = None,
        operator: Callable[[str], None] | None = None, note: Callable[[str], None] | None = None,
    ) -> None:  # fmt: skip
        self.cfg, self.dough, self.bounds, self.workspace = cfg, dough, bounds, workspace
        table = cfg.gripper.table
        if table[-1][0] < bounds.ell_max - 1e-9:
            raise ConfigError(
                f"gripper.table reaches ell = {table[-1][0] * 1e3:.1f} mm, but bounds.ell_max = "
                f"{bounds.ell_max * 1e3:.1f} mm; measure the table up to ell_max or lower ell_max"
            )
        _check_envelope(cfg, workspace, bounds)
        self.dry_run = cfg.dry_run
        self._note = note or (lambda line: print(line, flush=True))
        self._operator = operator or (
            (lambda message: self._note(f"dry run: would wait for the operator: {message}"))
            if cfg.dry_run
            else terminal_operator(cfg.operator)
        )
        self._sim = None
        self._devices: RigDevices | None = None
        if cfg.dry_run:
            from ..sim import SimBackend

            self._sim = SimBackend(cfg.dry_run_sim, dough, bounds, workspace)
            self._dry_log = DryRunLog(cfg, workspace.table_z, bounds.tip_clearance)
        else:
            self._devices = devices if devices is not None else connect_rig(cfg)
        self._frame: DepthFrame | None = None
        self._reading: RigReading | None = None  # of the last roll
        self._gripper_status = None  # the gripper's, once its last move ended (the rig only)
        self._sent = False  # whether the last plan got past its checks to the devices
        # the dry run's TCP: it starts parked, and every plan leaves it at its last waypoint
        self._dry_pose = np.array([*cfg.arm.park, *rig_plan.tool_rotvec(0.0, cfg.arm.tool_orientation)])

    # ------------------------------------------------------------------ Backend protocol
    def reset(self, seed: int) -> DepthFrame:
        """Park the arm out of view, have a fresh ball placed (the operator), look. The seed only
        matters to the dry run's simulator: a real ball is what the operator puts down."""
        dough = self._check_dough()
        self._frame, self._reading = None, None
        self._go_park()
        self._operator(
            f"place a fresh ball of dough {dough.name} near the workspace centre "
            f"({self.workspace.center[0]:.3f}, {self.workspace.center[1]:.3f}) m"
        )
        frame = self._sim.reset(seed) if self._sim is not None else self._devices.camera.capture()
        self._check_table(frame)
        self._frame = frame
        return frame

    def observe(self) -> DepthFrame:
        self._started(self._frame)
        self._frame = self._sim.observe() if self._sim is not None else self._devices.camera.capture()
        return self._frame

    def execute(self, motion: RollMotion) -> DepthFrame:
        self._started(self._frame)
        self._reading, self._sent = None, False
        check_action(motion.action, motion.state, self.bounds)
        direction = self._direction()
        plan = rig_plan.roll_plan(motion, direction, self.cfg.arm, self.cfg.gripper, self.workspace.table_z)
        for w in plan.waypoints:
            if w.label in ("down", "out", "back", "return") and not self.workspace.contains(*w.position[:2]):
                raise SafetyError(
                    f"roll waypoint {w.label} ({w.position[0]:.3f}, {w.position[1]:.3f}) m leaves the "
                    f"workspace {self.workspace.describe()}; re-centre the dough"
                )
        actual: list = []
        try:
            self._send(plan, moved=lambda w: actual.append(self._devices.arm.tcp_pose()[:3]))
            self._frame = self._sim.execute(motion) if self._sim is not None else self._capture_after("roll")
        finally:  # a roll a fault cut short is read too: where the arm got to matters most then
            if self._sent:
                self._reading = self._read(plan, actual)
        return self._frame

    def rig_reading(self) -> RigReading | None:
        """What the rig reported of the last roll that sent anything, a roll a fault cut short
        included (None before one, after a reset, or after a roll refused before it moved)."""
        return self._reading

    def _read(self, plan: rig_plan.RigPlan, actual: list) -> RigReading:
        """The reading of `plan` as far as it ran: the TCP reported after each move that ended (NaN
        for the rest, and throughout a dry run) and the gripper's status after its move."""
        reached = np.full((len(plan.waypoints), 3), np.nan)
        reached[: len(actual)] = np.asarray(actual, dtype=float).reshape(-1, 3)
        gripper = self._gripper_status
        return RigReading(
            labels=tuple(w.label for w in plan.waypoints),
            commanded=np.array([w.position for w in plan.waypoints], dtype=float), actual=reached,
            requested=plan.gripper_position, position=None if gripper is None else gripper.pos,
            object=None if gripper is None else gripper.obj,
        )  # fmt: skip

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._sim is not None:
            for line in self._dry_log.summary():
                self._note(f"dry run: {line}")
            self._sim.close()
        if self._devices is not None:
            self._devices.close()

    # ------------------------------------------------------------------ capabilities
    def palpate(self, x: float, y: float, z_tip: float, ell: float) -> DepthFrame:
        """Press the band straight down at (x, y) to fingertip height z_tip (m, world) and return the
        frame taken while pressed; then up and out of view."""
        self._started(self._frame)
        if not self.workspace.contains(x, y):
            raise SafetyError(f"palpation point ({x:.3f}, {y:.3f}) m is outside the workspace")
        top = self.workspace.table_z + extract_features(self._frame).state.h
        z_above = max(z_tip, top) + self.cfg.arm.safe_height
        plan = rig_plan.press_plan(
            "palpate", x, y, z_tip, z_above, ell, self.cfg.arm, self.cfg.gripper, park=True
        )
        if self._sim is not None:
            self._send(plan)
            return self._sim.palpate(x, y, z_tip, ell)
        captured: list[DepthFrame] = []
        self._send(plan, at={"down": lambda: captured.append(self._capture_after("press"))})
        return captured[0]

    def press_indenter(self, ell: float, delta: float) -> float:
        """Press the band `delta` (m) past the indenter's apex and read the force sensor (N): bias
        with the band above it, press, average, lift."""
        self._check_open()
        force_cfg = self.cfg.force
        if force_cfg is None:
            raise ConfigError(
                "the rig file has no force sensor (force:); the indenter press needs the Axia80"
            )
        if not 0.0 < ell <= self.bounds.ell_max:
            raise SafetyError(f"indenter press: ell = {ell * 1e3:.1f} mm must lie in (0, ell_max]")
        x, y, top = force_cfg.indenter_top
        plan = rig_plan.press_plan(
            "press", x, y, top - delta, top + self.cfg.arm.safe_height, ell, self.cfg.arm, self.cfg.gripper,
            park=False,
        )  # fmt: skip
        if self._sim is not None:
            self._send(plan)
            force = self._sim.press_indenter(ell, delta)
            if force > force_cfg.max_force:  # the rig's force limit, which the dry run would not meet
                self._note(
                    f"dry run: the simulated press force {force:.2f} N (ell {ell * 1e3:.1f} mm, delta "
                    f"{delta * 1e3:.1f} mm) is over force.max_force {force_cfg.max_force:g} N: on the rig "
                    "the arm is stopped there, and the command ends"
                )
            return force
        sensor = self._devices.force
        readings: list[float] = []

        def limit() -> None:
            if sensor.force_magnitude(samples=1) > force_cfg.max_force:
                raise HardwareError(
                    # raised before the stop is sent: the arm adds that stopL got no answer, if so
                    f"force sensor {force_cfg.host}: over {force_cfg.max_force:g} N while pressing, so the "
                    "arm was sent stopL; check indenter_top and the band"
                )

        self._send(
            plan,
            at={"above": sensor.bias, "down": lambda: readings.append(sensor.press_force())},
            guard=limit,
        )
        return readings[0]

    # ------------------------------------------------------------------ the rig's commands
    def _send(
        self, plan: rig_plan.RigPlan, at: dict | None = None, guard: Callable[[], None] | None = None,
        moved: Callable | None = None,
    ) -> None:  # fmt: skip
        """Check `plan` from where the arm is, then (rig) gripper and arm, or (dry run) print it;
        `moved` (the rig only) hears each move as it ends."""
        arm_cfg = self.cfg.arm
        start = self._dry_pose if self._sim is not None else self._devices.arm.tcp_pose()
        rig_plan.check_path(
            start, plan, self.cfg.envelope, self.workspace.table_z, self.bounds.tip_clearance, arm_cfg.tcp
        )
        if self._sim is not None:
            for line in plan.lines():
                self._note(f"dry run: {line}")
            self._note("dry run: (the controller's isPoseWithinSafetyLimits is asked on the rig only)")
            self._dry_log.add(start, plan)
            self._sent = True
        else:
            arm = self._devices.arm
            arm.check_poses(plan.waypoints)
            self._gripper_status, self._sent = None, True  # from here on the rig may move
            if plan.gripper_position >= 0:
                self._gripper_status = self._devices.gripper.move(plan.gripper_position)
            arm.run(plan.waypoints, at=at, guard=guard, moved=moved)
        self._dry_pose = np.asarray(plan.waypoints[-1].pose, dtype=float)

    def _go_park(self) -> None:
        """Up (if below the park height) and to the park position, out of the camera's view."""
        arm_cfg = self.cfg.arm
        rot = rig_plan.tool_rotvec(0.0, arm_cfg.tool_orientation)
        park = np.asarray(arm_cfg.park, dtype=float)
        here = self._dry_pose if self._sim is not None else self._devices.arm.tcp_pose()
        fast = arm_cfg.approach_speed, arm_cfg.approach_acceleration
        steps = [rig_plan.Waypoint("park", (*park, *rot), *fast)]
        if here[2] < park[2] - 1e-6:  # straight up first, the tool turned as it is: clear of the dough
            lift = tuple(float(v) for v in (here[0], here[1], park[2], *here[3:]))
            steps.insert(0, rig_plan.Waypoint("lift", lift, *fast))
        plan = rig_plan.RigPlan("park", ell=0.0, gripper_position=-1, direction=0.0, waypoints=tuple(steps))
        self._send(plan)

    def _capture_after(self, step: str) -> DepthFrame:
        """The camera's frame after the `step`'s moves ran. Its HardwareError says that they ran:
        the dough is no longer as the last recorded frame shows it, and this step is not recorded."""
        try:
            return self._devices.camera.capture()
        except HardwareError as exc:
            raise HardwareError(
                f"the {step} ran, but no frame came after it ({exc}); that {step} is not recorded"
            ) from None

    # ------------------------------------------------------------------ perception on our frames
    def _direction(self) -> float:
        """Across the perceived log axis of the last frame (rad from world x); world x for a ball
        or a frame perception cannot read."""
        try:
            found = extract_features(self._frame)
        except PerceptionError:
            return 0.0
        state = found.state
        return rig_plan.roll_direction(found.corners, state.l, state.w, self.cfg.arm.axis_min_aspect)

    def _check_table(self, frame: DepthFrame) -> None:
        """SafetyError unless the table the camera sees (through the calibrated extrinsics) is level
        and at workspace.table_z: otherwise every height the rig presses to would be off."""
        try:
            plane = fit_frame_plane(
                frame.depth, frame.depth_scale, frame.intrinsics, np.asarray(frame.world_from_camera),
                DEFAULT_PARAMS, np.random.default_rng(0),
            )  # fmt: skip
        except PerceptionError as exc:
            raise SafetyError(f"the camera sees no table ({exc}); nothing moved") from None
        n = plane.normal
        cx, cy = self.workspace.center
        tilt = float(np.arccos(min(abs(n[2]), 1.0)))
        z = (plane.offset - n[0] * cx - n[1] * cy) / n[2]
        tol = self.cfg.envelope.table_tolerance
        if tilt > MAX_TABLE_TILT or abs(z - self.workspace.table_z) > tol:
            raise SafetyError(
                f"the camera sees the table at z = {z:.4f} m, tilted {np.degrees(tilt):.2f} deg, but "
                f"workspace.table_z = {self.workspace.table_z:.4f} m (tolerance {tol * 1e3:.1f} mm); "
                "recalibrate the camera (dough rig calibrate-camera) or correct table_z"
            )
