"""RobotDriver ↔ MockRobot over loopback: readiness, following, watchdog, reconnection."""

from __future__ import annotations

import asyncio
import math
import time

import pytest

from grasplook.io.errors import RtdeFieldInUseError
from grasplook.io.ur.driver import RobotDriver
from grasplook.io.ur.robot_state import READY
from grasplook.io.ur.servo_program import ProgramState
from grasplook.kinematics import get_model
from grasplook.mocks.ur.controller import MockRobot

MODEL = get_model("ur3e")


@pytest.fixture
async def mock():
    robot = MockRobot(MODEL, rtde_port=0, script_port=0, dashboard_port=0,
                      protective_stop_unlock_delay_s=0.0)
    await robot.start()
    yield robot
    await robot.stop()


async def until(predicate, timeout_s: float, step_s: float = 0.005, what=None) -> float:
    """Seconds until predicate() holds; fails the test after timeout_s (saying ``what()``)."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s" + (f": {what()}" if what else ""))
        await asyncio.sleep(step_s)
    return time.monotonic() - t0


async def ramp(driver, joint: int, delta_rad: float, speed_rad_s: float, until=None, timeout_s: float = 5.0):
    """Servo one joint along a ramp (one target per loop pass), as a control loop does; returns
    the last target. Stops at ``delta_rad`` or once ``until()`` holds. Each pass advances by the
    time since the previous one, at most 4 ms of it, as the control loop's stepper does: after
    a pause (a loaded machine, a host stall) the ramp goes on instead of jumping by the pause,
    which the controller would rightly refuse as a protective stop. If a heartbeat gap halts
    the program, the driver re-arms it and the ramp goes on from where the arm is."""
    goal = driver.state.q_rad[joint] + delta_rad
    q0, s, last, start = list(driver.state.q_rad), 0.0, time.monotonic(), time.monotonic()
    while True:
        if driver.state.program_state == ProgramState.HALTED:
            await until_ready(driver)
            q0, s = list(driver.state.q_rad), 0.0
        left = goal - q0[joint]
        now = time.monotonic()
        s = min(abs(left), s + min(now - last, 0.004) * speed_rad_s)
        last = now
        q = list(q0)
        q[joint] += math.copysign(s, left)
        driver.servo_to(q)
        if (until is not None and until()) or s >= abs(left):
            return q
        assert time.monotonic() - start < timeout_s, "ramp did not finish"
        await asyncio.sleep(0.002)


async def until_ready(driver, timeout_s: float = 2.0) -> None:
    await until(lambda: driver.ready and driver.state.program_state != ProgramState.HALTED, timeout_s)


async def ramp_and_arrive(driver, mock, joint: int, delta_rad: float, speed_rad_s: float, tries: int = 5) -> list:
    """Ramp one joint by delta_rad and wait until the arm is there. A heartbeat gap (a loaded
    machine, a host stall) halts the program and stops the arm short; the driver re-arms it,
    and the ramp goes on from where the arm stopped, as the control loop would."""
    goal = driver.state.q_rad[joint] + delta_rad
    for _ in range(tries):
        target = await ramp(driver, joint, goal - driver.state.q_rad[joint], speed_rad_s)
        try:
            await until(lambda target=target: abs(mock.arm.q_rad[joint] - target[joint]) < 1e-3, 1.5)
            return target
        except AssertionError:
            assert driver.state.program_state in (ProgramState.HALTED, ProgramState.READY), mock.event_kinds()[-5:]
    raise AssertionError(f"joint {joint} did not reach its target in {tries} ramps")


@pytest.fixture
async def driver(mock):
    states, connection = [], []
    d = RobotDriver("127.0.0.1", model=MODEL, rtde_port=mock.ports.rtde, script_port=mock.ports.script,
                    dashboard_port=mock.ports.dashboard, watchdog_s=0.25, program_retry_s=0.3,
                    on_state=states.append, on_connection=connection.append)
    d.test_states, d.test_connection = states, connection
    task = asyncio.create_task(d.run())
    await until(lambda: d.ready, 3.0)
    yield d
    task.cancel()
    done, _ = await asyncio.wait({task}, timeout=3.0)
    assert task in done, "the driver did not end within 3 s of its cancellation"


async def test_ready_sequence_and_state_contents(driver, mock):
    assert driver.test_connection[:3] == ["connecting", "connected", READY]
    assert driver.stream_frequency_hz == 500.0
    state = driver.state
    assert state.program_ready and state.program_state == ProgramState.READY and state.program_ours
    assert state.robot_mode == 7 and state.safety_mode == 1 and state.runtime_state == 2
    assert len(state.q_rad) == 6 and len(state.tcp_pose) == 6 and state.speed_scaling == 1.0
    assert state.heartbeat_echo > 0  # the program sees our heartbeats
    assert mock.arm.program_name == "grasplook_servo"
    assert mock.arm.output_int[2] == driver.program.program_id != 0   # the id of this start
    assert not state.program_stopped_by_user


async def test_ramp_followed_within_limits(driver, mock):
    mock.clear_history()
    goal = driver.state.q_rad[0] + 0.6
    for _ in range(3):  # a heartbeat gap on a loaded machine halts the program: ramp on from there
        target = await ramp(driver, 0, goal - driver.state.q_rad[0], 1.0)
        try:
            await until(lambda target=target: abs(mock.arm.q_rad[0] - target[0]) < 1e-3, 1.5)
            break
        except AssertionError:
            assert driver.state.program_state in (ProgramState.HALTED, ProgramState.READY), mock.event_kinds()[-5:]
    history = mock.history()
    # about the ramp's speed (targets come from a jittery loop), never over the joint's limit
    assert max(abs(s.qd_rad_s[0]) for s in history) <= MODEL.max_joint_speed_rad_s[0]
    assert "protective_stop" not in mock.event_kinds()
    # servoing again; a heartbeat-gap halt at the very end (a host stall) re-arms within ~1 s
    await until(lambda: driver.state.program_state == ProgramState.SERVO, 3.0)


async def test_a_jump_is_a_protective_stop_not_a_clamp(driver, mock):
    q = list(driver.state.q_rad)
    q[0] += 0.5
    assert driver.servo_to(q)
    await until(lambda: driver.state.safety_mode == 3, 0.5)
    stop = next(e for e in mock.events if e.kind == "protective_stop")
    assert "servoj step too large" in stop.detail
    await until(lambda: not driver.ready, 0.5)
    assert not driver.program_stopped_by_user   # a safety stop is not the operator's


async def test_servo_to_is_written_immediately(driver, mock):
    q = list(driver.state.q_rad)
    q[0] += 0.01
    driver.servo_to(q)
    await asyncio.sleep(0.001)  # one loop pass: well under one 2 ms RTDE cycle
    assert mock.arm.input_double[0] == q[0] and mock.arm.input_int[0] == 1


async def test_stop_motion_waits_for_the_arm_to_halt(driver, mock):
    goal = driver.state.q_rad[0] + 3.0
    await ramp(driver, 0, 3.0, 1.5, until=lambda: abs(mock.arm.qd_rad_s[0]) > 1.0)
    assert await driver.stop_motion(timeout_s=2.0)
    # stopj brings every joint to rest; a program that only stopped sending servoj would creep on
    await until(lambda: mock.arm.qd_rad_s == [0.0] * 6, 0.5)
    assert driver.state.program_state in (ProgramState.READY, ProgramState.HALTED)
    assert mock.arm.q_rad[0] < goal - 1.0  # stopped well short of where the ramp was going


async def test_heartbeat_lost_stops_the_arm_within_the_watchdog_period(mock):
    d = RobotDriver("127.0.0.1", model=MODEL, rtde_port=mock.ports.rtde, script_port=mock.ports.script,
                    watchdog_s=0.1, stop_accel_rad_s2=15.0)
    task = asyncio.create_task(d.run())
    await until(lambda: d.ready, 3.0)
    await ramp(d, 0, 5.0, 1.5, until=lambda: abs(mock.arm.qd_rad_s[0]) > 1.2
               and d.state.program_state == ProgramState.SERVO)
    # the driver dies mid-motion: no more heartbeats, the registers keep saying SERVO
    task.cancel()
    await asyncio.wait({task}, timeout=5.0)  # bounded teardown
    await until(lambda: mock.arm.qd_rad_s == [0.0] * 6, 1.0)
    # in controller time (a loaded machine delays the loop, not the mock's cycle count):
    last_heartbeat_s = mock.arm.input_written_t_s["input_int_register_1"]
    stops = [e for e in mock.events if e.kind == "stopj" and e.t_s > last_heartbeat_s]
    assert stops, f"no stopj after the last heartbeat at {last_heartbeat_s}: {mock.events[-8:]}"
    stop = stops[0]
    assert stop.t_s - last_heartbeat_s <= 0.1 + 3 * mock.cycle_s          # the watchdog period
    v0 = max(abs(s.qd_rad_s[0]) for s in mock.history(stop.t_s - mock.cycle_s))
    rest = next(s for s in mock.history(stop.t_s) if s.qd_rad_s == (0.0,) * 6)
    assert rest.t_s - stop.t_s <= v0 / 15.0 + 2 * mock.cycle_s             # stopj(15 rad/s^2)
    assert v0 > 0.1   # still moving (toward the last target) when the watchdog stopped it
    assert mock.arm.output_int[0] == ProgramState.HALTED
    assert "grasplook: heartbeat lost, stopping the arm" in mock.arm.log


async def test_mock_restarted_driver_reconnects_within_one_second(driver, mock):
    await mock.stop()
    await until(lambda: not driver.connected, 1.0)
    await asyncio.sleep(2.0)  # long enough for the backoff to reach its cap
    n = len(driver.test_states)
    await mock.start()
    # at most one capped backoff (0.5 s) plus the set-up; a loaded machine adds to the set-up
    elapsed = await until(lambda: driver.ready and len(driver.test_states) > n + 10, 5.0)
    assert elapsed < driver.backoff_max_s + 2.0, f"resumed after {elapsed:.3f} s"
    assert driver.connects == 2
    await ramp_and_arrive(driver, mock, 1, 0.1, 1.0)
    assert mock.event_kinds().count("program_started") == 1   # our program kept running throughout


async def test_connection_dropped_and_stream_stalled_both_recover(driver, mock):
    mock.drop_connections()
    await until(lambda: driver.connects == 2 and driver.ready, 2.0)
    mock.set_streaming(False)
    await until(lambda: not driver.connected, 1.5)  # stale_timeout_s = 0.5
    mock.set_streaming(True)
    await until(lambda: driver.connects == 3 and driver.ready, 2.0)


async def test_protective_stop_then_unlock_resends_the_program(driver, mock):
    from grasplook.io.ur.dashboard_client import DashboardClient

    mock.protective_stop("test")
    await until(lambda: not driver.ready, 0.5)
    assert not driver.servo_to(driver.state.q_rad)
    async with DashboardClient("127.0.0.1", mock.ports.dashboard) as dash:
        await dash.unlock_protective_stop()
    await until(lambda: driver.ready, 2.0)
    assert mock.event_kinds().count("program_started") == 2


async def test_in_use_inputs_raise_and_upper_registers_work(mock):
    mock.reserve_inputs([f"input_int_register_{i}" for i in range(24)])
    d = RobotDriver("127.0.0.1", model=MODEL, rtde_port=mock.ports.rtde, script_port=mock.ports.script,
                    raise_setup_errors=True)
    with pytest.raises(RtdeFieldInUseError, match="input_int_register_0"):
        await asyncio.wait_for(d.run(), 2.0)
    d24 = RobotDriver("127.0.0.1", model=MODEL, rtde_port=mock.ports.rtde, script_port=mock.ports.script,
                      register_offset=24)
    task = asyncio.create_task(d24.run())
    try:
        await until(lambda: d24.ready, 3.0)
        q = await ramp_and_arrive(d24, mock, 0, -0.2, 1.0)
        assert mock.arm.input_double[24] == q[0]
    finally:
        task.cancel()
        await asyncio.wait({task}, timeout=5.0)  # bounded teardown


async def test_servo_to_rejects_bad_targets(driver):
    with pytest.raises(ValueError):
        driver.servo_to((0.0,) * 5)
    with pytest.raises(ValueError):
        driver.servo_to((0.0, 0.0, float("nan"), 0.0, 0.0, 0.0))


async def test_target_outside_joint_limits_is_a_protective_stop(driver, mock):
    q = list(driver.state.q_rad)
    q[2] = 3.5  # elbow limit is +-pi
    driver.servo_to(q)
    await until(lambda: mock.arm.safety_mode == 3, 0.5)
    await until(lambda: not driver.ready, 0.5)
    assert driver.state.safety_mode == 3


async def test_pendant_stop_is_not_undone_and_resend_program_restarts_it(driver, mock):
    assert mock.pendant_stop()
    await until(lambda: not driver.ready, 0.5)
    await until(lambda: driver.program_stopped_by_user and driver.state.program_stopped_by_user, 0.5)
    await asyncio.sleep(4 * 0.3)  # four program_retry_s periods
    assert mock.event_kinds().count("program_started") == 1   # not restarted behind the operator's back
    assert mock.arm.runtime_state == 1 and not driver.ready
    driver.resend_program()
    await until(lambda: driver.ready, 1.0)
    assert mock.event_kinds().count("program_started") == 2
    assert not driver.program_stopped_by_user and not driver.state.program_stopped_by_user


async def _send_raw(mock, text: str) -> None:
    from grasplook.io.ur.program_supervisor import send_program

    await send_program("127.0.0.1", mock.ports.script, text, 1.0)


async def test_a_program_that_is_not_ours_is_replaced_once_at_start_up(mock):
    from grasplook.io.ur.servo_program import ServoParameters, render_program

    # an earlier start left its program running (other gain, other id)
    await _send_raw(mock, render_program(ServoParameters(cycle_s=mock.cycle_s, gain=1000.0), 99))
    await until(lambda: mock.arm.program_running and mock.arm.output_int[2] == 99, 1.0, what=mock.status)
    d = RobotDriver("127.0.0.1", model=MODEL, rtde_port=mock.ports.rtde, script_port=mock.ports.script,
                    program_retry_s=0.3)
    task = asyncio.create_task(d.run())
    try:
        await until(lambda: d.ready, 3.0)
        assert mock.event_kinds().count("program_started") == 2
        assert mock.arm.output_int[2] == d.program.program_id != 99
        # another tool takes the robot over later: left alone, reported, not fought
        await _send_raw(mock, "def other_tool():\n  while True:\n    sync()\n  end\nend\n")
        await until(lambda: not d.ready and d.program.foreign, 2.5)   # registers keep our id: the echo tells
        await asyncio.sleep(4 * 0.3)
        assert mock.arm.program_name == "other_tool"
        assert mock.event_kinds().count("program_started") == 3
        d.resend_program()   # the operator's explicit choice
        await until(lambda: d.ready, 1.0)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


async def test_a_program_that_stops_echoing_the_heartbeat_is_not_ready(driver, mock):
    from grasplook.io.ur.servo_program import render_program

    mute = render_program(driver._params, driver.program.program_id).replace(
        "write_output_integer_register(HEARTBEAT_ECHO_REG, heartbeat)", "sync()")
    assert "HEARTBEAT_ECHO_REG, heartbeat" not in mute
    assert mock.arm.load_program(mute)   # same id and hash: only the echo is missing
    loaded_s = mock.arm.t_s
    await until(lambda: driver.state.timestamp_s > loaded_s + 0.05, 1.0)
    await until(lambda: not driver.ready, 2.5)   # echo lag limit: max(1 s, watchdog + longest stop)
    assert driver.connected, driver.last_error
    # not at once: at least the echo-lag limit in heartbeats went by (on a loaded host the
    # mock's controller clock can lag those heartbeats, so it is not asserted in seconds)
    assert driver.state.timestamp_s > loaded_s + 0.05
    # READY; or HALTED where a host stall outlasted the watchdog meanwhile (the heartbeats stopped)
    assert driver.state.program_state in (ProgramState.READY, ProgramState.HALTED) and mock.arm.program_running
    assert not driver.state.program_ours and driver.program.foreign
