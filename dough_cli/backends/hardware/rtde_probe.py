"""A look at the UR controller in plain Python, with a deadline on every exchange, before ur-rtde's
own interfaces are built: their constructors have no timeout and block for good against a server
that accepts and never answers (while holding the GIL, so no thread can watch them). The probe
speaks the RTDE protocol (version 2) far enough to read one data package, and says hello to the
dashboard server; `watchdog` is the backstop for the constructors themselves.

RTDE (port 30004, big-endian): a package is uint16 size (header included), uint8 type, payload.
Types: 'V' request protocol version (payload uint16 version; answer uint8 accepted), 'v' controller
version (answer 4 x uint32), 'O' setup outputs (double frequency + comma-separated names; answer
uint8 recipe id + comma-separated types), 'S' start / 'P' pause (answer uint8 accepted), 'U' data
package (uint8 recipe id + the values), 'M' text message (skipped).
"""

from __future__ import annotations

import contextlib
import os
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

from ...errors import HardwareError
from .plan import pose_text

RTDE_PORT = 30004
DASHBOARD_PORT = 29999

ROBOT_MODES = {
    -1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
    4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE",
}  # fmt: skip
SAFETY_MODES = {
    1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
    6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT",
    10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE", 12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
    13: "SYSTEM_THREE_POSITION_ENABLING_STOP",
}  # fmt: skip
RUNNING = 7
SAFE_MODES = (1, 2)  # normal, reduced

# The variables the probe (and the arm's receive interface) reads, with their RTDE types.
VARIABLES = {
    "timestamp": "DOUBLE", "actual_TCP_pose": "VECTOR6D", "actual_q": "VECTOR6D", "robot_mode": "INT32",
    "safety_mode": "INT32", "runtime_state": "UINT32", "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
}  # fmt: skip
FORMATS = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}  # fmt: skip


@dataclass(frozen=True)
class ControllerState:
    """What one RTDE data package said: controller version (major, minor, bugfix, build) and the
    values of VARIABLES (poses in m and rad)."""

    version: tuple[int, int, int, int]
    values: dict

    @property
    def robot_mode(self) -> int:
        return int(self.values["robot_mode"])

    @property
    def safety_mode(self) -> int:
        return int(self.values["safety_mode"])

    def describe(self) -> str:
        return (
            f"PolyScope controller {'.'.join(map(str, self.version))}, robot mode "
            f"{ROBOT_MODES.get(self.robot_mode, self.robot_mode)}, safety mode "
            f"{SAFETY_MODES.get(self.safety_mode, self.safety_mode)}, "
            f"TCP {pose_text(self.values['actual_TCP_pose'])}"
        )


class _Link:
    """A TCP connection whose every read and write has to finish by one deadline."""

    def __init__(self, host: str, port: int, timeout: float, device: str, what: str) -> None:
        self.device, self.what, self.timeout = device, what, timeout
        self.deadline = time.monotonic() + timeout
        try:
            self.sock = socket.create_connection((host, port), timeout=timeout)
        except TimeoutError:
            raise HardwareError(
                f"{device}: no connection to port {port} within {timeout:g} s; check the address and the "
                "network cable"
            ) from None
        except OSError as exc:
            raise HardwareError(
                f"{device}: cannot connect to port {port} ({exc.strerror or exc}); check that the controller "
                f"is on and reachable{', with remote control enabled' if port == DASHBOARD_PORT else ''}"
            ) from None
        self.buffer = b""

    def send(self, data: bytes) -> None:
        self.sock.settimeout(max(self.deadline - time.monotonic(), 1e-3))
        try:
            self.sock.sendall(data)
        except OSError as exc:
            raise HardwareError(f"{self.device}: connection lost during {self.what} ({exc})") from None

    def _fill(self) -> None:
        left = self.deadline - time.monotonic()
        if left <= 0:
            raise self._silent()
        self.sock.settimeout(left)
        try:
            chunk = self.sock.recv(4096)
        except TimeoutError:
            raise self._silent() from None
        except OSError as exc:
            raise HardwareError(f"{self.device}: connection lost during {self.what} ({exc})") from None
        if not chunk:
            raise HardwareError(f"{self.device}: the controller closed the connection during {self.what}")
        self.buffer += chunk

    def read(self, n: int) -> bytes:
        while len(self.buffer) < n:
            self._fill()
        out, self.buffer = self.buffer[:n], self.buffer[n:]
        return out

    def line(self) -> str:
        while b"\n" not in self.buffer:
            self._fill()
        text, _, self.buffer = self.buffer.partition(b"\n")
        return text.decode("utf-8", "replace").strip()

    def _silent(self) -> HardwareError:
        return HardwareError(
            f"{self.device}: the controller accepted the connection but did not answer the {self.what} "
            f"within {self.timeout:g} s; check that the address is the UR controller and that it has booted"
        )

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()


