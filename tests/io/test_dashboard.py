"""Dashboard protocol on literal lines, and the client's start-up sequence against the mock."""

from __future__ import annotations

import asyncio
import time

import pytest

from grasplook.io.errors import DashboardError, ProtocolError
from grasplook.io.ur import dashboard_protocol as dp
from grasplook.io.ur.dashboard_client import DashboardClient
from grasplook.io.ur.rtde_fields import RobotMode, SafetyMode
from grasplook.mocks.ur.controller import MockRobot


def test_line_buffer_split_and_crlf():
    lines = dp.LineBuffer()
    assert lines.receive_data(b"Connected: Universal Robots Dash") == []
    assert lines.receive_data(b"board Server\r\nRobotmode: RUN") == [dp.GREETING]
    assert lines.receive_data(b"NING\nSafetystatus: NORMAL\n") == ["Robotmode: RUNNING", "Safetystatus: NORMAL"]


def test_reply_parsers():
    assert dp.parse_robot_mode("Robotmode: POWER_OFF") == RobotMode.POWER_OFF
    assert dp.parse_safety_status("Safetystatus: PROTECTIVE_STOP") == SafetyMode.PROTECTIVE_STOP
    assert dp.parse_safety_status("Safetymode: NORMAL") == SafetyMode.NORMAL
    assert dp.parse_program_state("PLAYING grasplook_servo") == ("PLAYING", "grasplook_servo")
    with pytest.raises(ProtocolError):
        dp.parse_robot_mode("could not understand: 'robotmode'")
    with pytest.raises(ProtocolError):
        dp.parse_robot_mode("Robotmode: DANCING")
    assert dp.encode_line("power on") == b"power on\n"
    with pytest.raises(ValueError):
        dp.encode_line("stop\nplay")


@pytest.fixture
async def mock():
    robot = MockRobot("ur3e", rtde_port=None, script_port=None, dashboard_port=0, powered=False,
                      mode_transition_s=0.05, protective_stop_unlock_delay_s=0.2)
    await robot.start()
    yield robot
    await robot.stop()


async def test_startup_sequence_from_power_off(mock):
    async with DashboardClient("127.0.0.1", mock.ports.dashboard) as dash:
        assert await dash.robot_mode() == RobotMode.POWER_OFF
        with pytest.raises(DashboardError, match="brake release"):
            await dash.brake_release()
        await dash.startup(timeout_s=2.0)
        assert await dash.robot_mode() == RobotMode.RUNNING
        assert await dash.safety_status() == SafetyMode.NORMAL
        assert await dash.program_state() == ("STOPPED", "<unnamed>")
        assert await dash.send("is in remote control") == "true"
        assert await dash.send("make coffee") == "could not understand: 'make coffee'"
        with pytest.raises(DashboardError, match="play"):
            await dash.play()  # nothing loaded
    kinds = [e.detail for e in mock.events if e.kind == "mode"]
    assert kinds == ["IDLE", "RUNNING"]


async def test_protective_stop_unlock_refused_then_allowed(mock):
    async with DashboardClient("127.0.0.1", mock.ports.dashboard) as dash:
        await dash.startup(timeout_s=2.0)
        mock.protective_stop("test")
        stopped_at_s = mock.arm.t_s
        assert await dash.safety_status() == SafetyMode.PROTECTIVE_STOP
        with pytest.raises(DashboardError, match="protective stop"):
            await dash.startup(timeout_s=1.0)  # not unlocked unless asked
        with pytest.raises(DashboardError, match="Cannot unlock protective stop until 5s"):
            await dash.unlock_protective_stop()
        await dash.close_safety_popup()
        # The 0.2 s is the controller's time, not the wall's: a host stall that froze the mock's
        # cycle clock (it skips the cycles it missed) delays it, so wait on that clock, bounded.
        deadline = time.monotonic() + 5.0
        while mock.arm.t_s - stopped_at_s < 0.25 and time.monotonic() < deadline:
            await asyncio.sleep(0.02)
        await dash.startup(timeout_s=1.0, unlock_protective_stop=True)
        assert await dash.safety_status() == SafetyMode.NORMAL
