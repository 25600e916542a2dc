"""A host stall end to end: `serve --mock` stopped for 250 ms while engaged (SIGSTOP: nothing in
the daemon's process runs, as when a VM's host takes the machine). The mock robot, in its own
process, goes on like a real controller: its watchdog halts the arm. The daemon names the
disengage host_stall, counts and records the stall, resumes nothing by itself, and follows
again after the operator releases and presses."""

from __future__ import annotations

import asyncio
import os
import signal
import time

import pytest

from grasplook.trials.reader import read_recording
from tests.e2e.daemon import JointWatcher

pytestmark = pytest.mark.slow


async def wait_until(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.02)


async def engage(daemon, operator, path) -> None:
    """Release, press and play *path*: engaged at the end. Another host stall meanwhile (the
    suite's stall emulator, a shared host) is ridden through as an operator would: release,
    press, go on. At the emulator's default severity (a stall every 2 s on average, and the
    servo program re-arming after each) a second of play without one is a toss-up: at most ten
    tries."""
    for _ in range(10):
        await operator.release()
        await operator.play(path, 1.0)
        if daemon.health()["teleop"]["engaged"]:
            return
        assert daemon.disengages()[-1:] == ["host_stall"], daemon.disengages()
    raise AssertionError(f"not engaged after ten presses: {daemon.disengages()}")


async def test_a_stalled_daemon_disengages_as_host_stall_and_waits_for_the_operator(daemon, tmp_path):
    watcher = JointWatcher(daemon.rtde_port)
    await watcher.start()
    operator = daemon.operator()
    operator.hand.may_carry_on = False  # this test presses again itself
    try:
        await wait_until(lambda: daemon.health()["robot"]["connected"], 20, "the robot")
        await engage(daemon, operator, lambda u: (-0.01 * u, 0.0, 0.0))
        stalls_before = daemon.health()["host_stalls"]["count"]
        hold = asyncio.create_task(operator.play(lambda u: (-0.01, 0.0, 0.0), 2.0))  # the button held throughout
        await asyncio.sleep(0.3)
        os.kill(daemon.process.pid, signal.SIGSTOP)
        time.sleep(0.25)  # blocks this loop too: the sender stops with the daemon, as in a VM stall
        os.kill(daemon.process.pid, signal.SIGCONT)
        await hold
        health = daemon.health()
        assert not health["teleop"]["engaged"] and health["teleop"]["hold_reason"] == "host_stall", health["teleop"]
        stalls = health["host_stalls"]
        assert stalls["count"] > stalls_before and stalls["longest_ms"] >= 200, stalls
        assert daemon.disengages()[-1] == "host_stall"
        assert "host stall: the daemon was not scheduled" in daemon.log()  # the one-time warning
        # nothing resumes by itself: the button held all along did not re-engage
        q_held = watcher.q
        await operator.play(lambda u: (-0.01 - 0.01 * u, 0.0, 0.0), 0.5)
        assert not daemon.health()["teleop"]["engaged"]
        assert max(abs(a - b) for a, b in zip(watcher.q, q_held)) < 1e-4
        # release + press: follows again (the servo program re-armed on its own)
        await engage(daemon, operator, lambda u: (-0.02 - 0.01 * u, 0.0, 0.0))
        assert max(abs(a - b) for a, b in zip(watcher.q, q_held)) > 1e-3
        metrics = daemon.metrics()
        assert 'grasplook_host_stalls_total{kind="guest"}' in metrics
    finally:
        operator.close()
        watcher.close()
    assert daemon.terminate() == 0
    (session,) = list((tmp_path / "sessions").iterdir())
    events = [m for _, m in read_recording(session).channel("events") if m.get("event") == "host_stall"]
    assert any(m["duration_s"] >= 0.2 and m["kind"] in ("guest", "vm") for m in events), events