def _package(kind: str, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", 3 + len(payload), ord(kind)) + payload


def _expect(link: _Link, kind: str, least: int = 1) -> bytes:
    """The payload of the next package of `kind`, skipping text messages; a payload shorter than
    `least` bytes is a HardwareError (a package cut short would fail to unpack without a word on
    which device sent it)."""
    while True:
        size, got = struct.unpack(">HB", link.read(3))
        if size < 3:
            raise HardwareError(
                f"{link.device}: malformed RTDE package (size {size}); is this a UR controller?"
            )
        payload = link.read(size - 3)
        if chr(got) == kind:
            if len(payload) < least:
                raise HardwareError(
                    f"{link.device}: RTDE package {kind!r} of {len(payload)} bytes, expected at least "
                    f"{least}; is this a UR controller?"
                )
            return payload
        if chr(got) != "M":
            raise HardwareError(
                f"{link.device}: expected RTDE package {kind!r}, got {chr(got)!r}; is this a UR controller?"
            )


def read_controller(host: str, timeout: float, frequency: float = 10.0) -> ControllerState:
    """One RTDE data package of VARIABLES from the controller at `host`, every exchange within
    `timeout` (s) in all. HardwareError naming "arm HOST" otherwise."""
    device = f"arm {host}"
    with contextlib.closing(_Link(host, RTDE_PORT, timeout, device, "RTDE handshake")) as link:
        link.send(_package("V", struct.pack(">H", 2)))
        if not struct.unpack(">B", _expect(link, "V")[:1])[0]:
            raise HardwareError(f"{device}: the controller refused RTDE protocol version 2; update PolyScope")
        link.send(_package("v"))
        version = tuple(int(v) for v in struct.unpack(">IIII", _expect(link, "v", 16)[:16]))
        names = list(VARIABLES)
        link.send(_package("O", struct.pack(">d", frequency) + ",".join(names).encode()))
        answer = _expect(link, "O")
        recipe, types = answer[0], answer[1:].decode("ascii", "replace").split(",")
        if len(types) != len(names) or any(t not in FORMATS for t in types):
            bad = [n for n, t in zip(names, types, strict=False) if t not in FORMATS]
            raise HardwareError(
                f"{device}: the controller does not offer RTDE outputs {bad or types}; update PolyScope"
            )
        link.send(_package("S"))
        if not _expect(link, "S")[:1] == b"\x01":
            raise HardwareError(
                f"{device}: the controller refused to start RTDE output; another client may hold it"
            )
        data = _expect(link, "U", 1 + sum(struct.calcsize(">" + FORMATS[kind]) for kind in types))
        if data[0] != recipe:
            raise HardwareError(f"{device}: RTDE data package of recipe {data[0]}, expected {recipe}")
        values, offset = {}, 1
        for name, kind in zip(names, types, strict=True):
            fmt = ">" + FORMATS[kind]
            value = struct.unpack_from(fmt, data, offset)
            values[name] = value[0] if len(value) == 1 else value
            offset += struct.calcsize(fmt)
        with contextlib.suppress(HardwareError):
            link.send(_package("P"))
        return ControllerState(version=version, values=values)  # type: ignore[arg-type]


def dashboard_hello(host: str, timeout: float) -> str:
    """The dashboard server's answer to `PolyscopeVersion` (port 29999), within `timeout` (s)."""
    link = _Link(host, DASHBOARD_PORT, timeout, f"arm {host}", "dashboard greeting")
    with contextlib.closing(link):
        link.line()  # "Connected: Universal Robots Dashboard Server"
        link.what = "dashboard's PolyscopeVersion"
        link.send(b"PolyscopeVersion\n")
        return link.line()


_WATCHDOG = """\
import os, signal, sys, time
parent, seconds, message = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
end = time.monotonic() + seconds
while time.monotonic() < end:
    time.sleep(0.05)
    if os.getppid() != parent:
        sys.exit(0)
sys.stderr.write("error: " + message + "\\n")
sys.stderr.flush()
os.kill(parent, signal.SIGKILL)
"""


@contextlib.contextmanager
def watchdog(seconds: float, message: str) -> Iterator[None]:
    """Run the body under a deadline no thread of this process could keep (a library call that
    holds the GIL and never returns): a small watcher process prints `error: <message>` and kills
    this process (SIGKILL, exit 137) if the body is still running after `seconds`. Every recorded
    row is already on disk by then (the writer fsyncs each). The watcher runs in a session of its
    own: the terminal's Ctrl-C and hang-up go to this process alone, and the watcher stays the
    backstop while this process handles them."""
    watcher = subprocess.Popen(
        [sys.executable, "-I", "-S", "-c", _WATCHDOG, str(os.getpid()), str(seconds), message],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        yield
    finally:
        watcher.kill()
        watcher.wait()
