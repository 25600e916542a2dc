"""`serve --mock`: the mock robot and gripper, and the settings pointed at them (their ports;
the arm powered on at start).

By default (`[mock] devices_process = true`) they run in a process of their own, with their
own interpreter, GIL and event loop, as the real controller and gripper are other machines:
the mock controller's 125/500 Hz clock then never waits on the daemon's threads, and a
daemon that stalls shows up on the wire as it would against a real arm (the servo program's
watchdog halts it). `devices_process = false` starts them in the daemon's own event loop
(the in-process test harness, which reaches into the mock robot to make faults).
"""

from __future__ import annotations

import asyncio
import logging

from grasplook.config import Settings
from grasplook.runner import listen

log = logging.getLogger(__name__)

START_TIMEOUT_S = 60.0


async def _start_inline(settings: Settings, model) -> tuple[list, dict]:
    from grasplook.mocks.robotiq.gripper import MockGripper
    from grasplook.mocks.ur.controller import MockRobot

    s = settings
    mocks: list = []
    robot = MockRobot(model, s.robot.host, rtde_port=s.robot.rtde_port, script_port=s.robot.script_port,
                      dashboard_port=s.robot.dashboard_port, control_port=0, q_rad=s.mock.robot_start_q_rad,
                      clock_priority=s.daemon.realtime_priority)
    await listen(robot.start(), "robot.rtde_port, robot.script_port and robot.dashboard_port (--mock)",
                 s.robot.host, None)
    mocks.append(robot)
    p = robot.ports
    ports = {"rtde": p.rtde, "script": p.script, "dashboard": p.dashboard, "robot_control": p.control}
    if s.gripper.enabled:
        width = s.mock.gripper_object_width_mm or None
        gripper = MockGripper(host=s.gripper.host, port=s.gripper.port, object_width_mm=width)
        await listen(gripper.start(), "gripper.port (--mock)", s.gripper.host, s.gripper.port)
        mocks.append(gripper)
        ports["gripper"] = gripper.port
    return mocks, ports


def _serve_devices(conn, settings_json: str) -> None:
    """The child: start the mocks, send their ports, run until the parent says stop (or goes away)."""
    from grasplook import logs
    from grasplook.kinematics import get_model

    settings = Settings.model_validate_json(settings_json)
    logs.configure(settings.logging.level, settings.logging.format)

    async def main() -> None:
        if settings.daemon.realtime_priority:
            from grasplook.realtime import raise_priority

            # A controller is a real-time system: its network side under SCHED_FIFO too, or
            # ordinary programs beside it delay its packages by tens of milliseconds.
            raise_priority(settings.daemon.realtime_priority)
        try:
            mocks, ports = await _start_inline(settings, get_model(settings.robot.model))
        except Exception as exc:  # noqa: BLE001 — handed to the parent, which raises it
            conn.send(("error", exc))
            return
        conn.send(("ready", ports))
        # The daemon's collector discipline here too: the mock controller keeps a minute of
        # joint history, and Python's own full collections of it held the GIL for ~20 ms.
        from grasplook import realtime

        realtime.settle_heap()
        collector = realtime.LoopCollector.from_settings(settings.daemon)
        collecting = asyncio.create_task(collector.run()) if collector is not None else None
        try:
            await asyncio.get_running_loop().run_in_executor(None, _wait_for_stop, conn)
        finally:
            if collecting is not None:
                collecting.cancel()
            for mock in reversed(mocks):
                await mock.stop()

    try:
        import uvloop
    except ImportError:  # Windows: the standard loop
        asyncio.run(main())
    else:
        uvloop.run(main())


def _wait_for_stop(conn) -> None:
    """Until the parent's close() (None) or its going away (EOF)."""
    from grasplook.vision.runtime.child import requests

    for _ in requests(conn):
        pass


class MockDevicesProcess:
    """The mock robot and gripper in a spawned child; `stop()` ends it."""

    def __init__(self, settings: Settings) -> None:
        from grasplook.vision.runtime.child import ChildWorker

        self._child = ChildWorker(_serve_devices, (settings.model_dump_json(),), "grasplook-mock-devices")

    async def started(self) -> dict:
        kind, value = await asyncio.to_thread(self._child.receive, START_TIMEOUT_S)
        if kind == "error":
            await self.stop()
            raise value
        return value

    @property
    def alive(self) -> bool:
        return self._child.alive

    async def stop(self) -> None:
        await asyncio.to_thread(self._child.close)


async def start_mock_devices(settings: Settings, model) -> tuple[list, dict, Settings]:
    """(the started mocks, to stop in reverse order; their ports by name; the settings that use them)."""
    s = settings
    if s.mock.devices_process:
        devices = MockDevicesProcess(s)
        ports = await devices.started()
        mocks: list = [devices]
        log.info("mock robot and gripper running in their own process")
    else:
        mocks, ports = await _start_inline(s, model)
    robot_settings = s.robot.model_copy(update={"rtde_port": ports["rtde"], "script_port": ports["script"],
                                                "dashboard_port": ports["dashboard"], "power_on_at_start": True})
    gripper_settings = s.gripper
    if s.gripper.enabled:
        gripper_settings = s.gripper.model_copy(update={"port": ports["gripper"]})
    return mocks, ports, s.model_copy(update={"robot": robot_settings, "gripper": gripper_settings})
