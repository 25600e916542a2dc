"""`doctor` against `serve --mock`'s devices: all ok as a lab leaves the cell, then each fault
made real on the mocks, named by exactly its check, and nothing moved or powered."""

from __future__ import annotations

import socket
import time
import types

import pytest

from grasplook.doctor.result import Status, exit_status
from grasplook.doctor.runner import run_checks
from grasplook.io.ur.rtde_client import RtdeClient
from grasplook.io.ur.rtde_fields import RobotMode
from grasplook.io.ur.servo_program import RegisterMap

pytestmark = pytest.mark.timeout(60)


def not_ok(checks) -> dict[str, str]:
    return {c.name: c.status.label for c in checks if c.status != Status.OK}


async def doctor(cell, settings=None, **options):
    options = {"host": cell.host, "listen_s": 0.5, "stall_s": 0.1, **options}
    return await run_checks(settings or cell.settings, **options)


def untouched(cell, q_before):
    """No joint moved, no program arrived, no input register was written, the gripper got no SET."""
    arm = cell.robot.arm
    assert tuple(arm.q_rad) == q_before
    assert arm.input_written_t_s == {}
    assert "program_started" not in cell.robot.event_kinds()
    assert arm.robot_mode == RobotMode.RUNNING
    assert cell.gripper.set_log == []


async def test_mock_cell_all_ok(cell):
    q_before = tuple(cell.robot.arm.q_rad)
    started = time.monotonic()
    checks = await doctor(cell)
    elapsed_s = time.monotonic() - started
    assert not_ok(checks) == {}, "\n".join(c.line() for c in checks)
    assert exit_status(checks) == 0
    names = [c.name for c in checks]
    for expected in ("robot.dashboard", "robot.rtde", "robot.secondary", "robot.model", "robot.version",
                     "robot.mode", "robot.safety", "robot.remote_control", "robot.registers", "robot.tcp",
                     "robot.payload", "gripper.socket", "gripper.activated", "gripper.object_detection",
                     "haptic.udp", "camera.wrist", "camera.isometric", "camera.perception", "pc.realtime",
                     "pc.governor", "pc.cpu_dma_latency", "pc.clock", "pc.disk", "pc.stalls", "pc.ports",
                     "net.token", "net.tls", "net.origins"):
        assert expected in names
    assert names.index("robot.dashboard") < names.index("gripper.socket") < names.index("haptic.udp") \
        < names.index("pc.realtime") < names.index("net.token")
    assert elapsed_s < 10.0
    untouched(cell, q_before)
    # The registers doctor set up are released: the driver can claim them next.
    client = RtdeClient("127.0.0.1", cell.settings.robot.rtde_port)
    await client.connect()
    await client.negotiate_protocol()
    from grasplook.doctor.robot import input_names

    await client.setup_inputs(input_names(RegisterMap(0)))
    client.close()


async def test_protective_stop(cell):
    cell.robot.protective_stop("doctor test")
    checks = await doctor(cell)
    assert not_ok(checks) == {"robot.safety": "fail"}
    line = next(c for c in checks if c.name == "robot.safety")
    assert "PROTECTIVE_STOP" in line.found and "unlock it on the pendant" in line.fix
    assert exit_status(checks) == 2
    assert "program_started" not in cell.robot.event_kinds()


async def test_local_mode(cell):
    q_before = tuple(cell.robot.arm.q_rad)
    cell.robot.set_remote_control(False)
    checks = await doctor(cell)
    assert not_ok(checks) == {"robot.remote_control": "fail"}
    assert "Remote Control" in next(c.fix for c in checks if c.name == "robot.remote_control")
    untouched(cell, q_before)


async def test_registers_held_by_another_client(cell):
    other = RtdeClient("127.0.0.1", cell.settings.robot.rtde_port)  # e.g. ur_rtde's RTDEIOInterface
    await other.connect()
    await other.negotiate_protocol()
    await other.setup_inputs(("input_int_register_1", "input_double_register_3"))
    try:
        checks = await doctor(cell)
    finally:
        other.close()
    assert not_ok(checks) == {"robot.registers": "fail"}
    check = next(c for c in checks if c.name == "robot.registers")
    assert "input_int_register_1" in check.found and "input_double_register_3" in check.found
    assert "input_int_register_0" not in check.found
    assert "register_offset = 24" in check.fix


async def test_registers_reserved_by_a_fieldbus_and_the_upper_range_free(cell):
    cell.robot.reserve_inputs(["input_int_register_0"], owner="EtherNet/IP")
    assert not_ok(await doctor(cell)) == {"robot.registers": "fail"}
    assert not_ok(await doctor(cell, cell.with_config(robot={"register_offset": 24}))) == {}


async def test_model_mismatch(cell):
    checks = await doctor(cell, cell.with_config(robot={"model": "ur5e"}))
    assert not_ok(checks) == {"robot.model": "fail"}
    assert 'model = "ur3e"' in next(c.fix for c in checks if c.name == "robot.model")
    checks = await doctor(cell, cell.with_config(robot={"model": "ur3"}))  # CB3 configured, e-Series there
    assert not_ok(checks) == {"robot.model": "fail"}


