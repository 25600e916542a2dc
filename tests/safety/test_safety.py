"""Each safety behaviour of docs/safety.md, asserted on the mock robot's own record and the twin."""

import asyncio
import json

import pytest
from websockets.asyncio.client import connect

from grasplook.io.ur.servo_program import ProgramState
from tests.safety.conftest import twin_state

pytestmark = pytest.mark.slow


def moved(a, b) -> float:
    return max(abs(x - y) for x, y in zip(a, b))


async def test_unengaged_input_never_moves_the_robot(harness):
    q0 = harness.q()
    await harness.haptic.play(lambda u: (-0.04 * u, 0.02 * u, -0.02 * u), 0.8, buttons=0)
    await asyncio.sleep(0.1)
    assert moved(harness.q(), q0) < 1e-9
    assert harness.app.control.counters["commands"] == 0


async def test_dead_man_release_stops_following(harness):
    q0 = harness.q()
    stalls = harness.app.stalls.count
    await harness.engage_and_move()
    assert moved(harness.q(), q0) > 0.01  # it followed
    await harness.haptic.play(lambda u: (-0.02 - 0.02 * u, 0.0, -0.01), 0.3, buttons=0)  # released, handle moves on
    await asyncio.sleep(0.3)
    q_released = harness.q()
    t = harness.controller_time()
    await harness.haptic.play(lambda u: (-0.04, 0.02 * u, -0.01), 0.3, buttons=0)
    assert moved(harness.q(), q_released) < 1e-6
    assert harness.max_speed_since(t) < 1e-3
    state = await twin_state(harness.endpoints.twin_url, lambda m: True)
    assert state["teleop"]["engaged"] is False
    # released — unless a host stall meanwhile tripped the program's watchdog (re-arming: the
    # program is not ready) or froze the input (a stall names that disengage)
    assert state["teleop"]["hold_reason"] in ("released", "not_engaged") or (
        state["teleop"]["hold_reason"] in ("program_not_ready", "host_stall") and harness.app.stalls.count > stalls)


async def test_stale_input_holds_disengages_and_needs_reengage(harness):
    await harness.release()
    # counted before the play: a stall the monitor counts during its last packets can still be
    # the one that names the stale verdict after them (its span overlaps the silence)
    stalls = harness.app.stalls.count
    await harness.play_engaged(lambda u: (-0.02 * u, 0.0, -0.01 * u), 0.6)
    assert harness.app.control.engaged, harness.app.control.last_disengage
    await asyncio.sleep(0.25)  # > stale_s without packets
    assert not harness.app.control.engaged
    # the sender stopped: its input went stale — unless a host stall froze us both meanwhile
    assert harness.app.control.hold_reason == "haptic_stale" or (
        harness.app.control.hold_reason == "host_stall" and harness.app.stalls.count > stalls)
    # held: the arm comes to rest (a stall in the sleep above leaves it still decelerating)
    await harness.wait_for(lambda: max(abs(v) for v in harness.mock_robot.history()[-1].qd_rad_s) < 1e-9, 1.0,
                           "the arm at rest")
    q_held = harness.q()
    # the button still held: no motion. This test stopped the input itself, so the operator does
    # not carry on even where a stall named the disengage host_stall (they would press again)
    harness.haptic.hand.may_carry_on = False
    await harness.haptic.play(lambda u: (-0.03 * u, 0.0, 0.0), 0.3)
    await asyncio.sleep(0.1)
    assert moved(harness.q(), q_held) < 1e-6
    harness.haptic.hand.may_carry_on = True
    await harness.release()  # release, press again: follows (through a host stall meanwhile)
    await harness.play_engaged(lambda u: (-0.02 * u, 0.0, 0.0), 0.4)
    assert harness.app.control.engaged
    assert moved(harness.q(), q_held) > 0.005


async def test_twin_stop_halts_within_a_cycle_regardless_of_engage(harness):
    await harness.release()
    move = asyncio.create_task(harness.haptic.play(lambda u: (-0.05 * u, 0.0, -0.02 * u), 2.0))
    await asyncio.sleep(0.5)
    await harness.engaged_again()
    harness.haptic.hand.may_carry_on = False  # the disengage below is this test's own: no carrying on after it
    async with connect(harness.endpoints.twin_url) as ws:
        await ws.recv()
        await ws.send(json.dumps({"type": "command", "command": "stop", "id": 1}))
        while True:
            reply = json.loads(await asyncio.wait_for(ws.recv(), 2))
            if reply["type"] == "ack":
                break
    t_stop = harness.controller_time()
    assert not harness.app.control.engaged and harness.app.control.hold_reason == "stop_command"
    await move
    history = [s for s in harness.mock_robot.history() if s.t_s > t_stop]
    # the servo target stops changing within one cycle of the ack, and the arm comes to rest
    targets = {s.target_q_rad for s in history[1:]}
    assert len(targets) <= 2
    assert max(abs(v) for v in history[-1].qd_rad_s) < 1e-3
    # also when not engaged
    async with connect(harness.endpoints.twin_url) as ws:
        await ws.recv()
        await ws.send(json.dumps({"type": "command", "command": "stop"}))
        assert json.loads(await asyncio.wait_for(ws.recv(), 2))["type"] in ("ack", "state")


