"""Loopback fakes of the rig's devices and substitutes of the ur-rtde classes, for tests only.

- FakeURCap: the Robotiq URCap's ASCII socket (a thread; 127.0.0.1, a free port).
- FakeRDT: the Axia80's Net F/T RDT over UDP (a thread; pynetft is happy with that).
- rtde_server(): the UR controller's RTDE port 30004 in a subprocess (tests/hardware/rtde_server.py).
- FakeRobot + FakeControl + FakeReceive: the ur-rtde interfaces at the adapter boundary.
- write_bag(): a RealSense .bag written through pyrealsense2.software_device.
- FakeWorld + FakeCamera: the simulator as the world the fake arm rolls and the camera sees.

Every server binds a loopback address, polls with short timeouts, and stops itself after its
lifetime even if a test forgets it.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from dough_cli.types import DepthFrame, DoughState, RollAction, RollMotion

HERE = Path(__file__).resolve().parent
LIFETIME = 60.0  # s: every fake stops itself after this


# ---------------------------------------------------------------------------------- Robotiq URCap


class FakeURCap(threading.Thread):
    """The URCap's socket. mode: "ok"; "silent" (accepts, never answers); "fault" (a GTO faults
    with 0x0E overcurrent); "blocked" (the fingers stop 40 counts short, OBJ 2)."""

    def __init__(self, mode: str = "ok", lifetime: float = LIFETIME) -> None:
        super().__init__(daemon=True)
        self.mode, self.end = mode, time.monotonic() + lifetime
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(4)
        self.server.settimeout(0.05)
        self.port = self.server.getsockname()[1]
        self.vars = {
            "ACT": 1,
            "GTO": 1,
            "STA": 3,
            "OBJ": 3,
            "FLT": 0,
            "POS": 3,
            "PRE": 3,
            "SPE": 0,
            "FOR": 0,
            "ATR": 0,
        }
        self.lines: list[str] = []
        self._halt = threading.Event()
        self._target = None
        self.start()

    def stop(self) -> None:
        self._halt.set()
        self.join(5)

    def _tick(self) -> None:
        v = self.vars
        if v["ACT"] == 1 and v["STA"] == 1:
            v["STA"] = 3
        if self._target is not None:
            goal = self._target - (40 if self.mode == "blocked" else 0)
            step = int(np.sign(goal - v["POS"])) * min(abs(goal - v["POS"]), 60)
            v["POS"] += step
            if v["POS"] == goal:
                v["OBJ"] = 2 if self.mode == "blocked" else 3
                self._target = None

    def _answer(self, line: str) -> str:
        words = line.split()
        v = self.vars
        if words and words[0] == "GET" and len(words) == 2 and words[1] in v:
            self._tick()
            return f"{words[1]} {v[words[1]]}"
        if words and words[0] == "SET" and len(words) % 2 == 1:
            pairs = dict(zip(words[1::2], (int(x) for x in words[2::2]), strict=True))
            if pairs.get("ACT") == 0:
                v.update(ACT=0, STA=0, FLT=0, GTO=0)
            elif pairs.get("ACT") == 1:
                v.update(ACT=1, STA=1)
            for key in ("POS", "SPE", "FOR", "ATR"):
                if key in pairs:
                    v["PRE" if key == "POS" else key] = pairs[key]
            if pairs.get("GTO") == 1:
                v["GTO"] = 1
                if self.mode == "fault":
                    v["FLT"] = 0x0E
                else:
                    v["OBJ"] = 0
                    self._target = v["PRE"]
            return "ack"
        return "?"

    def run(self) -> None:
        held = []
        while not self._halt.is_set() and time.monotonic() < self.end:
            try:
                conn, _ = self.server.accept()
            except TimeoutError:
                continue
            if self.mode == "silent":
                held.append(conn)
                continue
            conn.settimeout(0.05)
            buffer = b""
            while not self._halt.is_set() and time.monotonic() < self.end:
                try:
                    chunk = conn.recv(256)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not chunk:
                    break
                buffer += chunk
                while b"\n" in buffer:
                    line, _, buffer = buffer.partition(b"\n")
                    text = line.decode().strip()
                    self.lines.append(text)
                    conn.sendall((self._answer(text) + "\n").encode())
            conn.close()
        for conn in held:
            conn.close()
        self.server.close()


# ---------------------------------------------------------------------------------- ATI Net F/T RDT


class FakeRDT(threading.Thread):
    """The sensor's RDT UDP server: streams samples (counts = newtons * CPF) to whoever sent the
    start command; bias (0x0042) zeroes the current reading. mode: "ok" or "silent" (bound, never
    sends). `force` (N, 3) is what is pressed on it now."""

    CPF = 1_000_000.0
    CPT = 1_000_000.0

    def __init__(self, mode: str = "ok", lifetime: float = LIFETIME) -> None:
        super().__init__(daemon=True)
        self.mode, self.end = mode, time.monotonic() + lifetime
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.001)
        self.port = self.sock.getsockname()[1]
        self.force = np.zeros(3)
        self.force_of = None  # or a callable () -> (3,) N: what is pressed on it now
        self.offset = np.zeros(3)
        self.commands: list[int] = []
        self._halt = threading.Event()
        self.start()

    def stop(self) -> None:
        self._halt.set()
        self.join(5)

    def now(self) -> np.ndarray:
        return np.asarray(self.force_of() if self.force_of is not None else self.force, dtype=float)

    def run(self) -> None:
        peer, seq = None, 0
        while not self._halt.is_set() and time.monotonic() < self.end:
            try:
                data, addr = self.sock.recvfrom(64)
                _, command, _ = struct.unpack("!HHI", data[:8])
                self.commands.append(command)
                if command == 0x0002:
                    peer = addr
                elif command == 0x0000:
                    peer = None
                elif command == 0x0042:
                    self.offset = self.now()
            except (TimeoutError, OSError):
                pass
            if peer is not None and self.mode == "ok":
                for _ in range(2):
                    seq += 1
                    f = np.round((self.now() - self.offset) * self.CPF).astype(int)
                    with contextlib.suppress(OSError):
                        self.sock.sendto(struct.pack("!IIIiiiiii", seq, seq, 0, *f, 0, 0, 0), peer)
        self.sock.close()


# ---------------------------------------------------------------------------------- RTDE (subprocess)


_next_host = [20]


@contextlib.contextmanager
def rtde_server(mode: str = "ok", lifetime: float = 30.0):
    """A fake controller's RTDE port on a fresh 127.0.0.N:30004 in a subprocess; yields N's host."""
    for _ in range(40):
        _next_host[0] = _next_host[0] % 230 + 21
        host = f"127.0.0.{_next_host[0]}"
        proc = subprocess.Popen(
            [sys.executable, str(HERE / "rtde_server.py"), host, mode, str(lifetime)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = proc.stdout.readline()
        if line.strip() == "ready":
            break
        proc.wait(5)
    else:
        raise RuntimeError("no free loopback address for the fake RTDE server")
    try:
        yield host
    finally:
        proc.kill()
        proc.wait(5)


# ---------------------------------------------------------------------------------- ur-rtde substitutes


class FakeRobot:
    """The state the substitutes share. Each moveL runs for `move_polls` progress reads, then the
    TCP is at its target. `protective_on_move` (k): the k-th moveL (1-based) stops halfway in a
    protective stop, and the control script dies. `unsafe_poses`: z below this is refused by
    isPoseWithinSafetyLimits."""

    def __init__(self, pose=(0.45, -0.25, 0.35, np.pi, 0.0, 0.0)) -> None:
        self.pose = np.asarray(pose, dtype=float)
        self.targets: list[np.ndarray] = []
        self.calls: list[str] = []
        self.safety_mode, self.protective = 1, False
        self.script_running = True
        self.move_polls = 2
        self._left = 0
        self.protective_on_move: int | None = None
        self.refuse_below_z: float | None = None
        self.never_finish = False


class FakeControl:
    def __init__(self, robot: FakeRobot) -> None:
        self.robot = robot

    def setTcp(self, pose) -> bool:  # noqa: N802 - the ur-rtde names
        self.robot.calls.append("setTcp")
        return True

    def setPayload(self, mass, cog) -> bool:  # noqa: N802
        self.robot.calls.append("setPayload")
        return True

    def isPoseWithinSafetyLimits(self, pose) -> bool:  # noqa: N802
        r = self.robot
        r.calls.append("isPoseWithinSafetyLimits")
        return r.refuse_below_z is None or pose[2] >= r.refuse_below_z

    def moveL(self, pose, speed, acceleration, asynchronous=False) -> bool:  # noqa: N802
        r = self.robot
        r.calls.append("moveL")
        if not r.script_running:
            return False
        r.targets.append(np.asarray(pose, dtype=float))
        if r.protective_on_move is not None and len(r.targets) == r.protective_on_move:
            r.pose = (r.pose + np.asarray(pose)) / 2
            r.safety_mode, r.protective, r.script_running = 3, True, False
            return True
        r._left = r.move_polls
        return True

    def getAsyncOperationProgressEx(self):  # noqa: N802
        robot = self.robot

        class Status:
            def isAsyncOperationRunning(self) -> bool:  # noqa: N802
                if robot.never_finish:
                    return True
                if robot._left > 0:
                    robot._left -= 1
                    if robot._left == 0:
                        robot.pose = robot.targets[-1].copy()
                    return True
                return False

        return Status()

    def isProgramRunning(self) -> bool:  # noqa: N802
        return self.robot.script_running

    def stopL(self, a=10.0, asynchronous=False) -> None:  # noqa: N802
        self.robot.calls.append("stopL")
        self.robot._left = 0

    def stopScript(self) -> None:  # noqa: N802
        self.robot.calls.append("stopScript")

    def disconnect(self) -> None:
        self.robot.calls.append("disconnect control")


class FakeReceive:
    def __init__(self, robot: FakeRobot) -> None:
        self.robot = robot

    def getActualTCPPose(self):  # noqa: N802
        return list(self.robot.pose)

    def getActualQ(self):  # noqa: N802
        return [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]

    def getRobotMode(self) -> int:  # noqa: N802
        return 7

    def getSafetyMode(self) -> int:  # noqa: N802
        return self.robot.safety_mode

    def isProtectiveStopped(self) -> bool:  # noqa: N802
        return self.robot.protective

    def isEmergencyStopped(self) -> bool:  # noqa: N802
        return False

    def disconnect(self) -> None:
        self.robot.calls.append("disconnect receive")


# ---------------------------------------------------------------------------------- RealSense bag


def write_bag(
    path: Path, frames: list[np.ndarray], fx=474.3, fy=471.0, cx=319.5, cy=239.5, depth_scale=0.000125
):
    """Record uint16 depth images (H, W) to a .bag through pyrealsense2's software device."""
    from dough_cli.backends.hardware import sdk

    rs = sdk.realsense()
    h, w = frames[0].shape
    device = rs.software_device()
    sensor = device.add_sensor("Depth")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = w, h, fx, fy, cx, cy
    intr.model, intr.coeffs = rs.distortion.inverse_brown_conrady, [0.0] * 5
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = rs.stream.depth, 0, 0
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = w, h, 30, 2, rs.format.z16
    stream.intrinsics = intr
    profile = sensor.add_video_stream(stream)
    sensor.add_read_only_option(rs.option.depth_units, depth_scale)
    recorder = rs.recorder(str(path), device)
    queue = rs.frame_queue(len(frames) + 1)
    sensor.open(profile)
    sensor.start(queue)
    for i, image in enumerate(frames):
        frame = rs.software_video_frame()
        frame.pixels = np.ascontiguousarray(image, dtype=np.uint16)
        frame.stride, frame.bpp = w * 2, 2
        frame.timestamp, frame.frame_number = i * 1000 / 30, i
        frame.domain = rs.timestamp_domain.hardware_clock
        frame.profile = profile.as_video_stream_profile()
        sensor.on_video_frame(frame)
        queue.wait_for_frame(1000)
    sensor.stop()
    sensor.close()
    del recorder, sensor, device
    return path


