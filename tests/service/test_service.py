"""systemd integration: the notification datagram, readiness after the ports listen, the unit."""

from __future__ import annotations

import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from grasplook.daemon import service
from grasplook.daemon.service import notify, render_unit

pytestmark = pytest.mark.skipif(not hasattr(socket, "AF_UNIX"), reason="unix sockets")


def _listener(address) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(address)
    sock.settimeout(5.0)
    return sock


def test_notify_writes_one_datagram_to_a_path_socket(tmp_path):
    path = str(tmp_path / "notify")
    with _listener(path) as sock:
        assert notify("READY=1", "STATUS=serving", environ={"NOTIFY_SOCKET": path})
        assert sock.recv(4096) == b"READY=1\nSTATUS=serving"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="abstract unix sockets are Linux-only")
def test_notify_understands_abstract_socket_names():
    name = f"grasplook-test-{time.monotonic_ns()}"
    with _listener("\0" + name) as sock:
        assert notify("STOPPING=1", environ={"NOTIFY_SOCKET": "@" + name})
        assert sock.recv(4096) == b"STOPPING=1"


def test_notify_without_systemd_or_with_a_dead_socket_does_nothing(tmp_path):
    assert not notify("READY=1", environ={})
    assert not notify("READY=1", environ={"NOTIFY_SOCKET": str(tmp_path / "nobody")})
    assert not notify("READY=1", environ={"NOTIFY_SOCKET": "relative/name"})


def test_ready_comes_after_the_ports_listen_and_stopping_on_sigterm(tmp_path):
    import json
    import os

    from tests.e2e.daemon import EPHEMERAL

    path = str(tmp_path / "notify")
    ready = tmp_path / "ready.json"
    env = {**os.environ, **EPHEMERAL, "GRASPLOOK_RECORDING__DIRECTORY": str(tmp_path / "sessions"),
           "NOTIFY_SOCKET": path}
    with _listener(path) as sock, open(tmp_path / "serve.log", "wb") as log:
        process = subprocess.Popen([sys.executable, "-m", "grasplook", "serve", "--mock", "--ready-file", str(ready)],
                                   env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            sock.settimeout(60.0)
            first = sock.recv(4096).decode().split("\n")
            assert first[0] == "READY=1", first
            # At READY the ports listen: connect to each without waiting.
            endpoints = json.loads(ready.read_text())
            for url in (endpoints["twin_url"], endpoints["haptic_tcp"]):
                host, port = url.removeprefix("ws://").split("/")[0].rsplit(":", 1)
                socket.create_connection((host, int(port)), timeout=1.0).close()
            started = time.monotonic()
            process.send_signal(signal.SIGTERM)
            sock.settimeout(10.0)
            assert sock.recv(4096) == b"STOPPING=1"
            assert process.wait(service.SHUTDOWN_BOUND_S) == 0
            assert time.monotonic() - started < service.SHUTDOWN_BOUND_S
        finally:
            if process.poll() is None:
                process.kill()
                process.wait(5)


def test_unit_is_filled_in_for_this_install(tmp_path):
    text = render_unit(python="/opt/venv/bin/python", config=Path("/etc/grasplook/config.toml"),
                       working_directory=Path("/var/lib/grasplook"), user="lab", priority=40, cpus=[0, 1, 2], nice=0)
    lines = text.splitlines()
    assert "ExecStart=/opt/venv/bin/python -m grasplook serve --config /etc/grasplook/config.toml" in lines
    for line in ("Type=notify", "Restart=on-failure", "LimitRTPRIO=40", "CPUAffinity=0 1 2", "Nice=0", "User=lab",
                 f"TimeoutStopSec={service.TIMEOUT_STOP_S}", "StandardOutput=journal",
                 "WorkingDirectory=/var/lib/grasplook"):
        assert line in lines
    assert "{" not in text  # every placeholder filled


def test_service_unit_command_prints_a_unit_that_systemd_accepts(tmp_path):
    out = subprocess.run([sys.executable, "-m", "grasplook", "service", "unit"], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.startswith("# GraspLook") and f"ExecStart={sys.executable} -m grasplook serve" in out
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze not installed: the unit was not verified by systemd")
    unit = tmp_path / "grasplook.service"
    unit.write_text(out)
    result = subprocess.run([analyze, "verify", str(unit)], capture_output=True, text=True, timeout=60, check=False)
    if result.returncode != 0 and "System has not been booted with systemd" in result.stderr:
        pytest.skip("systemd-analyze cannot run here (not booted with systemd)")
    assert result.returncode == 0, result.stderr
