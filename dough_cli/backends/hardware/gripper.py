"""The Robotiq 2F-85 through the URCap's socket (TCP port 63352): a small client with a deadline on
every exchange, replies framed by what they contain.

Requests are ASCII lines ending `\\n`. `SET VAR n [VAR n ...]` is answered by exactly the three
bytes `ack`, with no line end (Robotiq's own URScript reads three bytes; ur-rtde's Python client
compares one `recv` to `b'ack'`); `GET VAR` by `VAR n` and a newline (the reply URScript's
`socket_get_var` waits for; ur-rtde's client splits it on whitespace, so a reply without the
newline is taken too, once the socket has gone quiet). A gripper that cannot answer (an emergency
stop, no power on the tool flange, not detected by the URCap) replies `?` or a value that is no
number. The bytes are in tests/hardware/fixtures/urcap_exchange.json. Variables (0-255): ACT
activate (0 resets and clears a fault), GTO go, ATR auto-release, POS position request (GET: the
encoder's actual position), PRE the echo of the request, SPE speed, FOR force, STA 0 reset / 1
activating / 3 active, OBJ 0 moving / 1 stopped opening on contact / 2 stopped closing on contact /
3 at the requested position, FLT 0 no fault (else a fault code). Position 0 is open, 255 closed; the
band length is mapped through the rig's table (plan.py).
"""

from __future__ import annotations

import contextlib
import socket
import time
from dataclasses import dataclass

from ...config.rig_hardware import GripperConfig
from ...errors import HardwareError

# Robotiq 2F gFLT codes (Robotiq 2F-85/140 manual, section 4.4).
FAULTS = {
    0x05: "action delayed: the activation must finish first",
    0x07: "the activation bit must be set before an action",
    0x08: "maximum operating temperature exceeded",
    0x09: "no communication for at least 1 s",
    0x0A: "under the minimum operating voltage",
    0x0B: "automatic release in progress",
    0x0C: "internal processor fault",
    0x0D: "activation fault: check that nothing blocks the fingers",
    0x0E: "overcurrent",
    0x0F: "automatic release completed",
}
POLL = 0.02  # s between status reads while waiting
ACK = b"ack"
# s of silence after which a reply without its line end is taken as whole: a reply comes in one
# segment, a few ms at most on the controller's network
QUIET = 0.03


@dataclass(frozen=True)
class GripperStatus:
    act: int
    gto: int
    sta: int
    obj: int
    flt: int
    pos: int
    pre: int

    @property
    def active(self) -> bool:
        return self.act == 1 and self.sta == 3

    def describe(self) -> str:
        fault = "no fault" if self.flt == 0 else f"FAULT 0x{self.flt:02X} {FAULTS.get(self.flt, '')}".strip()
        state = {0: "reset", 1: "activating", 3: "active"}.get(self.sta, f"STA {self.sta}")
        return f"{state}, position {self.pos} (requested {self.pre}), OBJ {self.obj}, {fault}"


