"""The whole daemon in the test's event loop, on ephemeral loopback ports, with the mocks."""

import asyncio
import contextlib
import gc
import json
import time

import pytest
from websockets.asyncio.client import connect

from grasplook import realtime
from grasplook.config import load_settings
from grasplook.daemon.app import Application
from tests.e2e.daemon import EPHEMERAL, HapticSender


class Harness:
    def __init__(self, app: Application, endpoints):
        self.app = app
        self.endpoints = endpoints
        self.mock_robot = app.mocks[0]
        # The operator carries on after a host stall disengaged them (release, press, make up
        # the lost ground), and only then: any other disengage is what a test is about. A stale
        # input whose verdict is still pending (named within 0.3 s, stall_names.py) holds as
        # haptic_stale while last_disengage still names the disengage before it: wait for it.
        self.haptic = HapticSender(tuple(_split(endpoints.haptic_udp)),
                                   carry_on=lambda: (app.control.last_disengage == "host_stall"
                                                     and app.control.hold_reason != "haptic_stale"),
                                   clutch=lambda: app.mapper.mode == "clutch")

    async def wait_ready(self, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not (self.app.robot.state is not None and self.app.robot.state.program_ready):
            assert time.monotonic() < deadline, "robot never became ready"
            await asyncio.sleep(0.02)

    async def wait_for(self, predicate, timeout_s: float = 3.0, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            await asyncio.sleep(0.005)

    async def engaged_again(self, timeout_s: float = 2.0) -> None:
        """Engaged now, or again within ``timeout_s`` once the operator carried on after a host stall."""
        await self.wait_for(lambda: self.app.control.engaged, timeout_s,
                            f"engaged (hold_reason {self.app.control.hold_reason}, last disengage "
                            f"{self.app.control.last_disengage}, host stalls {self.app.stalls.count})")

    async def play_engaged(self, path, seconds: float) -> None:
        """Play ``path``; where a host stall disengaged the operator near the end, hold its last
        point until they are engaged again (at most three more half-seconds)."""
        await self.haptic.play(path, seconds)
        for _ in range(3):
            if self.app.control.engaged or self.app.control.last_disengage != "host_stall":
                return
            await self.haptic.play(lambda u: path(1.0), 0.5)

    def q(self) -> tuple:
        return self.mock_robot.history()[-1].q_rad

    def max_speed_since(self, t0_s: float) -> float:
        return max((max(abs(v) for v in s.qd_rad_s) for s in self.mock_robot.history() if s.t_s >= t0_s), default=0.0)

    def controller_time(self) -> float:
        return self.mock_robot.history()[-1].t_s

    async def release(self, position_m=(0.0, 0.0, 0.0)) -> None:
        """The engage button seen released: the next press engages (needed from start-up on).

        Released for 40 ms, as a hand would: the control loop looks at the newest packet once
        per controller cycle (8 ms on a CB3), so a release shorter than a cycle may go unseen."""
        accepted = self.app.tracker.accepted
        for _ in range(20):
            self.haptic.send(position_m, buttons=0)
            await asyncio.sleep(0.002)
        await self.wait_for(lambda: self.app.tracker.accepted > accepted, 1.0, "a released packet")
        cycles = self.mock_robot.history()[-1].t_s
        await self.wait_for(lambda: self.mock_robot.history()[-1].t_s > cycles + 0.02, 2.0, "controller cycles")

    async def engage_and_move(self, delta=(-0.02, 0.0, -0.01), seconds: float = 0.6) -> None:
        await self.release()
        await self.haptic.play(lambda u: tuple(d * u for d in delta), seconds)


def _split(address: str):
    host, port = address.rsplit(":", 1)
    return host, int(port)


@contextlib.asynccontextmanager
async def running_harness(tmp_path, **env):
    """The daemon in-process with the mocks; `env`: extra GRASPLOOK_* settings."""
    # The mocks in the test's own loop: the tests reach into the mock robot to make faults.
    settings = load_settings(None, environ={**EPHEMERAL, "GRASPLOOK_RECORDING__DIRECTORY": str(tmp_path),
                                            "GRASPLOOK_MOCK__DEVICES_PROCESS": "false", **env})
    # As `serve` does once it serves (realtime.settle_heap): what is alive now (pytest's heap, what
    # earlier modules left) frozen out of the collector, so that a collection during the test walks
    # only what the test made. Unfrozen, a full one held this loop long enough beside the other
    # worker (make test) that the gripper missed its 1 s reply.
    realtime.settle_heap()
    # And this loop's thread (the control loop, the mocks and the test's sender) under the
    # daemon's SCHED_FIFO priority, as `serve` runs its control thread (realtime.serving; reset
    # on fork: no thread or process started here inherits it; refused without rtprio, logged):
    # at normal priority, beside the other worker of `make test` and its browser, it went
    # unscheduled for 40-50 ms and missed RTDE packages for 0.5 s.
    scheduling = realtime.raise_priority(settings.daemon.realtime_priority)
    app = Application(settings, mock=True)
    try:
        endpoints = await app.start()
        h = Harness(app, endpoints)
        try:
            await h.wait_ready()
            yield h
        finally:
            h.haptic.close()
            await app.shutdown()
    finally:
        realtime.restore(scheduling)
        gc.unfreeze()


@pytest.fixture
async def harness(tmp_path):
    async with running_harness(tmp_path) as h:
        yield h


async def twin_state(url: str, predicate, timeout_s: float = 3.0) -> dict:
    """The first state message satisfying predicate."""
    deadline = time.monotonic() + timeout_s
    async with connect(url) as ws:
        while time.monotonic() < deadline:
            message = json.loads(await asyncio.wait_for(ws.recv(), timeout_s))
            if message["type"] == "state" and predicate(message):
                return message
    raise AssertionError("no matching twin state")
