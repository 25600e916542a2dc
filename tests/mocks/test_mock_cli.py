"""`grasplook mock ...` on the shared service runner: the ports line, SIGINT and SIGTERM both
stop a service with status 0, a taken port is one line and status 1, the module is light."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys

import pytest

HOST = "127.0.0.1"


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "grasplook", "mock", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def ports_of(line: str) -> dict[str, int]:
    """`NAME on HOST: name PORT, name PORT (Ctrl-C stops)` → {name: port}."""
    assert re.fullmatch(r".+ on 127\.0\.0\.1: (\w+ \d+)(, \w+ \d+)* \(Ctrl-C stops\)\n", line), line
    return {name: int(port) for name, port in re.findall(r"(\w+) (\d+)", line.split(": ", 1)[1])}


def test_module_imports_only_argparse():
    code = ("import sys; import grasplook.mocks.cli; "
            "print(sorted(m for m in sys.modules if m.startswith('grasplook')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=30)
    assert out.stdout.strip() == "['grasplook', 'grasplook.mocks', 'grasplook.mocks.cli']"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_gripper_serves_until_a_stop_signal(sig):
    proc = start("gripper", "--port", "0", "--object-width-mm", "30")
    try:
        port = ports_of(proc.stdout.readline())["urcap"]
        with socket.create_connection((HOST, port), timeout=2.0) as sock:
            sock.sendall(b"GET STA\n")
            assert sock.recv(1024) == b"STA 0\n"
        proc.send_signal(sig)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


def test_taken_port_is_one_line_and_status_1():
    with socket.socket() as taken:
        taken.bind((HOST, 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "grasplook", "mock", "gripper", "--port", str(port)],
                              capture_output=True, text=True, timeout=30)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("grasplook: mock gripper: cannot listen on 127.0.0.1") and str(port) in lines[0]


def test_haptic_player_stops_on_sigterm():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as receiver:
        receiver.bind((HOST, 0))
        receiver.settimeout(10.0)
        proc = start("haptic", "--port", str(receiver.getsockname()[1]), "--loops", "0", "--rate", "100")
        try:
            assert len(receiver.recv(256)) > 0  # packets arrive
            proc.send_signal(signal.SIGTERM)
            out, _ = proc.communicate(timeout=10)
            assert proc.returncode == 0 and "stopped playing motion 'reach'" in out
        finally:
            if proc.poll() is None:
                proc.kill()


def _fifo_permitted() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (OSError, AttributeError):
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def _policy(pid: int) -> int:
    """Field 41 of /proc/PID/stat: the main thread's scheduling policy (1 = SCHED_FIFO)."""
    stat = open(f"/proc/{pid}/stat").read()
    return int(stat[stat.rfind(")") + 2:].split()[38])


def test_haptic_player_sends_from_a_realtime_loop_when_asked():
    if not _fifo_permitted():
        pytest.skip("SCHED_FIFO is not permitted here (no rtprio limit)")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as receiver:
        receiver.bind((HOST, 0))
        receiver.settimeout(10.0)
        proc = start("haptic", "--port", str(receiver.getsockname()[1]), "--loops", "0", "--rate", "100",
                     "--realtime-priority", "7")
        try:
            assert len(receiver.recv(256)) > 0
            assert _policy(proc.pid) & 0xff == os.SCHED_FIFO
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=10)
    refused = subprocess.run([sys.executable, "-m", "grasplook", "mock", "haptic", "--realtime-priority", "100"],
                             capture_output=True, text=True, timeout=30)
    assert refused.returncode == 2 and "--realtime-priority: 100 is not in 0-99" in refused.stderr
