"""The daemon without mocks: unreachable devices are reported once, not once per retry."""

import asyncio
import logging
import os
import socket

from grasplook.config import load_settings
from grasplook.daemon.app import Application
from tests.e2e.daemon import EPHEMERAL


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def test_unreachable_robot_and_gripper_logged_once_per_state_change(caplog, tmp_path):
    port = closed_port()
    env = {**EPHEMERAL, "GRASPLOOK_ROBOT__RTDE_PORT": str(port), "GRASPLOOK_GRIPPER__PORT": str(port),
           "GRASPLOOK_RECORDING__DIRECTORY": str(tmp_path)}
    app = Application(load_settings(None, environ=env), mock=False)
    caplog.set_level(logging.INFO, logger="grasplook")
    await app.start()
    try:
        await asyncio.sleep(2.0)  # several reconnect attempts
        assert app.robot.connects == 0
        health = app.health()
        assert health["status"] == "degraded" and health["robot"]["connected"] is False
    finally:
        await app.shutdown()
    warnings = [r for r in caplog.records if r.levelno >= logging.WARNING and "cannot connect" in r.getMessage()]
    by_device = {r.name for r in warnings}
    assert len(warnings) == len(by_device) <= 2, [r.getMessage() for r in warnings]
    state = app.views.state()
    assert state["robot"]["connected"] is False and state["robot"]["gripper_connected"] is False


async def test_the_child_class_is_the_daemons_while_it_runs_and_put_back_after(tmp_path, monkeypatch):
    from grasplook.realtime import CHILD_CLASS_ENV

    monkeypatch.setenv(CHILD_CLASS_ENV, "normal")  # the process's own (here: the suite's)
    env = {**EPHEMERAL, "GRASPLOOK_RECORDING__DIRECTORY": str(tmp_path), "GRASPLOOK_DAEMON__CHILD_CLASS": "idle",
           "GRASPLOOK_ROBOT__RTDE_PORT": str(closed_port()), "GRASPLOOK_GRIPPER__ENABLED": "false"}
    app = Application(load_settings(None, environ=env), mock=False)
    assert app.settings.daemon.child_class == "idle"
    await app.start()
    try:
        assert os.environ[CHILD_CLASS_ENV] == "idle"  # what its perception children start in
    finally:
        await app.shutdown()
        await app.shutdown()  # idempotent
    assert os.environ[CHILD_CLASS_ENV] == "normal"