class RobotiqGripper:
    """One connection to the URCap socket. Every method raises HardwareError, naming the gripper
    and what to check, on a refused connection, silence past `cfg.timeout`, or a fault."""

    def __init__(self, cfg: GripperConfig) -> None:
        self.cfg = cfg
        self.where = f"gripper {cfg.host}:{cfg.port}"
        self._buffer = b""
        try:
            self._sock = socket.create_connection((cfg.host, cfg.port), timeout=cfg.timeout)
        except TimeoutError:
            raise HardwareError(
                f"{self.where}: no connection within {cfg.timeout:g} s; check the robot's address and "
                "network cable"
            ) from None
        except OSError as exc:
            raise HardwareError(
                f"{self.where}: cannot connect ({exc.strerror or exc}); check that the robot is on and "
                "the Robotiq Grippers URCap is installed (its socket listens on port 63352)"
            ) from None

    # ------------------------------------------------------------------ the exchange
    def _receive(self, deadline: float, asked: str, quiet: float | None = None) -> bool:
        """Append what arrives to the buffer. With `quiet`, False when nothing more came for that
        long or the exchange's deadline passed; without, HardwareError past the deadline."""
        left = deadline - time.monotonic()
        try:
            if left <= 0:
                raise TimeoutError  # past the deadline: the same as a recv that timed out
            self._sock.settimeout(left if quiet is None else min(left, quiet))
            chunk = self._sock.recv(256)
        except TimeoutError:
            if quiet is not None:
                return False
            raise self._silent(asked) from None
        except OSError as exc:
            raise HardwareError(f"{self.where}: connection lost ({exc}); check the network") from None
        if not chunk:
            raise HardwareError(
                f"{self.where}: the URCap closed the connection after {asked!r}; restart it on the pendant"
            )
        self._buffer += chunk
        return True

    def _take(self, want_ack: bool) -> str | None:
        """One complete reply off the buffer, or None while it can still grow into one."""
        # a line end left by a reply that had one (a `?` line, an `ack` followed by a newline)
        self._buffer = self._buffer.lstrip(b"\r\n ")
        buf = self._buffer
        if want_ack and buf.startswith(ACK):
            self._buffer = buf[len(ACK) :]
            return ACK.decode()
        if buf.startswith(b"?"):
            self._buffer = buf[1:]
            return "?"
        if b"\n" in buf:
            line, _, self._buffer = buf.partition(b"\n")
            return line.decode("ascii", "replace").strip()
        return None

    def _reply(self, deadline: float, asked: str, want_ack: bool) -> str:
        while (reply := self._take(want_ack)) is None:
            if not self._buffer or (want_ack and ACK.startswith(self._buffer)):
                self._receive(deadline, asked)
            elif not self._receive(deadline, asked, quiet=QUIET):
                # no line end is coming: what is there is the whole reply
                reply, self._buffer = self._buffer.decode("ascii", "replace").strip(), b""
                return reply
        return reply

    def _silent(self, asked: str) -> HardwareError:
        return HardwareError(
            f"{self.where}: no answer to {asked!r} within {self.cfg.timeout:g} s; check that the Robotiq "
            "URCap runs (Installation > Gripper on the pendant) and that no emergency stop is pressed"
        )

    def _not_ready(self, asked: str, reply: str) -> HardwareError:
        return HardwareError(
            f"{self.where}: the URCap answered {asked!r} with {reply!r}: the gripper is not ready (an "
            "emergency stop, no power on the tool flange, or not detected); release the emergency stop, "
            "power the robot on, then reactivate the gripper (dough rig check shows its state)"
        )

    def exchange(self, command: str, want_ack: bool = False) -> str:
        """Send one request, return its reply (within `cfg.timeout`): `ack` for a SET when
        `want_ack`, else a line."""
        deadline = time.monotonic() + self.cfg.timeout
        try:
            self._sock.settimeout(self.cfg.timeout)
            self._sock.sendall(command.encode("ascii") + b"\n")
        except TimeoutError:
            raise self._silent(command) from None
        except OSError as exc:
            raise HardwareError(f"{self.where}: cannot send {command!r} ({exc}); check the network") from None
        return self._reply(deadline, command, want_ack)

    def get(self, name: str) -> int:
        asked = f"GET {name}"
        reply = self.exchange(asked)
        parts = reply.split()
        if len(parts) == 2 and parts[0] == name and parts[1].isdigit():
            return int(parts[1])
        if reply == "?" or (parts and parts[0] == name):
            raise self._not_ready(asked, reply)
        raise HardwareError(
            f"{self.where}: asked {asked!r}, got {reply!r}; is port {self.cfg.port} the URCap's?"
        )

    def set(self, **values: int) -> None:
        command = "SET " + " ".join(f"{k} {int(v)}" for k, v in values.items())
        reply = self.exchange(command, want_ack=True)
        if reply == "?":
            raise self._not_ready(command, reply)
        if reply != "ack":
            raise HardwareError(f"{self.where}: {command!r} answered {reply!r} instead of 'ack'")

    # ------------------------------------------------------------------ the gripper
    def status(self) -> GripperStatus:
        return GripperStatus(*(self.get(n) for n in ("ACT", "GTO", "STA", "OBJ", "FLT", "POS", "PRE")))

    def _fault(self, status: GripperStatus, doing: str) -> HardwareError:
        text = FAULTS.get(status.flt, "unknown fault")
        return HardwareError(
            f"{self.where}: fault 0x{status.flt:02X} while {doing} ({text}); clear it with a reactivation "
            "(dough rig check shows the state)"
        )

    def _wait(self, done, timeout: float, doing: str) -> GripperStatus:
        deadline = time.monotonic() + timeout
        while True:
            status = self.status()
            # "action delayed" is expected while (re)activating, a fault while moving
            if status.flt != 0 and not (status.flt == 0x05 and not doing.startswith("moving")):
                raise self._fault(status, doing)
            if done(status):
                return status
            if time.monotonic() > deadline:
                raise HardwareError(
                    f"{self.where}: still not done {doing} after {timeout:g} s ({status.describe()}); "
                    "check the fingers move freely"
                )
            time.sleep(POLL)

    def activate(self) -> GripperStatus:
        """Activate unless active (the fingers close and open once while activating)."""
        status = self.status()
        if status.active and status.flt == 0:
            return status
        self.set(ACT=0)
        self.set(ATR=0)
        self._wait(lambda s: s.act == 0 and s.sta == 0, self.cfg.activation_timeout, "resetting")
        self.set(ACT=1)
        return self._wait(lambda s: s.sta == 3, self.cfg.activation_timeout, "activating")

    def move(self, position: int) -> GripperStatus:
        """Go to `position` (0-255) at the configured speed and force, one line; returns the status
        once there. HardwareError if it stops more than `position_tolerance` short."""
        if not 0 <= position <= 255:
            raise HardwareError(f"{self.where}: position {position} is outside 0-255")
        status = self.status()
        if not status.active:
            raise HardwareError(f"{self.where}: not active ({status.describe()}); run dough rig check")
        self.set(POS=position, SPE=self.cfg.speed, FOR=self.cfg.force, GTO=1)
        final = self._wait(
            lambda s: s.pre == position and s.obj != 0, self.cfg.move_timeout, f"moving to {position}"
        )
        if abs(final.pos - position) > self.cfg.position_tolerance:
            raise HardwareError(
                f"{self.where}: stopped at position {final.pos} of {position} (OBJ {final.obj}: something "
                "blocks the fingers); check the band and its sleeves"
            )
        return final

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()
