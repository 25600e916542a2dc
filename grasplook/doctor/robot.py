"""The robot's checks, read-only: what the dashboard, RTDE and the secondary port say.

Nothing here can move the arm or change its power: the dashboard gets queries only (never
``power on``, ``brake release``, ``play`` or an unlock), RTDE gets a protocol/version request,
input and output recipe set-ups and a START of the outputs (no input package is ever sent,
so no register is written), and the secondary port is connected to and closed again. The
input recipe is how a controller says another client holds a register (IN_USE); closing the
connection releases ours, as it does for any RTDE client.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field

from grasplook import aio
from grasplook.config import RobotSettings
from grasplook.doctor.result import Check, fail, ok, warn
from grasplook.io.errors import (
    DashboardError,
    DeviceError,
    RtdeFieldInUseError,
    RtdeFieldNotFoundError,
)
from grasplook.io.ur import dashboard_protocol as dp
from grasplook.io.ur.dashboard_client import DashboardClient
from grasplook.io.ur.robot_state import STATE_OUTPUTS
from grasplook.io.ur.rtde_client import RtdeClient
from grasplook.io.ur.rtde_fields import RobotMode, SafetyMode
from grasplook.io.ur.servo_program import RegisterMap

TCP_TOLERANCE_M = 0.005
GRIPPER_PAYLOAD_KG = 0.925   # Robotiq 2F-85 with its coupling (Robotiq's manual)
READ_RATE_HZ = 10.0


@dataclass
class DashboardFacts:
    error: str = ""
    model: str = ""             # "UR3" (the dashboard names no e-Series suffix)
    polyscope: str = ""         # "URSoftware 5.11.1.108318 (Mar 22 2021)"
    robot_mode: RobotMode | None = None
    safety_mode: SafetyMode | None = None
    remote_control: bool | None = None  # None: the controller has no such query (CB3)


@dataclass
class RtdeFacts:
    error: str = ""
    version: tuple[int, int, int, int] | None = None
    protocol: int = 0
    inputs_in_use: tuple[str, ...] = ()
    missing: tuple[str, ...] = ()      # fields the controller does not know (old software)
    tcp_offset: tuple[float, ...] | None = None
    payload_kg: float | None = None
    notes: list[str] = field(default_factory=list)


def input_names(registers: RegisterMap) -> tuple[str, ...]:
    """Every input register the driver claims (its two input recipes)."""
    return (registers.mode, *registers.target, registers.heartbeat)


def output_names(registers: RegisterMap) -> tuple[str, ...]:
    return (*STATE_OUTPUTS, registers.state, registers.heartbeat_echo, registers.program_id, registers.params_hash)


async def _query(dash: DashboardClient, command: dp.Command) -> str:
    """The reply, or "" where this software version has no such command."""
    reply = (await dash.send(command.text)).strip()
    return "" if reply.lower().startswith("could not understand") else reply


async def read_dashboard(s: RobotSettings, timeout_s: float) -> DashboardFacts:
    facts = DashboardFacts()
    try:
        async with DashboardClient(s.host, s.dashboard_port, timeout_s=timeout_s) as dash:
            facts.model = await _query(dash, dp.GET_ROBOT_MODEL)
            facts.polyscope = await _query(dash, dp.POLYSCOPE_VERSION)
            facts.robot_mode = await dash.robot_mode()
            try:
                facts.safety_mode = await dash.safety_status()
            except DashboardError:  # before CB3 3.11 there is only "safetymode"
                facts.safety_mode = dp.parse_safety_status(await dash.command(dp.SAFETYMODE))
            remote = (await _query(dash, dp.IS_IN_REMOTE_CONTROL)).lower()
            facts.remote_control = {"true": True, "false": False}.get(remote)
    except (DeviceError, OSError) as exc:
        facts.error = str(exc)
    return facts


async def read_rtde(s: RobotSettings, timeout_s: float) -> RtdeFacts:
    facts = RtdeFacts()
    registers = RegisterMap(s.register_offset)
    client = RtdeClient(s.host, s.rtde_port, request_timeout_s=timeout_s)
    first: dict[int | None, tuple] = {}

    def on_data(recipe, values: tuple) -> None:
        first.setdefault(recipe.recipe_id, values)

    client.on_data = on_data
    try:
        await client.connect(timeout_s)
        facts.protocol = await client.negotiate_protocol()
        v = await client.get_controller_version()
        facts.version = (v.major, v.minor, v.bugfix, v.build)
        try:
            await client.setup_inputs(input_names(registers))
        except RtdeFieldInUseError as exc:
            facts.inputs_in_use = exc.fields
        except RtdeFieldNotFoundError as exc:
            facts.missing += exc.fields
        try:
            await client.setup_outputs(output_names(registers), READ_RATE_HZ)
        except RtdeFieldNotFoundError as exc:
            facts.missing += exc.fields
        try:
            tcp_recipe = await client.setup_outputs(("tcp_offset", "payload"), READ_RATE_HZ)
        except RtdeFieldNotFoundError as exc:
            facts.notes.append(f"the controller has no {', '.join(exc.fields)} output")
            return facts
        await client.start()
        async with asyncio.timeout(timeout_s):
            while tcp_recipe.recipe_id not in first:
                await asyncio.sleep(0.01)
        tcp, payload = first[tcp_recipe.recipe_id]
        facts.tcp_offset, facts.payload_kg = tuple(tcp), float(payload)
    except TimeoutError:
        facts.notes.append(f"no RTDE data package within {timeout_s} s of START")
    except (DeviceError, OSError) as exc:
        facts.error = str(exc)
    finally:
        client.close()
    return facts


async def secondary_reachable(s: RobotSettings, timeout_s: float) -> str:
    """"" when a TCP connection to the script (secondary) port opens; else why not. Sends nothing."""
    try:
        async with asyncio.timeout(timeout_s):
            _, writer = await asyncio.open_connection(s.host, s.script_port)
    except (OSError, TimeoutError) as exc:
        return str(exc) or "timed out"
    await aio.close_writer(writer)
    return ""


async def check_robot(s: RobotSettings, *, gripper_enabled: bool, timeout_s: float = 2.0) -> list[Check]:
    dash, rtde, secondary = await asyncio.gather(read_dashboard(s, timeout_s), read_rtde(s, timeout_s),
                                                 secondary_reachable(s, timeout_s))
    checks = [reachable("robot.dashboard", s.host, s.dashboard_port, dash.error, "dashboard server"),
              reachable("robot.rtde", s.host, s.rtde_port, rtde.error, "RTDE"),
              reachable("robot.secondary", s.host, s.script_port, secondary, "secondary (script) port")]
    if not rtde.error and rtde.version is not None:
        checks.append(model_check(s.model, dash.model if not dash.error else "", rtde.version))
        checks.append(version_check(rtde))
    if not dash.error:
        checks.append(robot_mode_check(dash.robot_mode, s.power_on_at_start))
        checks.append(safety_check(dash.safety_mode))
        checks.append(remote_control_check(dash.remote_control, rtde.version))
    if not rtde.error and rtde.version is not None:
        checks.append(registers_check(rtde.inputs_in_use, s.register_offset))
        checks.append(tcp_check(rtde, s.tcp2flange_m))
        checks.append(payload_check(rtde, gripper_enabled))
    return checks


def reachable(name: str, host: str, port: int, error: str, what: str) -> Check:
    if not error:
        return ok(name, f"{what} answers on {host}:{port}")
    found = error if f"{host}:{port}" in error else f"{what} {host}:{port}: {error}"
    return fail(name, found,
                "check that the controller is on and reachable (ping it), and [robot] host and its ports")


def series_of(version: tuple[int, ...]) -> str:
    return "cb3" if version[0] < 5 else "e-series"


def _generation(model: str, version: tuple[int, ...]) -> str:
    if model.lower() in ("ur20", "ur30"):
        return "UR20/UR30"
    return "CB3" if version[0] < 5 else "e-Series"


def model_check(configured: str, dashboard_model: str, version: tuple[int, ...]) -> Check:
    from grasplook.kinematics import get_model

    model = get_model(configured)
    software = ".".join(map(str, version[:3]))
    actual = dashboard_model.strip().lower()
    if actual and series_of(version) == "e-series" and actual in ("ur3", "ur5", "ur10", "ur16"):
        actual += "e"
    found = f"controller {dashboard_model or '?'} ({_generation(actual or model.name, version)}, software {software})"
    if series_of(version) != model.series:
        hint = f' = "{actual}"' if actual else " to the controller's model"
        return fail("robot.model", f"{found}, but [robot] model = {model.name!r} is {model.series}",
                    f"set [robot] model{hint}")
    if actual and actual != model.name:
        return fail("robot.model", f"{found}, but [robot] model = {model.name!r}", f'set [robot] model = "{actual}"')
    return ok("robot.model", f"{found} as configured ({model.name})")


def version_check(rtde: RtdeFacts) -> Check:
    software = ".".join(map(str, rtde.version or ()))
    if rtde.protocol < 2:
        return fail("robot.version", f"software {software} speaks RTDE protocol {rtde.protocol} only",
                    "update PolyScope: the driver needs RTDE protocol 2 (output rates)")
    if rtde.missing:
        return fail("robot.version", f"software {software} lacks RTDE fields {', '.join(rtde.missing)}",
                    "update PolyScope (or set [robot] register_offset = 0 if these are upper-range registers)")
    return ok("robot.version", f"software {software}, RTDE protocol {rtde.protocol}, every field the driver uses")


def robot_mode_check(mode: RobotMode | None, power_on_at_start: bool) -> Check:
    name = "robot.mode"
    if mode == RobotMode.RUNNING:
        return ok(name, "RUNNING (powered, brakes released)")
    if mode in (RobotMode.POWER_OFF, RobotMode.IDLE, RobotMode.POWER_ON):
        if power_on_at_start:
            return ok(name, f"{mode.name}: serve powers on and releases the brakes at start (power_on_at_start)")
        return warn(name, f"{mode.name}", "power on and release the brakes on the pendant before serve "
                                          "(doctor never does)")
    if mode == RobotMode.CONFIRM_SAFETY:
        return fail(name, "CONFIRM_SAFETY", "confirm the safety configuration on the pendant")
    if mode == RobotMode.BACKDRIVE:
        return fail(name, "BACKDRIVE", "leave backdrive mode on the pendant")
    shown = mode.name if mode is not None else "unknown"
    return fail(name, shown, "wait for the controller to boot; if it stays, read the pendant's log")


def safety_check(mode: SafetyMode | None) -> Check:
    name = "robot.safety"
    S = SafetyMode
    if mode == S.NORMAL:
        return ok(name, "NORMAL")
    if mode == S.REDUCED:
        return warn(name, "REDUCED", "the arm runs at the reduced limits: check the safety planes / reduced-mode input")
    if mode == S.PROTECTIVE_STOP:
        return fail(name, "PROTECTIVE_STOP", "find what stopped the arm (pendant log), then unlock it on the pendant")
    if mode in (S.SAFEGUARD_STOP, S.AUTOMATIC_MODE_SAFEGUARD_STOP):
        return fail(name, mode.name, "a safeguard input is open: close the guard / light curtain and reset it")
    if mode in (S.SYSTEM_EMERGENCY_STOP, S.ROBOT_EMERGENCY_STOP):
        return fail(name, mode.name, "release the emergency stop, then power on again on the pendant")
    if mode == S.SYSTEM_THREE_POSITION_ENABLING_STOP:
        return fail(name, mode.name, "the three-position enabling device is released: hold it or change mode")
    shown = mode.name if mode is not None else "unknown"
    return fail(name, shown, "restart safety on the pendant and read its log")


def remote_control_check(remote: bool | None, version: tuple[int, ...] | None) -> Check:
    name = "robot.remote_control"
    if version is not None and series_of(version) == "cb3":
        return ok(name, "CB3: no local/remote mode")
    if remote is True:
        return ok(name, "in Remote Control")
    if remote is False:
        return fail(name, "in Local Control: the controller refuses programs from the network",
                    "switch to Remote Control on the pendant (the icon at the top right)")
    return warn(name, "the controller did not answer 'is in remote control'",
                "check on the pendant that it is in Remote Control")


def registers_check(in_use: tuple[str, ...], offset: int) -> Check:
    name = "robot.registers"
    if not in_use:
        return ok(name, f"input registers {offset}.. are free")
    other = 24 if offset == 0 else 0
    return fail(name, f"{', '.join(in_use)} held by another client (IN_USE)",
                f"stop the other RTDE client (ur_rtde, a URCap, a fieldbus) or set [robot] register_offset = {other}")


def tcp_check(rtde: RtdeFacts, tcp2flange_m: tuple[float, ...] | list[float]) -> Check:
    name = "robot.tcp"
    if rtde.tcp_offset is None:
        return warn(name, "; ".join(rtde.notes) or "TCP not readable",
                    f"check on the pendant that the TCP is {list(tcp2flange_m)} m")
    pendant = rtde.tcp_offset[:3]
    shown = ", ".join(f"{v:.3f}" for v in pendant)
    error_m = math.dist(pendant, tcp2flange_m)
    if error_m > TCP_TOLERANCE_M:
        want = ", ".join(f"{v * 1000:.0f}" for v in tcp2flange_m)
        return warn(name, f"pendant TCP ({shown}) m is {error_m * 1000:.0f} mm from [robot] tcp2flange_m",
                    f"set the TCP on the pendant to ({want}) mm (its speed limits act at the TCP), or fix the config")
    return ok(name, f"pendant TCP ({shown}) m matches [robot] tcp2flange_m")


def payload_check(rtde: RtdeFacts, gripper_enabled: bool) -> Check:
    name = "robot.payload"
    if rtde.payload_kg is None:
        return warn(name, "payload not readable", "check the payload on the pendant")
    if gripper_enabled and rtde.payload_kg < 0.9 * GRIPPER_PAYLOAD_KG:
        return warn(name, f"pendant payload {rtde.payload_kg:.3f} kg, less than the gripper alone",
                    f"set the payload on the pendant (2F-85: {GRIPPER_PAYLOAD_KG} kg plus what it carries)")
    return ok(name, f"pendant payload {rtde.payload_kg:.3f} kg")
