"""The UR5 through ur-rtde 1.6.5: our adapter around `rtde_control.RTDEControlInterface` (moves)
and `rtde_receive.RTDEReceiveInterface` (state).

- Construction: the controller is probed first in plain Python with deadlines (rtde_probe.py),
  then the interfaces are built under a watchdog (their constructors have no timeout).
- Every move is `moveL(pose, speed, acceleration, asynchronous=True)`, then polled: the safety
  status (a protective or emergency stop does not raise in ur-rtde: moveL returns False or the
  move just ends), that the control script still runs, an optional guard (the force limit), and
  a deadline (the move's planned time plus a margin). The end pose is checked against the target.
- Ctrl-C during a move stops the arm (`stopL`) before the KeyboardInterrupt goes on.
- Every pose is asked `isPoseWithinSafetyLimits` before the first of a step's moves is sent.

Tests substitute the two ur-rtde classes (`control_factory`, `receive_factory`); nothing here
knows about them.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ...config.rig_hardware import ArmConfig
from ...errors import HardwareError, SafetyError
from . import rtde_probe, sdk
from .plan import Waypoint
from .rtde_probe import ROBOT_MODES, SAFE_MODES, SAFETY_MODES

POLL = 0.01  # s between status reads while a move runs
START_GRACE = 0.25  # s a move may take to show as running after moveL returned
WATCHDOG_SLACK = 10.0  # s the SDK constructors get beyond the probe's timeout


@dataclass(frozen=True)
class ArmState:
    """The controller's state: TCP pose (x, y, z m, axis-angle rad), joint angles (rad), modes."""

    pose: tuple[float, ...]
    q: tuple[float, ...]
    robot_mode: int
    safety_mode: int
    protective_stop: bool
    emergency_stop: bool

    def describe(self) -> str:
        pose = ", ".join(f"{v:+.4f}" for v in self.pose)
        stops = " PROTECTIVE STOP" * self.protective_stop + " EMERGENCY STOP" * self.emergency_stop
        return (
            f"robot mode {ROBOT_MODES.get(self.robot_mode, self.robot_mode)}, safety mode "
            f"{SAFETY_MODES.get(self.safety_mode, self.safety_mode)}{stops}, TCP [{pose}]"
        )


def build_receive(cfg: ArmConfig):
    """The SDK's receive interface for `cfg.host`, after the probe, under the watchdog."""
    receive_mod = sdk.rtde_receive()
    rtde_probe.read_controller(cfg.host, cfg.connect_timeout)
    seconds = cfg.connect_timeout + WATCHDOG_SLACK
    with rtde_probe.watchdog(seconds, _stuck(cfg, "RTDE receive interface", seconds)):
        try:
            return receive_mod.RTDEReceiveInterface(cfg.host, cfg.rtde_frequency, list(rtde_probe.VARIABLES))
        except RuntimeError as exc:
            raise HardwareError(
                f"arm {cfg.host}: RTDE receive interface failed ({exc}); check the controller"
            ) from None


def build_control(cfg: ArmConfig):
    """The SDK's control interface for `cfg.host` (it uploads its script and starts it), after
    probing the dashboard and that the robot is running with normal safety, under the watchdog."""
    control_mod, _ = sdk.rtde()
    state = rtde_probe.read_controller(cfg.host, cfg.connect_timeout)
    if state.robot_mode != rtde_probe.RUNNING:
        raise HardwareError(
            f"arm {cfg.host}: robot mode {ROBOT_MODES.get(state.robot_mode, state.robot_mode)}; power it on "
            "and release the brakes on the pendant (robot mode RUNNING)"
        )
    if state.safety_mode not in SAFE_MODES:
        raise HardwareError(
            f"arm {cfg.host}: safety mode {SAFETY_MODES.get(state.safety_mode, state.safety_mode)}; clear "
            "the stop on the pendant first"
        )
    rtde_probe.dashboard_hello(cfg.host, cfg.connect_timeout)
    seconds = cfg.connect_timeout + WATCHDOG_SLACK
    with rtde_probe.watchdog(seconds, _stuck(cfg, "RTDE control interface", seconds)):
        try:
            return control_mod.RTDEControlInterface(cfg.host, cfg.rtde_frequency)
        except RuntimeError as exc:
            raise HardwareError(
                f"arm {cfg.host}: RTDE control interface failed ({exc}); the robot must be in remote "
                "control (e-Series) and no other program may hold it"
            ) from None


