"""The `cell` fixture: tests/doctor/mock_cell.py's mock cell, started and stopped around a test."""

from __future__ import annotations

import asyncio
import contextlib
import socket

import pytest

from grasplook.config import settings_from_dict
from grasplook.kinematics import get_model
from tests.doctor.mock_cell import GRIPPER_KG, TCP2FLANGE_M, Cell, cell_config, free_port, healthy_host


@pytest.fixture
async def cell(tmp_path):
    from grasplook.daemon.mock_devices import start_mock_devices
    from grasplook.mocks.haptic.motions import circle
    from grasplook.mocks.haptic.player import play

    config = cell_config(tmp_path, udp_port=free_port(socket.SOCK_DGRAM))
    base = settings_from_dict(config)
    mocks, ports, served = await start_mock_devices(base, get_model(base.robot.model))
    robot, gripper = mocks
    config["robot"].update(rtde_port=ports["rtde"], script_port=ports["script"], dashboard_port=ports["dashboard"])
    config["gripper"]["port"] = ports["gripper"]
    robot.set_tcp((*TCP2FLANGE_M, 0.0, 0.0, 0.0), payload_kg=GRIPPER_KG)  # entered on the pendant
    gripper.activate_now()
    sender = asyncio.create_task(play(circle(), "127.0.0.1", config["haptic"]["udp_port"], rate_hz=200.0,
                                      loops=None))
    (tmp_path / "host").mkdir()
    try:
        yield Cell(settings_from_dict(config), config, robot, gripper, healthy_host(tmp_path / "host"), sender)
    finally:
        sender.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await sender
        for mock in reversed(mocks):
            await mock.stop()
