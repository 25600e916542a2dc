"""`serve --mock`'s devices in a process of their own: reachable on their ports, another
process than the daemon, a bind failure reported as the daemon's own, gone after stop()."""

import asyncio
import socket

import pytest

from grasplook.config import load_settings
from grasplook.daemon.mock_devices import MockDevicesProcess, start_mock_devices
from grasplook.errors import ListenError
from grasplook.io.ur.rtde_client import RtdeClient
from grasplook.kinematics import get_model
from tests.e2e.daemon import EPHEMERAL


def settings(**env):
    return load_settings(None, environ={**EPHEMERAL, **env})


async def test_the_mock_robot_and_gripper_serve_from_their_own_process():
    s = settings()
    mocks, ports, pointed = await start_mock_devices(s, get_model(s.robot.model))
    try:
        (devices,) = mocks
        assert isinstance(devices, MockDevicesProcess) and devices.alive
        assert pointed.robot.rtde_port == ports["rtde"] != 0 and pointed.gripper.port == ports["gripper"] != 0
        assert pointed.robot.power_on_at_start
        client = RtdeClient("127.0.0.1", ports["rtde"])  # a standard RTDE client sees a controller
        await client.connect()
        try:
            assert await client.negotiate_protocol()
            version = await client.get_controller_version()
            assert version.major == 3  # the mock UR3 is a CB3 (ur3e: 5)
        finally:
            client.close()
        with socket.create_connection(("127.0.0.1", ports["gripper"]), timeout=5) as gripper:
            gripper.sendall(b"GET ACT\n")
            assert gripper.recv(64).startswith(b"ACT")
    finally:
        for mock in reversed(mocks):
            await mock.stop()
    assert not devices.alive


async def test_a_port_in_use_is_the_daemons_listen_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        s = settings(GRASPLOOK_GRIPPER__PORT=str(taken.getsockname()[1]))
        with pytest.raises(ListenError, match="gripper.port"):
            await asyncio.wait_for(start_mock_devices(s, get_model(s.robot.model)), 60)