def _stuck(cfg: ArmConfig, what: str, seconds: float) -> str:
    return (
        f"arm {cfg.host}: the {what} did not finish connecting within {seconds:g} s (the controller "
        "answered the probe, then went silent); the process was stopped. Check the controller, then rerun"
    )


class UR5Arm:
    """The arm: `state()`, `check_poses()`, `move()`/`run()`, `stop()`, `close()`. With
    `control=False` only the receive side is built (dough rig check, camera calibration): it
    reads the state and can move nothing."""

    def __init__(
        self,
        cfg: ArmConfig,
        *,
        control: bool = True,
        control_factory: Callable[[ArmConfig], object] = build_control,
        receive_factory: Callable[[ArmConfig], object] = build_receive,
    ) -> None:
        self.cfg = cfg
        self.where = f"arm {cfg.host}"
        self._control = None
        self._receive = receive_factory(cfg)
        if control:
            try:
                self._control = control_factory(cfg)
                if not self._control.setTcp(list(cfg.tcp)):
                    raise HardwareError(f"{self.where}: setTcp was refused; check the controller")
                if not self._control.setPayload(cfg.payload_kg, list(cfg.payload_cog)):
                    raise HardwareError(f"{self.where}: setPayload was refused; check the controller")
            except BaseException:
                self.close()
                raise

    # ------------------------------------------------------------------ state
    def state(self) -> ArmState:
        r = self._receive
        try:
            return ArmState(
                pose=tuple(float(v) for v in r.getActualTCPPose()),
                q=tuple(float(v) for v in r.getActualQ()),
                robot_mode=int(r.getRobotMode()),
                safety_mode=int(r.getSafetyMode()),
                protective_stop=bool(r.isProtectiveStopped()),
                emergency_stop=bool(r.isEmergencyStopped()),
            )
        except RuntimeError as exc:
            raise HardwareError(
                f"{self.where}: cannot read the robot state ({exc}); check the network"
            ) from None

    def tcp_pose(self) -> np.ndarray:
        """Shape (6,): the TCP pose now (m, rad)."""
        return np.asarray(self.state().pose, dtype=float)

    def _require_control(self):
        if self._control is None:
            raise HardwareError(f"{self.where}: connected read-only (no control interface); nothing can move")
        return self._control

    def _check_safe(self, doing: str) -> None:
        s = self.state()
        if s.protective_stop or s.emergency_stop or s.safety_mode not in SAFE_MODES:
            kind = (
                "emergency stop"
                if s.emergency_stop
                else "protective stop"
                if s.protective_stop
                else "safety stop"
            )
            raise HardwareError(
                f"{self.where}: {kind} {doing} (safety mode "
                f"{SAFETY_MODES.get(s.safety_mode, s.safety_mode)}); "
                "nothing more was sent. Check for a collision, clear it on the pendant, then rerun"
            )

    # ------------------------------------------------------------------ motion
    def check_poses(self, waypoints: Sequence[Waypoint]) -> None:
        """SafetyError unless the controller accepts every pose (`isPoseWithinSafetyLimits`: its
        safety planes, TCP orientation limits and reach), asked before anything moves."""
        control = self._require_control()
        for w in waypoints:
            try:
                ok = control.isPoseWithinSafetyLimits(list(w.pose))
            except RuntimeError as exc:
                raise HardwareError(f"{self.where}: safety-limit check failed ({exc})") from None
            if not ok:
                x, y, z = w.pose[:3]
                raise SafetyError(
                    f"waypoint {w.label} ({x:.3f}, {y:.3f}, {z:.3f}) m is outside the robot's safety limits "
                    "(isPoseWithinSafetyLimits); nothing moved. Check the envelope against the safety planes"
                )

    def planned_time(self, start: np.ndarray, w: Waypoint) -> float:
        """Seconds a trapezoidal move from `start` to `w` takes (distance / speed + speed / accel)."""
        distance = float(np.linalg.norm(np.asarray(w.pose[:3]) - start[:3]))
        return distance / w.speed + w.speed / w.acceleration

    def move(self, w: Waypoint, guard: Callable[[], None] | None = None) -> None:
        """One moveL to `w`, watched until it ends (see the module docstring). `guard` is called
        every poll; whatever it raises stops the arm and goes on."""
        control = self._require_control()
        doing = f"before the {w.label} move"
        self._check_safe(doing)
        start = self.tcp_pose()
        deadline = time.monotonic() + self.planned_time(start, w) + self.cfg.move_timeout_margin
        t0 = time.monotonic()
        try:
            if not control.moveL(list(w.pose), w.speed, w.acceleration, True):
                self._check_safe(f"during the {w.label} move")
                raise HardwareError(
                    f"{self.where}: moveL to {w.label} was refused (the control script is not running); "
                    "check the pendant for a stop or a popup, then rerun"
                )
            while True:
                time.sleep(POLL)
                self._check_safe(f"during the {w.label} move")
                if not control.isProgramRunning():
                    raise HardwareError(
                        f"{self.where}: the control script stopped during the {w.label} move; check the "
                        "pendant's log, then rerun"
                    )
                if guard is not None:
                    guard()
                running = control.getAsyncOperationProgressEx().isAsyncOperationRunning()
                if not running and (time.monotonic() - t0 > START_GRACE or self._at(w)):
                    break
                if time.monotonic() > deadline:
                    raise HardwareError(
                        f"{self.where}: the {w.label} move did not finish within "
                        f"{deadline - t0:.1f} s; the arm was stopped. Check the speed slider on the pendant"
                    )
        except BaseException:  # a fault, the guard, Ctrl-C: stop before anything else happens
            self.stop()
            raise
        self._check_safe(f"at the end of the {w.label} move")
        if not self._at(w):
            p = self.tcp_pose()
            miss = float(np.linalg.norm(p[:3] - np.asarray(w.pose[:3])))
            raise HardwareError(
                f"{self.where}: the {w.label} move ended {miss * 1e3:.1f} mm from its target; check for an "
                "obstacle or a stop on the pendant"
            )

    def _at(self, w: Waypoint) -> bool:
        p = self.tcp_pose()
        return float(np.linalg.norm(p[:3] - np.asarray(w.pose[:3]))) <= self.cfg.position_tolerance

    def run(
        self,
        waypoints: Sequence[Waypoint],
        at: dict[str, Callable[[], None]] | None = None,
        guard: Callable[[], None] | None = None,
    ) -> None:
        """The moves in order; after the move labelled k, `at[k]()` runs (a frame, a force reading,
        a bias) with the arm at rest there, after `settle_time`."""
        for w in waypoints:
            self.move(w, guard if w.label == "down" else None)
            if at and w.label in at:
                time.sleep(self.cfg.settle_time)
                at[w.label]()

    def stop(self) -> None:
        """Decelerate the tool to rest now (stopL); never raises."""
        if self._control is not None:
            with contextlib.suppress(Exception):
                self._control.stopL(self.cfg.stop_deceleration)

    def close(self) -> None:
        """Stop the control script and disconnect both interfaces; idempotent, never raises."""
        control, receive, self._control, self._receive = self._control, self._receive, None, None
        for call in (
            getattr(control, "stopScript", None),
            getattr(control, "disconnect", None),
            getattr(receive, "disconnect", None),
        ):
            if call is not None:
                with contextlib.suppress(Exception):
                    call()

    def __enter__(self) -> UR5Arm:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
