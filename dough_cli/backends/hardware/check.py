"""`dough rig check`: connect to each device of the rig, read its state, move nothing.

The arm is read through the RTDE receive interface only (no control script is uploaded, nothing
can move); it fails when a roll would refuse to start from its state: a protective or emergency
stop, another safety mode than normal or reduced, a robot not running, the TCP outside the
envelope. The gripper is asked its status (never activated: activation moves the fingers), a
warning when a roll would (re)activate it, a failure when it would not (gripper.activate: false); the
camera streams one observation; the force sensor streams and is averaged. The devices are checked
at the same time, each under its own deadline; each gets one line, whether it answered or not.
The offline checks (the park position inside the envelope and reachable) need no device; an
indenter outside the envelope gets a `warn` line of its own (a roll does not go there).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...config.backend import HardwareBackendConfig
from ...errors import DoughError, HardwareError
from . import kinematics
from .plan import tool_rotvec

CHECK_DEADLINE = 25.0  # s: the most one device's check may take, so every line is out within 30 s
ARM_SLACK = 2.0  # s the receive interface's constructor gets beyond the probe's timeout here
CHILD_START = 1.5  # s for the arm's child process to start and import the SDK
EMERGENCY_MODES = (6, 7)  # SYSTEM_EMERGENCY_STOP, ROBOT_EMERGENCY_STOP


@dataclass(frozen=True)
class DeviceReport:
    """One device's line: ok, what it said (or the one-line error), and the error's exit code. A
    warning is ok (it fails nothing) but reports a problem, so its line says `warn`, never `ok`."""

    device: str
    ok: bool
    text: str
    exit_code: int = 0
    warning: bool = False

    def line(self) -> str:
        status = "FAIL" if not self.ok else "warn" if self.warning else "ok  "
        return f"{self.device:<7} {status}  {self.text}"


def _arm(cfg: HardwareBackendConfig, receive_factory) -> str:
    """The arm's state; HardwareError when a roll would refuse to start from it."""
    from .arm import UR5Arm, build_receive
    from .rtde_probe import RUNNING, SAFE_MODES, SAFETY_MODES

    factory = receive_factory or (lambda c: build_receive(c, slack=ARM_SLACK))
    with UR5Arm(cfg.arm, control=False, receive_factory=factory) as arm:
        state = arm.state()
    problems = []
    if state.emergency_stop or state.safety_mode in EMERGENCY_MODES:
        problems.append("in an emergency stop: release the button, then clear the stop on the pendant")
    elif state.protective_stop:
        problems.append("in a protective stop: check for a collision, then clear the stop on the pendant")
    elif state.safety_mode not in SAFE_MODES:
        mode = SAFETY_MODES.get(state.safety_mode, state.safety_mode)
        problems.append(f"safety mode {mode}: clear it on the pendant")
    if state.robot_mode != RUNNING:
        problems.append("not running: power it on and release the brakes on the pendant")
    if not cfg.envelope.contains(state.pose[:3]):
        problems.append(
            f"the TCP is OUTSIDE the envelope {cfg.envelope.describe()}: jog it inside in freedrive"
        )
    if problems:
        raise HardwareError(
            f"arm {cfg.arm.host}: {state.describe()}; {'; '.join(problems)} (a roll would refuse to start)"
        )
    return state.describe()


def _gripper(cfg: HardwareBackendConfig) -> str | DeviceReport:
    """The gripper's status; a warning for one not active or in a fault, which a roll (re)activates
    when it connects (gripper.activate), HardwareError when it would not."""
    from .gripper import RobotiqGripper

    with contextlib.closing(RobotiqGripper(cfg.gripper)) as gripper:
        status = gripper.status()
    text = status.describe()
    if status.active and status.flt == 0:
        return text
    if cfg.gripper.activate:
        again = "reactivates" if status.active else "activates"
        return DeviceReport(
            "gripper", True, f"{text}; a roll {again} it as it connects (the fingers close and open once)",
            warning=True,
        )  # fmt: skip
    raise HardwareError(
        f"gripper {cfg.gripper.host}:{cfg.gripper.port}: {text}; a roll would fail at its first step "
        "(gripper.activate: false): (re)activate it from the pendant's gripper toolbar, or set "
        "gripper.activate: true"
    )


def _camera(cfg: HardwareBackendConfig) -> str:
    from .camera import RealSenseCamera

    with contextlib.closing(RealSenseCamera(cfg.camera)) as camera:
        valid = float((camera.capture().depth > 0).mean())
        return f"{camera.describe()}; {valid:.0%} of the pixels have depth"


def _force(cfg: HardwareBackendConfig) -> str:
    from .force import Axia80

    with contextlib.closing(Axia80(cfg.force)) as sensor:
        return sensor.describe()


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
    return f"park position inside the envelope and reachable; envelope {cfg.envelope.describe()}"


def _indenter(cfg: HardwareBackendConfig) -> DeviceReport | None:
    """A warning when the indenter's apex lies outside the envelope: a roll does not go there, but
    every indenter press (`dough calibrate-stiffness`) would be refused before it moves."""
    top = cfg.force.indenter_top if cfg.force is not None else None
    if top is None or cfg.envelope.contains(top):
        return None
    return DeviceReport(
        "config", True, f"the indenter top (force.indenter_top) {tuple(top)} is OUTSIDE the envelope "
        f"{cfg.envelope.describe()}: an indenter press (calibrate-stiffness --force-model) would be "
        "refused; measure indenter_top again or widen the envelope to hold it", warning=True,
    )  # fmt: skip


