"""`grasplook serve --mock` as a real subprocess, driven and observed over loopback."""

import asyncio
import json
import time

import numpy as np
import pytest
from websockets.asyncio.client import connect

from grasplook.config import Settings
from grasplook.kinematics import IKSolver, get_model, tcp2base
from tests.e2e.daemon import JointWatcher

pytestmark = pytest.mark.slow

SETTINGS = Settings()
MODEL = get_model(SETTINGS.robot.model)
Q_START = SETTINGS.mock.robot_start_q_rad
TCP2FLANGE = np.eye(4)
TCP2FLANGE[:3, 3] = SETTINGS.robot.tcp2flange_m


async def wait_ready(url: str, timeout_s: float = 15.0) -> None:
    """Until the twin reports the robot connected with its program running."""
    deadline = time.monotonic() + timeout_s
    async with connect(url) as ws:
        while time.monotonic() < deadline:
            message = json.loads(await asyncio.wait_for(ws.recv(), 5))
            if message["type"] == "state" and message["robot"]["program_ready"]:
                return
    raise AssertionError("robot never became ready")


def expected_q(delta_haptic_m, scale) -> tuple:
    start = tcp2base(MODEL, Q_START, TCP2FLANGE)
    solver = IKSolver(MODEL, tcp2flange=TCP2FLANGE, loop_rate_hz=1.0, velocity_policy="refuse")
    haptic2base = np.asarray(SETTINGS.mapping.haptic2base_rotation)
    target = start[:3, 3] + scale * haptic2base @ np.asarray(delta_haptic_m)
    return solver.solve(tuple(target), tuple(map(tuple, start[:3, :3])), Q_START)


def handle_correction_m(q_now, q_want, scale) -> np.ndarray:
    """The handle motion (haptic frame, m) that takes the tool from q_now's TCP to q_want's."""
    error_base = tcp2base(MODEL, q_want, TCP2FLANGE)[:3, 3] - tcp2base(MODEL, q_now, TCP2FLANGE)[:3, 3]
    return np.asarray(SETTINGS.mapping.haptic2base_rotation).T @ error_base / scale


async def test_engaged_motion_reaches_the_ik_solution_and_sigterm_exits_0(daemon):
    await wait_ready(daemon.twin_url)
    watcher = JointWatcher(daemon.rtde_port)
    await watcher.start()
    # The operator presses again after a host stall, and after a stale verdict too: this sender
    # shares the test process, which the daemon's children can starve past the stale limit on two
    # CPUs (seen once in a plain clean-clone run: 0.3 s after the engage, no stall, rightly
    # haptic_stale). Staleness is tested in tests/safety and at the end of this test (one packet
    # after a pause, sent without the re-press).
    haptic = daemon.operator(carry_on_after=("host_stall", "haptic_stale"))
    try:
        await watcher.wait_samples(5)
        assert watcher.q == pytest.approx(Q_START, abs=1e-6)
        # unengaged motion: the robot must not move
        await haptic.play(lambda u: (-0.03 * u, 0.0, 0.0), 0.5, buttons=0)
        await asyncio.sleep(0.2)
        assert watcher.q == pytest.approx(Q_START, abs=1e-6)
        # engaged: 3 cm away and 2 cm down in the haptic frame, ×3 in the base frame
        delta = (-0.03, 0.0, -0.02)
        await haptic.play(lambda u: tuple(d * u for d in delta), 1.5)
        want = expected_q(delta, SETTINGS.mapping.scale)
        hold = np.asarray(delta)
        for _ in range(10):  # hold there while the arm settles (a loaded machine gets up to 5 s)
            await haptic.play(lambda u, hold=hold: tuple(hold), 0.5)
            if watcher.q == pytest.approx(want, abs=2e-3):
                break
            if haptic.re_engages:  # a host stall cost ground in clutch mode: steer by what the arm shows
                hold = hold + handle_correction_m(watcher.q, want, SETTINGS.mapping.scale)
        assert watcher.q == pytest.approx(want, abs=2e-3), f"re-engaged {haptic.re_engages} times"
        await haptic.play(lambda u: tuple(hold), 1.0)  # and settles there (servoj smoothing converges)
        # stale input (no packets): the arm stays where it is
        q_held = watcher.q
        await asyncio.sleep(0.5)
        haptic.send(delta)  # one packet with engage after a pause: needs a new press, no motion
        await asyncio.sleep(0.3)
        assert watcher.q == pytest.approx(q_held, abs=1e-4)
    finally:
        haptic.close()
        watcher.close()
    assert daemon.terminate() == 0
    log = daemon.log()
    assert log.index("robot motion stopped and acknowledged") < log.index("stopped\n", log.index("acknowledged") + 1)


