"""The devices' bytes (tests/hardware/fixtures/) against both sides: the fakes the other tests use
answer each recorded request with exactly the recorded bytes, and the drivers work against a
replay of the recordings (the URCap: activation and a move; the Net F/T: stream, bias, wrench)."""

from __future__ import annotations

import re
import socket
import struct
import time

import numpy as np
import pytest

from dough_cli.backends.hardware.gripper import RobotiqGripper
from dough_cli.errors import HardwareError

from .conftest import rig_config
from .replay import RECORD, ReplayRDT, ReplayURCap, fixture
from .socket_fakes import FakeRDT, FakeURCap

URCAP = fixture("urcap_exchange.json")
RDT = fixture("netft_rdt_exchange.json")


def gripper_cfg(port: int, **more):
    return rig_config(
        **{"gripper.host": "127.0.0.1", "gripper.port": port, **{f"gripper.{k}": v for k, v in more.items()}}
    ).gripper


def read_exactly(conn: socket.socket, n: int, timeout: float = 1.0) -> bytes:
    """`n` bytes, then whatever else arrives within 50 ms (nothing, from a device that frames right)."""
    data, deadline = b"", time.monotonic() + timeout
    while len(data) < n and time.monotonic() < deadline:
        conn.settimeout(max(deadline - time.monotonic(), 0.001))
        try:
            chunk = conn.recv(256)
        except TimeoutError:
            break
        if not chunk:
            break
        data += chunk
    conn.settimeout(0.05)
    try:
        data += conn.recv(256)
    except TimeoutError:
        pass
    return data


# ---------------------------------------------------------------------------------- Robotiq URCap


@pytest.mark.parametrize("exchange,mode", [("activate_and_move", "ok"), ("estop", "estop")])
def test_the_fake_urcap_answers_each_recorded_request_with_the_recorded_bytes(exchange, mode):
    fake = FakeURCap(mode=mode)
    fake.vars.update(URCAP["initial"])
    try:
        with socket.create_connection(("127.0.0.1", fake.port), timeout=1.0) as conn:
            for request, reply in URCAP[exchange]:
                conn.sendall(request.encode())
                assert read_exactly(conn, len(reply)) == reply.encode(), request
    finally:
        fake.stop()


def test_the_recorded_urcap_frames_a_set_by_its_three_bytes_and_a_get_by_its_line():
    pairs = URCAP["activate_and_move"]
    assert {reply for request, reply in pairs if request.startswith("SET ")} == {"ack"}
    for request, reply in pairs:
        if request.startswith("GET "):
            name = request.split()[1]
            assert reply.endswith("\n") and reply.split()[0] == name and reply.split()[1].isdigit()


def test_the_gripper_driver_activates_and_moves_against_the_recorded_urcap():
    replay = ReplayURCap(URCAP["activate_and_move"])
    gripper = RobotiqGripper(gripper_cfg(replay.port, timeout=0.5))
    try:
        t0 = time.monotonic()
        assert gripper.activate().active
        final = gripper.move(120)
        assert (final.pos, final.obj) == (120, 3)
        assert replay.finished, (replay.answered, replay.unexpected)
        assert time.monotonic() - t0 < 2.0  # no exchange waited out its deadline
    finally:
        gripper.close()
        replay.stop()


def test_the_gripper_driver_reads_the_recorded_estop_replies_as_a_gripper_not_ready():
    replay = ReplayURCap(URCAP["estop"])
    gripper = RobotiqGripper(gripper_cfg(replay.port, timeout=0.5))
    try:
        for call in (gripper.status, lambda: gripper.set(ACT=0)):
            t0 = time.monotonic()
            with pytest.raises(HardwareError, match=r"the gripper is not ready \(an emergency stop") as err:
                call()
            assert "is port" not in str(err.value) and time.monotonic() - t0 < 0.4
        assert replay.finished, (replay.answered, replay.unexpected)
    finally:
        gripper.close()
        replay.stop()


# ---------------------------------------------------------------------------------- ATI Net F/T RDT