def check_rig(cfg: HardwareBackendConfig, *, receive_factory: Callable | None = None) -> list[DeviceReport]:
    """One report per device (arm, gripper, camera, force if configured) and one of the offline
    checks. The devices are checked side by side, each under its own deadline (`deadlines`): one
    that hangs gets its line at its deadline, and every other device still gets its own."""
    limits = deadlines(cfg)
    t0 = time.monotonic()
    # The arm in a child process: ur-rtde's constructor holds the GIL while it connects, so a
    # controller that answers the probe and then goes silent would stall every thread here. The
    # child is forked before this process starts a thread of its own, and runs only the arm.
    jobs: list[_InChild | _InThread] = [
        _InChild("arm", f"arm {cfg.arm.host}", lambda: _arm(cfg, receive_factory)),
        _InThread("gripper", f"gripper {cfg.gripper.host}:{cfg.gripper.port}", lambda: _gripper(cfg)),
        _InThread("camera", "camera", lambda: _camera(cfg)),
    ]
    if cfg.force is not None:
        jobs.append(_InThread("force", f"force sensor {cfg.force.host}", lambda: _force(cfg)))
    reports = [job.report(t0 + limits[job.device], limits[job.device]) for job in jobs]
    reports.append(_outcome("config", lambda: _offline(cfg)))
    warning = _indenter(cfg)
    return [*reports, warning] if warning is not None else reports


def deadlines(cfg: HardwareBackendConfig) -> dict[str, float]:
    """Seconds each device's check may take: what its configured timeouts allow, at most
    CHECK_DEADLINE."""
    arm = 2 * cfg.arm.connect_timeout + ARM_SLACK + CHILD_START
    gripper = 8 * cfg.gripper.timeout + 1.0  # the connection and the status's GETs
    camera = 5.0 + (cfg.camera.warmup_frames + cfg.camera.frames_per_observation) * cfg.camera.frame_timeout
    force = 4.0 + 4 * cfg.force.timeout if cfg.force is not None else 0.0
    limits = {"arm": arm, "gripper": gripper, "camera": camera, "force": force}
    return {device: min(seconds, CHECK_DEADLINE) for device, seconds in limits.items()}


def _outcome(device: str, run: Callable[[], str | DeviceReport]) -> DeviceReport:
    try:
        said = run()
        return said if isinstance(said, DeviceReport) else DeviceReport(device, True, said)
    except DoughError as exc:
        return DeviceReport(device, False, str(exc), exc.exit_code)


def _late(where: str, seconds: float) -> str:
    return (
        f"{where}: no answer within {seconds:g} s (the check was given up); check that it is on, its "
        "cable and its address"
    )


class _InThread:
    """A check in a daemon thread, given up at its deadline."""

    def __init__(self, device: str, where: str, run: Callable[[], str]) -> None:
        self.device, self.where, self.box = device, where, {}
        self.thread = threading.Thread(target=self._run, args=(run,), name=f"check {where}", daemon=True)
        self.thread.start()

    def _run(self, run: Callable[[], str]) -> None:
        try:
            self.box["report"] = _outcome(self.device, run)
        except BaseException as exc:  # noqa: BLE001 - raised again in the caller's thread
            self.box["error"] = exc

    def report(self, until: float, seconds: float) -> DeviceReport:
        self.thread.join(max(until - time.monotonic(), 0.0))
        if self.thread.is_alive():
            return DeviceReport(self.device, False, _late(self.where, seconds), HardwareError.exit_code)
        if "error" in self.box:
            raise self.box["error"]  # a bug, with its traceback
        return self.box["report"]


class _InChild:
    """A check in a forked child process, killed at its deadline. The child's stdout and stderr go
    to a file: the watchdog's `error:` line (a constructor that never returned) is read from it."""

    def __init__(self, device: str, where: str, run: Callable[[], str]) -> None:
        ctx = multiprocessing.get_context("fork")
        self.device, self.where = device, where
        self.output = tempfile.TemporaryFile()
        self.answer, sender = ctx.Pipe(duplex=False)
        args = (device, run, sender, self.output.fileno())
        self.process = ctx.Process(target=_child, args=args, daemon=True)
        self.process.start()
        sender.close()

    def report(self, until: float, seconds: float) -> DeviceReport:
        try:
            if self.answer.poll(max(until - time.monotonic(), 0.0)):
                return self.answer.recv()
        except (EOFError, OSError):
            pass  # the child ended without answering (killed by its watchdog)
        finally:
            if self.process.is_alive():
                self.process.kill()
            self.process.join(5)
            self.answer.close()
        self.output.seek(0)
        said = [line[len("error: ") :] for line in self.output.read().decode("utf-8", "replace").splitlines()
                if line.startswith("error: ")]  # fmt: skip
        text = said[-1] if said else _late(self.where, seconds)
        return DeviceReport(self.device, False, text, HardwareError.exit_code)


def _child(device: str, run: Callable[[], str], sender, output: int) -> None:
    os.dup2(output, 1)
    os.dup2(output, 2)
    try:
        sender.send(_outcome(device, run))
    except Exception as exc:  # noqa: BLE001 - a bug: its line is all the parent gets
        sender.send(DeviceReport(device, False, f"{type(exc).__name__}: {exc}", 1))
    finally:
        sender.close()