async def test_twin_streams_state_at_50_hz_with_consecutive_seq(daemon):
    async with connect(daemon.twin_url) as ws:
        hello = json.loads(await ws.recv())
        assert hello["type"] == "hello" and hello["robot_model"] == "ur3"
        assert len(hello["classes"]) == 8
        arrivals, seqs = [], []
        stalled_s = daemon.host_stall_s()
        while len(seqs) < 151:
            message = json.loads(await asyncio.wait_for(ws.recv(), 2))
            if message["type"] == "state":
                arrivals.append(time.monotonic())
                seqs.append(message["seq"])
        stalled_s = daemon.host_stall_s() - stalled_s  # the time the host took from us all meanwhile
        dropped = _gauge(daemon.metrics(), "grasplook_twin_dropped_frames")  # this client's, while connected
    # Consecutive, except where the server says it dropped a state for this client: its outbox
    # holds two, and the catch-up after a host stall can outrun a client the stall froze too.
    missing = sum(b - a - 1 for a, b in zip(seqs, seqs[1:]))
    assert all(b > a for a, b in zip(seqs, seqs[1:])) and missing == dropped, (seqs, dropped)
    assert missing == 0 or stalled_s > 0, (seqs, dropped)
    # The rate over the steady intervals. A host stall freezes the daemon and this client together
    # and shows as one long interval (the broadcast skips the ticks it missed, one send on waking);
    # those must add up to no more than the stalls the daemon counted (a stall before the first
    # or after the last state counts there too), each give or take two periods, and one ~0.1 s
    # silence beside (the host taking this client's vCPU alone, docs/deployment.md).
    period_s = 1 / 50
    intervals_s = [b - a for a, b in zip(arrivals, arrivals[1:])]
    gaps_s = [d for d in intervals_s if d > 3 * period_s]
    steady_s = [d for d in intervals_s if d <= 3 * period_s]
    assert sum(gaps_s) <= stalled_s + 2 * period_s * len(gaps_s) + 0.11, (gaps_s, stalled_s)
    rate_hz = len(steady_s) / sum(steady_s)
    assert 45.0 <= rate_hz <= 55.0, (rate_hz, gaps_s, stalled_s)
    assert daemon.terminate() == 0


def _gauge(metrics_text: str, name: str) -> float:
    (value,) = [float(line.split()[-1]) for line in metrics_text.splitlines() if line.startswith(name + " ")]
    return value


async def test_health_and_metrics(daemon):
    await wait_ready(daemon.twin_url)
    base = daemon.endpoints["health_url"].rsplit("/", 1)[0]
    host, port = base.removeprefix("http://").split(":")
    for path, needle in (("/health", b'"status": "ok"'), ("/metrics", b"grasplook_haptic_dropped")):
        reader, writer = await asyncio.open_connection(host, int(port))
        writer.write(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
        data = await asyncio.wait_for(reader.read(1 << 20), 5)
        writer.close()
        assert b"200 OK" in data and needle in data, data[:500]
    health = daemon.health()
    # the mock robot and gripper run in a child of their own; each process's CPU use is listed
    processes = health["processes"]
    assert processes["daemon"]["pid"] == daemon.process.pid and processes["children"], processes
    assert all(c["cpu_percent"] >= 0 for c in processes["children"])
    assert set(health["host_stalls"]) >= {"count", "total_ms", "longest_ms", "by_kind", "last"}
    assert "grasplook_host_stall_seconds_total" in daemon.metrics()
    assert daemon.terminate() == 0
