"""The fake controller (rtde_server.py) and the plain-Python probe (rtde_probe.py) against the bytes a
real UR controller exchanges (fixtures/rtde_exchange.json): the fake answers each request in them,
and the probe reads them, the text message a controller may send in between included."""

from __future__ import annotations

import json
import socket
import struct
import threading
from pathlib import Path

import pytest

from dough_cli.backends.hardware import rtde_probe
from dough_cli.errors import HardwareError

from .fakes import rtde_server

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "rtde_exchange.json").read_text())
REPLAY_HOST = "127.0.0.5"  # the probe's port is fixed: an address of its own


def raw(text: str) -> bytes:
    return bytes.fromhex(text.replace(" ", ""))


def packages(data: bytes) -> list[tuple[str, bytes]]:
    """(type, whole package) of each RTDE package in `data`."""
    out = []
    while data:
        size = struct.unpack(">H", data[:2])[0]
        out.append((chr(data[2]), data[:size]))
        data = data[size:]
    return out


def read_package(conn: socket.socket) -> tuple[str, bytes]:
    head = read_exact(conn, 3)
    size = struct.unpack(">H", head[:2])[0]
    return chr(head[2]), head + read_exact(conn, size - 3)


def read_exact(conn: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        assert chunk, "the connection closed"
        data += chunk
    return data


def assert_answers_like(got: tuple[str, bytes], expected: bytes, compare: str, what: str) -> None:
    kind, package = got
    want_kind, want = packages(expected)[-1]
    assert kind == want_kind, what
    if compare == "bytes":
        assert package == want, what
    elif compare == "framing":
        assert len(package) == len(want), what
    else:  # types: the output types after the recipe id
        assert package[4:] == want[4:], what


def test_the_fake_controller_answers_as_a_real_one():
    with rtde_server("ok") as host, socket.create_connection((host, rtde_probe.RTDE_PORT), timeout=2) as conn:
        for step in FIXTURE["handshake"]:
            if step["client"]:
                conn.sendall(raw(step["client"]))
            got = read_package(conn)
            while got[0] == "U" and packages(raw(step["controller"]))[-1][0] != "U":
                got = read_package(conn)  # streamed packages before the answer to a pause
            assert_answers_like(got, raw(step["controller"]), step["compare"], step["what"])


def test_the_fake_controller_names_an_output_it_does_not_have_as_a_real_one_does():
    step = FIXTURE["unknown_output"]
    version = FIXTURE["handshake"][0]
    with rtde_server("ok") as host, socket.create_connection((host, rtde_probe.RTDE_PORT), timeout=2) as conn:
        conn.sendall(raw(version["client"]))
        read_package(conn)
        conn.sendall(raw(step["client"]))
        assert_answers_like(read_package(conn), raw(step["controller"]), step["compare"], step["what"])


def test_the_fake_dashboard_answers_as_a_real_one():
    dashboard = FIXTURE["dashboard"]
    with (
        rtde_server("ok") as host,
        socket.create_connection((host, rtde_probe.DASHBOARD_PORT), timeout=2) as conn,
    ):
        reader = conn.makefile("rb")
        assert reader.readline().decode() == dashboard["greeting"]
        for step in dashboard["exchanges"]:
            conn.sendall(step["client"].encode())
            answer = reader.readline().decode()
            # the version and the serial number are the robot's own: the same form
            if step["client"].startswith("PolyscopeVersion"):
                assert answer.startswith("URSoftware ") and answer.endswith(")\n")
            else:
                assert answer.strip().isdigit()


def replay(conn: socket.socket, seen: list[bytes]) -> None:
    """Answer the probe with the fixture's controller bytes, each after the client bytes it follows."""
    for step in FIXTURE["handshake"]:
        if step["client"]:
            seen.append(read_package(conn)[1])
        conn.sendall(raw(step["controller"]))


def test_the_probe_speaks_to_a_real_controllers_bytes():
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((REPLAY_HOST, rtde_probe.RTDE_PORT))
    server.listen(1)
    seen: list[bytes] = []

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            conn.settimeout(2)
            replay(conn, seen)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        state = rtde_probe.read_controller(REPLAY_HOST, 2.0, frequency=FIXTURE["recipe"]["frequency"])
    finally:
        thread.join(3)
        server.close()
    # what the probe sent is what the fixture says a client sends
    assert seen == [raw(step["client"]) for step in FIXTURE["handshake"] if step["client"]]
    assert state.version == (3, 15, 7, 106331)
    values = FIXTURE["recipe"]["values"]
    assert state.values["actual_TCP_pose"] == pytest.approx(tuple(values["actual_TCP_pose"]))
    assert state.robot_mode == values["robot_mode"] and state.safety_mode == values["safety_mode"]
    assert "PolyScope controller 3.15.7.106331, robot mode RUNNING, safety mode NORMAL" in state.describe()


def _cut_short(controller: bytes, cut: int) -> bytes:
    """`controller`'s packages with the data package ('U') `cut` bytes short, its size field to match."""
    out = b""
    for kind, package in packages(controller):
        if kind == "U":
            package = struct.pack(">H", len(package) - cut) + package[2:-cut]
        out += package
    return out


def test_a_data_package_cut_short_is_a_hardware_error_naming_the_arm():
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((REPLAY_HOST, rtde_probe.RTDE_PORT))
    server.listen(1)

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            conn.settimeout(2)
            for step in FIXTURE["handshake"]:
                if step["client"]:
                    read_package(conn)
                controller = raw(step["controller"])
                conn.sendall(_cut_short(controller, 8))
                if "U" in dict(packages(controller)):
                    return  # the probe stops at the package cut short: no pause follows

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        cut_short = rf"arm {REPLAY_HOST}: RTDE package 'U' of \d+ bytes, expected at least"
        with pytest.raises(HardwareError, match=cut_short):
            rtde_probe.read_controller(REPLAY_HOST, 2.0, frequency=FIXTURE["recipe"]["frequency"])
    finally:
        thread.join(3)
        server.close()
