"""SIGTERM / SIGINT end `grasplook serve` within its bound in every state, robot motion first.

Each test sends the signal at one moment of the daemon's life — starting, perception loading,
robot unreachable, connecting to a controller that never answers, engaged — and asserts the
process exits with status 0 within ``SHUTDOWN_BOUND_S`` plus the time a loaded 2-core
machine needs to start and tear down an interpreter.
"""

from __future__ import annotations

import asyncio
import signal
import socket
import subprocess
import time

import pytest

from grasplook.daemon.app import SHUTDOWN_BOUND_S
from tests.e2e.daemon import spawn_daemon, start_daemon, wait_for_log
from tests.e2e.test_serve_mock import wait_ready

pytestmark = pytest.mark.slow

EXIT_BOUND_S = SHUTDOWN_BOUND_S + 3.0
QUIET = {"GRASPLOOK_MOCK__CAMERA": "false", "GRASPLOOK_PERCEPTION__ENABLED": "false"}


def stop_within_bound(process: subprocess.Popen, log_path, sig: int = signal.SIGTERM) -> float:
    """Send ``sig``; the exit status must be 0 within EXIT_BOUND_S. Returns the seconds it took."""
    sent_s = time.monotonic()
    process.send_signal(sig)
    try:
        status = process.wait(EXIT_BOUND_S)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        raise AssertionError(f"still running {EXIT_BOUND_S} s after {signal.Signals(sig).name}:\n"
                             f"{log_path.read_text(errors='replace')}") from None
    assert status == 0, f"exit status {status}:\n{log_path.read_text(errors='replace')}"
    return time.monotonic() - sent_s


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_while_starting(tmp_path, sig):
    process, _, log_path = spawn_daemon(tmp_path, QUIET)
    wait_for_log(process, log_path, "starting (pid")
    stop_within_bound(process, log_path, sig)


def test_signal_while_perception_loads(tmp_path):
    process, ready, log_path = spawn_daemon(tmp_path, {"GRASPLOOK_MOCK__CAMERA": "true"})
    wait_for_log(process, log_path, "perception: loading the detector")
    stop_within_bound(process, log_path)
    assert "perception ready" not in log_path.read_text(), "the signal came too late to test the load"
    assert not ready.exists(), "a stopped start-up must not report itself ready"


def test_signal_while_robot_unreachable(tmp_path):
    with socket.socket() as probe:  # a port with nothing listening
        probe.bind(("127.0.0.1", 0))
        closed_port = probe.getsockname()[1]
    env = {**QUIET, "GRASPLOOK_ROBOT__HOST": "127.0.0.1", "GRASPLOOK_ROBOT__RTDE_PORT": str(closed_port),
           "GRASPLOOK_GRIPPER__ENABLED": "false", "GRASPLOOK_RECORDING__ENABLED": "false"}
    daemon = start_daemon(tmp_path, env, mock=False)
    wait_for_log(daemon.process, daemon.log_path, "cannot connect")
    stop_within_bound(daemon.process, daemon.log_path)
    assert "robot not connected" in daemon.log()


def test_signal_while_connecting_to_a_silent_controller(tmp_path):
    with socket.socket() as silent:  # accepts the connection, never answers a request
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        env = {**QUIET, "GRASPLOOK_ROBOT__HOST": "127.0.0.1",
               "GRASPLOOK_ROBOT__RTDE_PORT": str(silent.getsockname()[1]),
               "GRASPLOOK_GRIPPER__ENABLED": "false", "GRASPLOOK_RECORDING__ENABLED": "false"}
        daemon = start_daemon(tmp_path, env, mock=False)
        silent.settimeout(10.0)
        connection, _ = silent.accept()  # the driver is now waiting for a reply
        with connection:
            stop_within_bound(daemon.process, daemon.log_path)


async def test_signal_while_engaged_stops_the_robot_first(tmp_path):
    daemon = start_daemon(tmp_path, QUIET)
    sender = daemon.operator()
    try:
        await wait_ready(daemon.twin_url)
        sender.send(buttons=0)  # an observed release, then the press engages
        deadline = time.monotonic() + 10.0
        while "engaged (source" not in daemon.log() and time.monotonic() < deadline:
            sender.send()
            await asyncio.sleep(0.004)
        assert "engaged (source" in daemon.log(), daemon.log()
        for k in range(50):  # moving when the signal comes
            sender.send((0.0, 0.0002 * k, 0.0))
            await asyncio.sleep(0.004)
        await asyncio.to_thread(stop_within_bound, daemon.process, daemon.log_path)
    finally:
        sender.close()
        if daemon.process.poll() is None:
            daemon.process.kill()
            daemon.process.wait()
    log = daemon.log()
    assert "robot motion stopped and acknowledged" in log, log
    assert log.index("stopping robot motion") < log.index("robot motion stopped and acknowledged")
