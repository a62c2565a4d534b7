"""The UR5 through ur-rtde 1.6.5: our adapter around `rtde_control.RTDEControlInterface` (moves)
and `rtde_receive.RTDEReceiveInterface` (state).

- Construction: the controller is probed first in plain Python with deadlines (rtde_probe.py),
  then the interfaces are built under a watchdog (their constructors have no timeout).
- Every move is `moveL(pose, speed, acceleration, asynchronous=True)`, then polled: the safety
  status (a protective or emergency stop does not raise in ur-rtde: moveL returns False or the
  move just ends), that the control script still runs, an optional guard (the force limit), and
  a deadline (the move's planned time plus a margin). The end pose is checked against the target.
- Every way out of a move (a fault, the guard, Ctrl-C, SIGTERM, SIGHUP: see dough_cli/interrupt.py)
  stops the arm (`stopL`) before the exception goes on.
- Every pose is asked `isPoseWithinSafetyLimits` before the first of a step's moves is sent.
- Every call into ur-rtde has a deadline (sdk.SdkCalls: a thread the caller stops waiting for),
  and what the library prints meanwhile goes into the error, not onto the console. A controller
  that stops answering mid-move is a HardwareError within `call_timeout`, after one stopL of at most
  `stop_timeout`; nothing more is sent to it then, not even the disconnect.

Tests substitute the two ur-rtde classes (`control_factory`, `receive_factory`); nothing here
knows about them.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ...config.rig_hardware import ArmConfig
from ...errors import DoughError, HardwareError, SafetyError
from . import rtde_probe, sdk
from .plan import Waypoint, pose_text
from .rtde_probe import ROBOT_MODES, SAFE_MODES, SAFETY_MODES

POLL = 0.01  # s between status reads while a move runs
START_GRACE = 0.25  # s a move may take to show as running after moveL returned
WATCHDOG_SLACK = 10.0  # s the SDK constructors get beyond the probe's timeout
# A healthy controller answers a command within a few RTDE cycles (8 ms at 125 Hz); the state
# getters read what the receive interface already holds.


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
        mode = SAFETY_MODES.get(self.safety_mode, str(self.safety_mode))
        flags = (("PROTECTIVE_STOP", self.protective_stop), ("EMERGENCY_STOP", self.emergency_stop))
        # a flag the safety mode's own name already says (PROTECTIVE_STOP) is not said twice
        stops = "".join(f" {name.replace('_', ' ')}" for name, on in flags if on and name not in mode)
        return (
            f"robot mode {ROBOT_MODES.get(self.robot_mode, self.robot_mode)}, safety mode "
            f"{mode}{stops}, TCP {pose_text(self.pose)}"
        )


def build_receive(cfg: ArmConfig, slack: float | None = None):
    """The SDK's receive interface for `cfg.host`, after the probe, under the watchdog (the
    probe's timeout plus `slack` s, default WATCHDOG_SLACK)."""
    receive_mod = sdk.rtde("rtde_receive")
    rtde_probe.read_controller(cfg.host, cfg.connect_timeout)
    seconds = cfg.connect_timeout + (WATCHDOG_SLACK if slack is None else slack)
    return _construct(
        cfg, "RTDE receive interface", seconds, "check the controller",
        receive_mod.RTDEReceiveInterface, cfg.host, cfg.rtde_frequency, list(rtde_probe.VARIABLES),
    )  # fmt: skip


def build_control(cfg: ArmConfig):
    """The SDK's control interface for `cfg.host` (it uploads its script and starts it), after
    probing the dashboard and that the robot is running with normal safety, under the watchdog."""
    control_mod = sdk.rtde("rtde_control")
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
    advice = "the robot must be in remote control (e-Series) and no other program may hold it"
    seconds = cfg.connect_timeout + WATCHDOG_SLACK
    return _construct(
        cfg, "RTDE control interface", seconds, advice, control_mod.RTDEControlInterface, cfg.host,
        cfg.rtde_frequency,
    )  # fmt: skip


