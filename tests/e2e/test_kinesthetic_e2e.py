"""Force feedback across 100 ms of round trip, end to end: `serve --mock` as a subprocess, the
simulated Omega.7 and a relaxed hand (integrations/sim_device.py) in the real bridge, a
loopback UDP relay between them that delays each direction 50 ms ± 20 % and loses 1 %.

The hand pushes into the cell's floor wall (300 N/m, its reply-only rendering: the test
turns the bridge's own walls off) at 5 cm/s and holds. With the passivity controller the
handle comes to rest on the wall and the observer's energy stays at or below zero; with it
off the same push goes into a growing oscillation — so this test fails if the controller
stops working *and* if the instability it guards against is no longer there to see.
"""

from __future__ import annotations

import threading
import time

import pytest

from grasplook.config import Settings
from grasplook.integrations.haptic_bridge import Cycle, HapticBridge, PacketSender
from grasplook.integrations.sim_device import HandParams, Motion, SimulatedHandle, SimulatedOmega7
from grasplook.kinematics import get_model
from grasplook.kinematics.tcp import ToolCenterPoint
from tests.e2e.daemon import start_daemon
from tests.e2e.test_force_feedback_e2e import wait_ready
from tests.net.impairment import from_rtt
from tests.net.udp_relay import UdpRelay

pytestmark = pytest.mark.slow

SETTINGS = Settings()
TOOL_Z_M = ToolCenterPoint(get_model(SETTINGS.robot.model), SETTINGS.robot.tcp2flange_m).position_m(
    SETTINGS.mock.robot_start_q_rad)[2]
FLOOR_Z_M = TOOL_Z_M - 0.05          # 5 cm under the tool: 1.7 cm of handle at scale 3
RATE_HZ = 500.0
ENERGY_BOUND_J = 1e-3


@pytest.fixture
def daemon(tmp_path):
    # a loaded machine can pause the bridge's thread; the test is about one engagement's forces
    d = start_daemon(tmp_path, extra_env={"GRASPLOOK_HAPTIC__STALE_S": "0.5", "GRASPLOOK_ROBOT__WATCHDOG_S": "0.5",
                                          "GRASPLOOK_WORKSPACE__FLOOR_Z_M": f"{FLOOR_Z_M:.4f}",
                                          "GRASPLOOK_PERCEPTION__ENABLED": "false"})
    yield d
    if d.process.poll() is None:
        d.process.kill()
        d.process.wait()


def push_into_the_floor(address, passivity: str, seconds: float) -> tuple[HapticBridge, list[Cycle]]:
    handle = SimulatedHandle(hand=HandParams.relaxed(), motion=Motion("floor"))
    cycles: list[Cycle] = []
    bridge = HapticBridge(SimulatedOmega7(handle, time.monotonic, rate_hz=RATE_HZ), PacketSender(*address),
                          rate_hz=RATE_HZ, passivity=passivity, local_walls=False, on_cycle=cycles.append)
    stop = threading.Event()
    timer = threading.Timer(seconds, stop.set)
    timer.start()
    try:
        bridge.run(stop)
    finally:
        timer.cancel()
    return bridge, cycles


def z_peak_to_peak_m(cycles: list[Cycle], after_s: float) -> float:
    t0 = cycles[0].t_s + after_s
    z = [c.reading.position_m[2] for c in cycles if c.t_s >= t0]
    return max(z) - min(z)


async def test_the_controller_holds_a_delayed_wall_still_and_without_it_the_wall_oscillates(daemon):
    await wait_ready(daemon.twin_url)
    with UdpRelay(daemon.udp, from_rtt("e2e-100ms", 0.100, jitter=0.2, loss=0.01), seed=7) as relay:
        bridge, cycles = push_into_the_floor(relay.address, "controller", 3.0)
        delays = relay.upstream.snapshot().delays_s
        assert 0.035 < sum(delays) / len(delays) < 0.065          # the link did delay: 50 ms a way
        assert bridge.sender.received > 0.8 * len(cycles)         # replies came back through it
        energy = [c.energy_j[2] for c in cycles]
        felt = [c.force_n[2] for c in cycles]
        assert max(felt) > 1.0                                    # the floor was felt
        assert max(energy) <= ENERGY_BOUND_J
        assert z_peak_to_peak_m(cycles, after_s=1.8) < 1e-3       # pressed (0.5 s) and held: still
        assert max(abs(f) for c in cycles for f in c.force_n) <= 12.0

        # the arm now rests on the floor: the next press starts on it, and without the controller
        bridge, cycles = push_into_the_floor(relay.address, "off", 3.0)
        assert max(c.force_n[2] for c in cycles) > 1.0
        assert z_peak_to_peak_m(cycles, after_s=1.8) > 0.01       # centimetres, still going
    assert daemon.process.poll() is None   # and the cell stayed up through both