async def test_powered_off_and_pendant_tcp(cell):
    cell.robot.arm.power_off()
    cell.robot.set_tcp((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), payload_kg=0.0)
    settings = cell.with_config(robot={"power_on_at_start": False})
    checks = await doctor(cell, settings)
    assert not_ok(checks) == {"robot.mode": "warn", "robot.tcp": "warn", "robot.payload": "warn"}
    assert exit_status(checks) == 1
    assert cell.robot.arm.robot_mode == RobotMode.POWER_OFF  # doctor never powers on
    assert "174" in next(c.fix for c in checks if c.name == "robot.tcp")


async def test_robot_unreachable(cell):
    await cell.robot.stop()
    checks = await doctor(cell)
    assert not_ok(checks) == {"robot.dashboard": "fail", "robot.rtde": "fail", "robot.secondary": "fail"}
    await cell.robot.start()


async def test_gripper_not_activated(cell):
    from grasplook.mocks.robotiq.gripper import MockGripper

    fresh = MockGripper(port=0)
    await fresh.start()
    try:
        checks = await doctor(cell, cell.with_config(gripper={"port": fresh.port}))
    finally:
        await fresh.stop()
    assert not_ok(checks) == {"gripper.activated": "warn"}
    assert fresh.set_log == []  # not activated by doctor either
    assert fresh.read("STA") == 0


async def test_gripper_unreadable_and_missing(cell):
    cell.gripper.set_unreadable(True)
    assert not_ok(await doctor(cell)) == {"gripper.activated": "fail"}
    cell.gripper.set_unreadable(False)
    checks = await doctor(cell, cell.with_config(gripper={"port": _closed_port()}))
    assert not_ok(checks) == {"gripper.socket": "fail"}


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _missing(name: str):
    raise ImportError(f"No module named {name!r}")


async def test_haptic_sdk_missing_and_no_sender(cell):
    await cell.stop_sender()
    checks = await doctor(cell, importer=_missing)
    assert not_ok(checks) == {"haptic.sdk": "fail"}
    assert "grasplook[haptic]" in next(c.fix for c in checks if c.name == "haptic.sdk")


def fake_sdk(count: int = 1, left_handed: bool = False, calibrated: bool = True):
    opened: list[int] = []
    dhd = types.SimpleNamespace(
        getDeviceCount=lambda: count, open=lambda: opened.append(0) or 0, close=lambda device_id: opened.remove(0),
        getSystemName=lambda device_id: "omega.7", isLeftHanded=lambda device_id: left_handed,
        errorGetLastStr=lambda: "no device")
    drd = types.SimpleNamespace(isInitialized=lambda device_id: calibrated)
    modules = {"forcedimension_core.dhd": dhd, "forcedimension_core.drd": drd}
    return (lambda name: modules[name]), opened


async def test_haptic_device_on_this_pc(cell):
    await cell.stop_sender()
    importer, opened = fake_sdk(left_handed=True)
    checks = await doctor(cell, importer=importer)
    assert not_ok(checks) == {"haptic.udp": "warn"}  # the device is there; the bridge is not running yet
    device = next(c for c in checks if c.name == "haptic.device")
    assert device.found == "omega.7 (left-handed), calibrated"
    assert opened == []  # closed again
    importer, _ = fake_sdk(count=0)
    assert not_ok(await doctor(cell, importer=importer)) == {"haptic.device": "fail", "haptic.udp": "warn"}
    importer, _ = fake_sdk(calibrated=False)
    assert not_ok(await doctor(cell, importer=importer)) == {"haptic.device": "warn", "haptic.udp": "warn"}


async def test_haptic_port_in_use_and_stranger(cell):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        port = _closed_port()
        holder.bind(("127.0.0.1", port))
        checks = await doctor(cell, cell.with_config(haptic={"udp_port": port}))
    assert not_ok(checks) == {"haptic.udp": "fail"}
    checks = await doctor(cell, cell.with_config(haptic={"allowed_sources": ["10.0.0.7"]}))
    assert not_ok(checks) == {"haptic.udp": "warn"}


async def test_camera_that_does_not_exist(cell):
    video = [{"id": "wrist", "source": "uvc:/dev/video97"}, {"id": "isometric", "source": "mock:isometric"}]
    checks = await doctor(cell, cell.with_config(video=video))
    assert not_ok(checks) == {"camera.wrist": "fail"}
    assert "/dev/video97" in next(c.found for c in checks if c.name == "camera.wrist")


async def test_realsense_missing_and_on_usb2(cell):
    settings = cell.with_config(camera={"source": "realsense"})
    assert not_ok(await doctor(cell, settings, importer=_missing)) == {"camera.perception": "fail"}
    checks = await doctor(cell, settings, importer=lambda name: fake_realsense("2.1"))
    assert not_ok(checks) == {"camera.perception": "fail"}
    assert "USB 3" in next(c.fix for c in checks if c.name == "camera.perception")
    assert not_ok(await doctor(cell, settings, importer=lambda name: fake_realsense("3.2"))) == {}


