"""`serve --mock`: the mock robot and gripper started in the daemon's process, and the
settings pointed at them (their ports; the arm powered on at start)."""

from __future__ import annotations

from grasplook.config import Settings
from grasplook.runner import listen


async def start_mock_devices(settings: Settings, model) -> tuple[list, dict, Settings]:
    """(the started mocks, to stop in reverse order; their ports by name; the settings that use them)."""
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
    robot_settings = s.robot.model_copy(update={"rtde_port": p.rtde, "script_port": p.script,
                                                "dashboard_port": p.dashboard, "power_on_at_start": True})
    gripper_settings = s.gripper
    if s.gripper.enabled:
        width = s.mock.gripper_object_width_mm or None
        gripper = MockGripper(host=s.gripper.host, port=s.gripper.port, object_width_mm=width)
        await listen(gripper.start(), "gripper.port (--mock)", s.gripper.host, s.gripper.port)
        mocks.append(gripper)
        ports["gripper"] = gripper.port
        gripper_settings = s.gripper.model_copy(update={"port": gripper.port})
    return mocks, ports, s.model_copy(update={"robot": robot_settings, "gripper": gripper_settings})