def test_each_recorded_rdt_record_is_its_fields_packed():
    for step in RDT["exchange"] + RDT["stream"]:
        assert len(bytes.fromhex(step["request"])) == 8
        for reply in step["replies"]:
            assert list(RECORD.unpack(bytes.fromhex(reply["hex"]))) == reply["fields"]


def receive(sock: socket.socket, n: int, quiet: float = 0.05) -> list[bytes]:
    """Up to `n` datagrams (1 s at most), then any that follow within `quiet` s."""
    got, deadline = [], time.monotonic() + 1.0
    while len(got) < n and time.monotonic() < deadline:
        sock.settimeout(max(deadline - time.monotonic(), 0.001))
        try:
            got.append(sock.recv(64))
        except TimeoutError:
            break
    sock.settimeout(quiet)
    try:
        while True:
            got.append(sock.recv(64))
    except TimeoutError:
        pass
    return got


def test_the_fake_rdt_answers_each_recorded_request_with_the_recorded_datagrams():
    fake = FakeRDT(rate=RDT["rate_hz"], ft_sequence=RDT["initial"]["ft_sequence"])
    fake.force = np.array(RDT["initial"]["force"])
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            for step in RDT["exchange"]:
                sock.sendto(bytes.fromhex(step["request"]), ("127.0.0.1", fake.port))
                expected = [bytes.fromhex(r["hex"]) for r in step["replies"]]
                assert receive(sock, len(expected)) == expected, step["note"]
    finally:
        fake.stop()


def test_the_fake_rdt_streams_as_recorded_until_stopped():
    fake = FakeRDT(rate=RDT["rate_hz"], ft_sequence=RDT["initial"]["ft_sequence"])
    fake.force = np.array(RDT["initial"]["force"])
    start, stop = RDT["stream"]
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            sock.settimeout(1.0)
            sock.sendto(bytes.fromhex(start["request"]), ("127.0.0.1", fake.port))
            got = [sock.recv(64) for _ in range(len(start["replies"]) + 20)]
            last_read = time.monotonic()
            assert got[: len(start["replies"])] == [bytes.fromhex(r["hex"]) for r in start["replies"]]
            step = start["then"]
            for one, following in zip(got, got[1:], strict=False):
                a, b = RECORD.unpack(one), RECORD.unpack(following)
                assert (b[0] - a[0], b[1] - a[1], b[2:]) == (step["rdt_sequence"], step["ft_sequence"], a[2:])
            sock.sendto(bytes.fromhex(stop["request"]), ("127.0.0.1", fake.port))
            # What the stream sent between the last read and the stop (more on a busy machine), and
            # the record on its way when the stop landed; then nothing.
            sent_meanwhile = (time.monotonic() - last_read) * RDT["rate_hz"]
            time.sleep(0.05)
            assert len(receive(sock, 0)) <= sent_meanwhile + 2
            assert receive(sock, 0, quiet=0.1) == []
    finally:
        fake.stop()


def test_the_force_driver_streams_biases_and_reads_against_the_recorded_sensor():
    pytest.importorskip("pynetft")
    from dough_cli.backends.hardware.force import Axia80

    replay = ReplayRDT(RDT["stream"], rate=RDT["rate_hz"])
    cfg = rig_config(
        **{"force.host": "127.0.0.1", "force.rdt_port": replay.port, "force.samples": 10,
           "force.counts_per_force": RDT["calibration"]["counts_per_force"],
           "force.counts_per_torque": RDT["calibration"]["counts_per_torque"]}
    ).force  # fmt: skip
    try:
        sensor = Axia80(cfg)
        try:
            np.testing.assert_allclose(sensor.wrench(), [*RDT["initial"]["force"], 0, 0, 0], atol=1e-9)
            sensor.bias()
            np.testing.assert_allclose(sensor.wrench(), np.zeros(6), atol=1e-9)
            rate = re.match(r"streaming, (\d+) Hz, ", sensor.describe())
            assert rate and 400 <= int(rate.group(1)) <= 600, rate  # the replay's 500 Hz
        finally:
            sensor.close()
        time.sleep(0.05)
        assert replay.finished, (replay.answered, [struct.unpack("!HHI", u) for u in replay.unexpected])
    finally:
        replay.stop()