def fake_realsense(usb: str):
    info = types.SimpleNamespace(serial_number="sn", firmware_version="fw", usb_type_descriptor="usb", name="name")
    values = {"sn": "123", "fw": "5.16.0.1", "usb": usb, "name": "Intel RealSense D435"}
    profile = types.SimpleNamespace(is_video_stream_profile=lambda: True, fps=lambda: 30,
                                    as_video_stream_profile=lambda: types.SimpleNamespace(width=lambda: 848,
                                                                                          height=lambda: 480))
    depth = types.SimpleNamespace(is_depth_sensor=lambda: True, get_stream_profiles=lambda: [profile],
                                  as_depth_sensor=lambda: types.SimpleNamespace(get_depth_scale=lambda: 0.001))
    device = types.SimpleNamespace(get_info=lambda key: values[key], supports=lambda key: True,
                                   query_sensors=lambda: [depth])
    context = types.SimpleNamespace(query_devices=lambda: [device])
    return types.SimpleNamespace(camera_info=info, context=lambda: context)


async def test_port_in_use(cell):
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", cell.settings.twin.port))
        holder.listen(1)
        checks = await doctor(cell)
    assert not_ok(checks) == {"pc.ports": "fail"}
    assert f"twin 127.0.0.1:{cell.settings.twin.port} in use" in next(c.found for c in checks if c.name == "pc.ports")


async def test_pc_faults(cell):
    host = cell.host
    (host.root / "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor").write_text("powersave\n")
    host.rtprio_limit = lambda: 0
    host.clock_synchronised = lambda: False
    host.disk_free_bytes = lambda path: 2**30
    host.stalls = lambda duration_s: (2, 0.104, "not scheduled for 104 ms (vm)")
    (host.root / "dev/cpu_dma_latency").unlink()
    settings = cell.with_config(daemon={"realtime_priority": 40})
    assert "pc.realtime" not in not_ok(await doctor(cell, cell.with_config(daemon={"realtime_priority": 0})))
    checks = await doctor(cell, settings)
    assert not_ok(checks) == {"pc.realtime": "warn", "pc.governor": "warn", "pc.clock": "warn", "pc.disk": "warn",
                              "pc.stalls": "warn", "pc.cpu_dma_latency": "warn"}
    host.disk_free_bytes = lambda path: 10 * 2**20
    assert not_ok(await doctor(cell, settings))["pc.disk"] == "fail"


async def test_old_cb3_dashboard_without_the_newer_queries():
    """A CB3 before 3.11: no `get robot model`, `safetystatus` or `is in remote control`."""
    import asyncio

    from grasplook.config import RobotSettings
    from grasplook.doctor.robot import read_dashboard, remote_control_check

    replies = {"robotmode": "Robotmode: RUNNING", "safetymode": "Safetymode: PROTECTIVE_STOP",
               "polyscopeversion": "URSoftware 3.4.5.100 (Jan 01 2017)"}

    async def session(reader, writer):
        writer.write(b"Connected: Universal Robots Dashboard Server\n")
        while line := (await reader.readline()).decode().strip():
            writer.write((replies.get(line.lower(), f"could not understand: '{line}'") + "\n").encode())
        writer.close()

    server = await asyncio.start_server(session, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    try:
        facts = await read_dashboard(RobotSettings(model="ur5", dashboard_port=port), 2.0)
    finally:
        server.close()
    assert facts.error == "" and facts.model == "" and facts.remote_control is None
    assert facts.robot_mode == RobotMode.RUNNING and facts.safety_mode.name == "PROTECTIVE_STOP"
    assert remote_control_check(None, (3, 4, 5, 100)).status == Status.OK


async def test_fault_switches_over_the_mock_robots_control_channel():
    """`grasplook mock robot --control-port`'s lines for the faults doctor names (docs/robot.md)."""
    import asyncio
    import json

    from grasplook.mocks.ur.controller import MockRobot

    robot = MockRobot("ur3e", rtde_port=None, script_port=None, dashboard_port=0, control_port=0)
    await robot.start()
    try:
        reader, writer = await asyncio.open_connection("127.0.0.1", robot.ports.control)
        replies = []
        for line in (b"remote off\n", b"tcp 0 0 0.174 0 0 0 0.925\n", b"tcp 1 2\n"):
            writer.write(line)
            replies.append(json.loads(await asyncio.wait_for(reader.readline(), 5)))
        writer.close()
        assert replies[0] == replies[1] == {"ok": True} and replies[2]["ok"] is False
        assert robot.arm.remote_control is False
        assert robot.arm.tcp_offset == (0.0, 0.0, 0.174, 0.0, 0.0, 0.0) and robot.arm.payload_kg == 0.925
        from grasplook.config import RobotSettings
        from grasplook.doctor.robot import read_dashboard

        facts = await read_dashboard(RobotSettings(model="ur3e", dashboard_port=robot.ports.dashboard), 2.0)
        assert facts.remote_control is False and facts.model == "UR3"
    finally:
        await robot.stop()