# ---------------------------------------------------------------------------------- the world


class FakeWorld:
    """The simulator as the rig's world: the fake arm's moves are decoded into the rolls the sim
    then performs; the camera sees the sim. `place_ball` is the operator putting a fresh ball
    down (the sim's next seed)."""

    def __init__(self, sim, robot: FakeRobot, bounds, table_z: float = 0.0) -> None:
        self.sim, self.robot, self.bounds, self.table_z = sim, robot, bounds, table_z
        self.seed = 0
        self.seen = 0  # moves decoded so far
        self.rolls: list[tuple[float, float, float, float, int]] = []

    def place_ball(self, message: str = "") -> None:
        self.sim.reset(self.seed)
        self.seed += 1
        self.seen = len(self.robot.targets)

    def take_moves(self):
        """A roll among the moves since the last frame, as (x, y, z_tip, ell, alpha), or None."""
        new = self.robot.targets[self.seen :]
        self.seen = len(self.robot.targets)
        if len(new) < 5:
            return None
        z = np.array([p[2] for p in new])
        low = [p for p in new if p[2] <= z.min() + 1e-9]
        if len(low) < 4:
            return None
        start, out, back = low[0], low[1], low[2]
        ell = float(np.linalg.norm(out[:2] - back[:2]))
        alpha = 1 if (out[0] - start[0]) >= 0 else -1
        return float(start[0]), float(start[1]), float(start[2]), ell, alpha

    def frame(self) -> DepthFrame:
        roll = self.take_moves()
        if roll is None:
            return self.sim.observe()
        x, y, z_tip, ell, alpha = roll
        self.rolls.append(roll)
        # The sim checks a motion against the state it was chosen from; a state for which this
        # roll lies in bounds stands in (the sim itself uses only x, y, z_tip, ell and alpha).
        delta = self.bounds.delta_min
        h = z_tip - self.table_z + delta
        state = DoughState(l=ell, w=min(ell, 0.001), h=h, x_h=x, y_h=y)
        return self.sim.execute(RollMotion(RollAction(ell, delta), state, x, y, z_tip, alpha))


class FakeCamera:
    """The DepthCamera the rig sees the FakeWorld through."""

    def __init__(self, world: FakeWorld, fail_after: int | None = None) -> None:
        self.world, self.fail_after, self.captures = world, fail_after, 0

    def capture(self) -> DepthFrame:
        self.captures += 1
        if self.fail_after is not None and self.captures > self.fail_after:
            from dough_cli.errors import HardwareError

            raise HardwareError("camera (fake): no depth frame within 2 s; check the USB cable")
        return self.world.frame()

    def describe(self) -> str:
        return "fake camera"

    def close(self) -> None:
        pass
