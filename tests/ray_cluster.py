"""A Ray cluster of two nodes on this machine, with Ray's token authentication, for the tests of the
Ray executor (`make test-distributed`).

Each node is a `ray start --block` in a process session of its own, so stopping the cluster stops
exactly the processes it started (the head's GCS and raylet, the second node's raylet, their
workers), never another Ray of this machine's; `ray stop` would stop them all.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

START_S = 120.0  # the nodes of a loaded 2-core machine take about 10 s to come up

# Run by a fresh interpreter: connects as a client would and waits for both nodes.
WAIT_FOR_NODES = """
import sys, time, ray
ray.init(address=sys.argv[1], log_to_driver=False)
deadline = time.monotonic() + float(sys.argv[2])
while sum(node["Alive"] for node in ray.nodes()) < 2:
    if time.monotonic() > deadline:
        sys.exit("the second node did not join")
    time.sleep(0.5)
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(process: subprocess.Popen) -> None:
    """SIGTERM to the node's whole session, SIGKILL to what is left after 10 s."""
    for sig, wait_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 10.0)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(wait_s)
            # The session may outlive its leader for a moment: its other processes get the signal too.
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, sig)
            return


@contextlib.contextmanager
def two_node_cluster(token: str | None = None) -> Iterator[tuple[str, dict[str, str]]]:
    """Start a head and a second node (one CPU each) with RAY_AUTH_MODE=token and a fresh token; yield
    (address, the environment a client needs: the mode and the token). Stops both on the way out."""
    env = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": token or secrets.token_hex(32)}
    node_env = {**os.environ, **env}
    ray = str(Path(sys.executable).with_name("ray"))
    port = free_port()
    address = f"127.0.0.1:{port}"
    # Ray keeps sockets under its temp dir, whose paths must stay short (about 100 characters).
    temp = Path(tempfile.mkdtemp(prefix="dough-ray-", dir="/tmp"))
    log = (temp / "nodes.log").open("w")
    options = ["--num-cpus", "1", "--block", "--disable-usage-stats", "--object-store-memory", "100000000"]
    nodes = []
    try:
        nodes.append(subprocess.Popen(
            [ray, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port), "--temp-dir",
             str(temp), "--include-dashboard", "false", *options],
            env=node_env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        ))  # fmt: skip
        deadline = time.monotonic() + START_S
        while True:  # the head answers once its GCS is up
            probe = subprocess.run(
                [ray, "status", "--address", address], env=node_env, capture_output=True, timeout=60
            )
            if probe.returncode == 0:
                break
            if time.monotonic() > deadline or nodes[0].poll() is not None:
                raise RuntimeError(f"the Ray head did not start; see {temp / 'nodes.log'}")
            time.sleep(1.0)
        nodes.append(subprocess.Popen(
            [ray, "start", "--address", address, "--node-ip-address", "127.0.0.1", *options],
            env=node_env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        ))  # fmt: skip
        subprocess.run(
            [sys.executable, "-c", WAIT_FOR_NODES, address, str(START_S)], env=node_env, check=True,
            capture_output=True, timeout=START_S + 30,
        )  # fmt: skip
        yield address, env
    finally:
        for node in reversed(nodes):
            _stop(node)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)