async def test_link_stall_watchdog_halts_the_arm(harness):
    await harness.release()
    move = asyncio.create_task(harness.haptic.play(lambda u: (-0.05 * u, 0.0, 0.0), 2.0))
    await asyncio.sleep(0.5)
    await harness.engaged_again()
    harness.haptic.hand.may_carry_on = False  # the disengage below is this test's own: no carrying on after it
    # the watchdog reports only from servoing: just after a re-engage (a host stall on the way
    # here halted the program) the program may not have taken the servo mode yet
    await harness.wait_for(lambda: harness.app.robot.state.program_state == ProgramState.SERVO, 1.0,
                           "the program servoing")
    # a host stall may already have tripped the watchdog on the way here: wait for a new report
    lost = "grasplook: heartbeat lost, stopping the arm"
    reports = harness.mock_robot.arm.log.count(lost)
    harness.mock_robot.set_streaming(False)  # no state packages → no heartbeats from the driver
    # the program's own watchdog: it reports, then stopj brings every joint to rest (a program
    # that only stopped calling servoj would creep on toward its last target)
    await harness.wait_for(lambda: harness.mock_robot.arm.log.count(lost) > reports, 2.0, "watchdog stop")
    await harness.wait_for(lambda: harness.mock_robot.history()[-1].qd_rad_s == (0.0,) * 6, 1.0, "standstill")
    harness.mock_robot.set_streaming(True)
    await move
    await harness.wait_ready(5.0)
    q_after = harness.q()
    await asyncio.sleep(0.2)
    assert moved(harness.q(), q_after) < 1e-6  # no motion resumes by itself
    assert not harness.app.control.engaged


async def test_link_drop_reconnects_and_waits_for_reengage(harness):
    connects = harness.app.robot.connects
    await harness.release()
    move = asyncio.create_task(harness.haptic.play(lambda u: (-0.05 * u, 0.0, 0.0), 2.0))
    await asyncio.sleep(0.5)
    await harness.engaged_again()
    harness.haptic.hand.may_carry_on = False  # the disengage below is this test's own: no carrying on after it
    harness.mock_robot.drop_connections()
    await harness.wait_for(lambda: not harness.app.control.engaged, 1.0, "disengage")
    assert harness.app.control.hold_reason == "robot_disconnected"
    await harness.wait_for(lambda: harness.app.robot.connects > connects and harness.app.robot.ready, 5.0,
                           "reconnect")
    await move  # the operator kept the button held the whole time
    q_after = harness.q()
    await asyncio.sleep(0.2)
    assert moved(harness.q(), q_after) < 1e-6
    assert not harness.app.control.engaged


async def test_protective_stop_disengages_and_is_reported(harness):
    await harness.release()
    move = asyncio.create_task(harness.haptic.play(lambda u: (-0.05 * u, 0.0, 0.0), 1.5))
    await asyncio.sleep(0.4)
    harness.haptic.hand.may_carry_on = False  # the disengage below is this test's own: no carrying on after it
    harness.mock_robot.protective_stop("test")
    state = await twin_state(harness.endpoints.twin_url, lambda m: m["robot"]["safety"] == "PROTECTIVE_STOP")
    assert state["teleop"]["engaged"] is False
    await move
    assert harness.app.control.hold_reason in ("robot_safety_stop", "program_not_ready", "robot_disconnected")


async def test_unreachable_target_holds_without_a_jump(harness):
    harness.app.mapper.workspace = type(harness.app.mapper.workspace)((0.0, 0.0, 0.0), 5.0, -5.0, 0.0)
    harness.app.stepper.workspace = harness.app.mapper.workspace
    harness.app.stepper.max_tool_speed_m_s = 50.0
    t0 = harness.controller_time()
    counters = harness.app.control.counters
    for _ in range(5):  # a host stall can disengage a stroke before it leaves the reach: another one
        await harness.engage_and_move(delta=(-0.3, 0.0, 0.0), seconds=1.0)  # ×3 = 0.9 m: beyond reach
        if counters["ik_unreachable"] + counters["ik_velocity"] > 0:
            break
    assert counters["ik_unreachable"] + counters["ik_velocity"] > 0
    limits = harness.app.model.max_joint_speed_rad_s
    for sample in harness.mock_robot.history():
        if sample.t_s >= t0:
            assert all(abs(v) <= lim + 1e-6 for v, lim in zip(sample.qd_rad_s, limits))