def _construct(cfg: ArmConfig, what: str, seconds: float, advice: str, constructor: Callable, *args):
    """`constructor(*args)` (one of ur-rtde's, which has no timeout) under the watchdog of
    `seconds`, with what it prints caught; HardwareError naming `what`, then `advice`, when it fails."""
    console = sdk.SdkCalls(f"arm {cfg.host}")
    stuck = (
        f"arm {cfg.host}: the {what} did not finish connecting within {seconds:g} s (the controller "
        "answered the probe, then went silent); the process was stopped. Check the controller, then rerun"
    )
    # the watcher starts first: its line goes to the real stderr, not to the capture
    with rtde_probe.watchdog(seconds, stuck):
        try:
            with console.capture():
                return constructor(*args)
        except RuntimeError as exc:
            raise HardwareError(
                f"arm {cfg.host}: {what} failed ({exc}){console.printed(str(exc))}; {advice}"
            ) from None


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
        self._calls = sdk.SdkCalls(self.where)
        self._control = None
        self._receive = receive_factory(cfg)
        if control:
            try:
                self._control = control_factory(cfg)
                settings = {"setTcp": (list(cfg.tcp),), "setPayload": (cfg.payload_kg, list(cfg.payload_cog))}
                for what, args in settings.items():
                    if not self._sdk(what, getattr(self._control, what), *args):
                        raise self._fault(f"{what} was refused; check the controller")
            except BaseException:
                self.close()
                raise

    def _sdk(self, what: str, function: Callable, *args, timeout: float | None = None, command: bool = False):
        deadline = self.cfg.call_timeout if timeout is None else timeout
        return self._calls.call(what, function, *args, timeout=deadline, command=command)

    def _fault(self, text: str) -> HardwareError:
        """A HardwareError naming the arm, with what the library printed meanwhile."""
        return HardwareError(f"{self.where}: {text}{self._calls.printed(text)}")

    # ------------------------------------------------------------------ state
    def state(self) -> ArmState:
        r = self._receive

        def read() -> ArmState:
            return ArmState(
                pose=tuple(float(v) for v in r.getActualTCPPose()),
                q=tuple(float(v) for v in r.getActualQ()),
                robot_mode=int(r.getRobotMode()),
                safety_mode=int(r.getSafetyMode()),
                protective_stop=bool(r.isProtectiveStopped()),
                emergency_stop=bool(r.isEmergencyStopped()),
            )

        return self._sdk("reading the robot state", read)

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
            kind = "emergency" if s.emergency_stop else "protective" if s.protective_stop else "safety"
            raise self._fault(
                f"{kind} stop {doing} (safety mode {SAFETY_MODES.get(s.safety_mode, s.safety_mode)}); "
                "nothing more was sent. Check for a collision, clear it on the pendant, then rerun"
            )

    # ------------------------------------------------------------------ motion
    def check_poses(self, waypoints: Sequence[Waypoint]) -> None:
        """SafetyError unless the controller accepts every pose (`isPoseWithinSafetyLimits`: its
        safety planes, TCP orientation limits and reach), asked before anything moves."""
        control = self._require_control()
        self._calls.forget()
        for w in waypoints:
            if not self._sdk("isPoseWithinSafetyLimits", control.isPoseWithinSafetyLimits, list(w.pose)):
                x, y, z = w.pose[:3]
                raise SafetyError(
                    f"waypoint {w.label} ({x:.3f}, {y:.3f}, {z:.3f}) m is outside the robot's safety limits "
                    "(isPoseWithinSafetyLimits); nothing moved. Check the envelope against the safety planes"
                )

    def planned_time(self, start: np.ndarray, w: Waypoint) -> float:
        """Seconds a trapezoidal move from `start` to `w` takes at most: the longer of the translation
        (distance / speed + speed / accel) and the tool's turn, which a UR's movel makes at 4 x the
        speed and acceleration in rad/s and rad/s^2 over the axis-angle difference (or the angle
        turned, whichever is larger): a move that mostly turns the tool takes longer than its path."""
        distance = float(np.linalg.norm(np.asarray(w.pose[:3]) - start[:3]))
        a, b = np.asarray(start[3:], dtype=float), np.asarray(w.pose[3:], dtype=float)
        angle = float((Rotation.from_rotvec(b) * Rotation.from_rotvec(a).inv()).magnitude())
        # the target's axis-angle nearest the start: the tool pointing down is (pi, 0, 0) and (-pi, 0, 0)
        size = float(np.linalg.norm(b))
        same = (b, b * (1.0 - 2.0 * np.pi / size)) if size > 0.0 else (b,)
        turn = max(min(float(np.linalg.norm(c - a)) for c in same), angle)
        return max(distance / w.speed, turn / (4.0 * w.speed)) + w.speed / w.acceleration

    def move(self, w: Waypoint, guard: Callable[[], None] | None = None) -> None:
        """One moveL to `w`, watched until it ends (see the module docstring). `guard` is called
        every poll; whatever it raises stops the arm and goes on."""
        control = self._require_control()
        self._calls.forget()
        self._check_safe(f"before the {w.label} move")
        start = self.tcp_pose()
        t0 = time.monotonic()
        deadline = t0 + self.planned_time(start, w) + self.cfg.move_timeout_margin
        during = f"during the {w.label} move"
        try:
            move = list(w.pose), w.speed, w.acceleration, True
            if not self._sdk(f"moveL to {w.label}", control.moveL, *move, command=True):
                self._check_safe(during)
                raise self._fault(
                    f"moveL to {w.label} was refused (the control script is not running); check the "
                    "pendant for a stop or a popup, then rerun"
                )
            while True:
                time.sleep(POLL)
                self._check_safe(during)
                if not self._sdk(f"isProgramRunning {during}", control.isProgramRunning):
                    raise self._fault(
                        f"the control script stopped {during}; check the pendant's log, then rerun"
                    )
                if guard is not None:
                    guard()
                running = self._sdk(f"the move's progress {during}", _running, control)
                if not running and (time.monotonic() - t0 > START_GRACE or self._at(w)):
                    break
                if time.monotonic() > deadline:
                    raise _Overdue
            # inside the watch: a move that reads as ended but is not at its target is stopped too
            self._check_safe(f"at the end of the {w.label} move")
            if not self._at(w):
                miss = float(np.linalg.norm(self.tcp_pose()[:3] - np.asarray(w.pose[:3])))
                raise self._fault(
                    f"the {w.label} move ended {miss * 1e3:.1f} mm from its target; check for an obstacle "
                    "or a stop on the pendant"
                )
        except _Overdue:
            stopped = self.stop()
            raise self._fault(
                f"the {w.label} move did not finish within {deadline - t0:.1f} s; "
                + ("the arm was stopped. " if stopped else self._unstopped() + ". ")
                + "Check the speed slider on the pendant"
            ) from None
        except BaseException as exc:  # a fault, the guard, an interrupt: stop before anything else
            if not self.stop() and isinstance(exc, DoughError):
                raise HardwareError(f"{exc}; {self._unstopped()}") from None
            raise

    def _at(self, w: Waypoint) -> bool:
        p = self.tcp_pose()
        return float(np.linalg.norm(p[:3] - np.asarray(w.pose[:3]))) <= self.cfg.position_tolerance

    def run(
        self, waypoints: Sequence[Waypoint], at: dict[str, Callable[[], None]] | None = None,
        guard: Callable[[], None] | None = None, moved: Callable[[Waypoint], None] | None = None,
    ) -> None:  # fmt: skip
        """The moves in order; `moved(w)` hears each one as it ends; after the move labelled k,
        `at[k]()` runs (a frame, a force reading, a bias) with the arm at rest there, after
        `settle_time`."""
        for w in waypoints:
            self.move(w, guard if w.label == "down" else None)
            if moved is not None:
                moved(w)
            if at and w.label in at:
                time.sleep(self.cfg.settle_time)
                at[w.label]()

    def stop(self) -> bool:
        """Decelerate the tool to rest now (stopL); True once the controller acknowledged it within
        `cfg.stop_timeout`, which also covers waiting for a moveL an interrupt cut short to reach the
        controller first (a stopL sent before it would not stop it). Raises nothing but an interrupt:
        one that lands while the stop waits (a second Ctrl-C, a SIGTERM) sends stopL once more,
        within `cfg.stop_retry_timeout`, and then goes on."""
        control = self._control
        if control is None:
            return True
        decel = self.cfg.stop_deceleration
        deadline = time.monotonic() + self.cfg.stop_timeout
        try:
            self._calls.settle(self.cfg.stop_timeout)
            left = max(deadline - time.monotonic(), POLL)
            self._sdk("stopL", control.stopL, decel, timeout=left)
            return True
        except KeyboardInterrupt:
            with contextlib.suppress(Exception):
                self._sdk("stopL, sent again", control.stopL, decel, timeout=self.cfg.stop_retry_timeout)
            raise
        except Exception:  # noqa: BLE001 - the caller says the arm may still be moving
            return False

    def _unstopped(self) -> str:
        return (
            f"stopL got no answer within {self.cfg.stop_timeout:g} s either: the arm may still be moving, "
            "press the emergency stop"
        )

    def close(self) -> None:
        """Stop the control script and disconnect both interfaces, each within `cfg.close_timeout`;
        idempotent, never raises but an interrupt. After a call that got no answer nothing more is
        sent: the interfaces are left as they are, for good (sdk.keep_alive)."""
        control, receive, self._control, self._receive = self._control, self._receive, None, None
        for what, device, name in (
            ("stopScript", control, "stopScript"),
            ("disconnecting the control interface", control, "disconnect"),
            ("disconnecting the receive interface", receive, "disconnect"),
        ):
            call = getattr(device, name, None)
            if call is not None and self._calls.silent is None:
                with contextlib.suppress(Exception):
                    self._sdk(what, call, timeout=self.cfg.close_timeout)
        if self._calls.silent is not None:
            for device in (control, receive):
                if device is not None:
                    sdk.keep_alive(device)

    def __enter__(self) -> UR5Arm:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Overdue(Exception):
    """A move ran past its deadline (raised and caught inside `move`)."""


def _running(control) -> bool:
    return bool(control.getAsyncOperationProgressEx().isAsyncOperationRunning())
