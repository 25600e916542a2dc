"""The mock controller's dashboard server (port 29999): one line in, one line out."""

from __future__ import annotations

import asyncio
import logging

from grasplook.io.errors import ProtocolError
from grasplook.io.ur import dashboard_protocol as dp
from grasplook.io.ur.rtde_fields import RobotMode, RuntimeState, SafetyMode
from grasplook.mocks.ur.arm import MockArm

log = logging.getLogger(__name__)

POLYSCOPE_VERSION = {"cb3": "URSoftware 3.15.7.106331 (Nov 27 2021)",
                     "e-series": "URSoftware 5.11.1.108318 (Mar 22 2021)"}


def answer(arm: MockArm, line: str) -> tuple[str, bool]:
    """The reply to one command line, and whether to close the connection after it."""
    cmd = line.strip()
    low = cmd.lower()
    if low == "power on":
        if arm.safety_mode not in (SafetyMode.NORMAL, SafetyMode.REDUCED):
            return "Failed to execute: power on", False
        arm.power_on()
        return "Powering on", False
    if low == "power off":
        arm.power_off()
        return "Powering off", False
    if low == "brake release":
        return ("Brake releasing" if arm.brake_release() else "Failed to execute: brake release"), False
    if low == "play":
        if arm.robot_mode != RobotMode.RUNNING or not arm.program_name:
            return "Failed to execute: play", False
        if not arm.program_running:
            arm.program.restart()
        return "Starting program", False
    if low == "stop":
        return ("Stopped" if arm.stop_program("dashboard stop") else "Failed to execute: stop"), False
    if low == "pause":
        if not arm.program_running:
            return "Failed to execute: pause", False
        arm.stop_program("dashboard pause")
        arm.runtime_state = RuntimeState.PAUSED
        return "Pausing program", False
    if low == "unlock protective stop":
        refusal = arm.unlock_protective_stop()
        return (refusal or "Protective stop releasing"), False
    if low == "close safety popup":
        return "closing safety popup", False
    if low == "close popup":
        return "closing popup", False
    if low == "restart safety":
        arm.safety_mode = SafetyMode.NORMAL
        arm.robot_mode = RobotMode.POWER_OFF
        return "Restarting safety", False
    if low == "robotmode":
        return dp.robot_mode_reply(arm.robot_mode), False
    if low == "safetystatus":
        return dp.safety_status_reply(arm.safety_mode), False
    if low == "safetymode":
        return f"Safetymode: {arm.safety_mode.name}", False
    if low == "programstate":
        state = {RuntimeState.PLAYING: "PLAYING", RuntimeState.PAUSED: "PAUSED"}.get(arm.runtime_state, "STOPPED")
        return f"{state} {arm.program_name or '<unnamed>'}", False
    if low == "running":
        return f"Program running: {'true' if arm.program_running else 'false'}", False
    if low == "is in remote control":
        return ("true" if arm.remote_control else "false"), False
    if low == "polyscopeversion":
        return POLYSCOPE_VERSION.get(arm.model.series, POLYSCOPE_VERSION["e-series"]), False
    if low == "get robot model":
        return arm.model.name.upper().removesuffix("E"), False
    if low == "get serial number":
        return "20000000000", False
    if low == "quit":
        return "Disconnected", True
    return f"could not understand: '{cmd}'", False


class DashboardSession(asyncio.Protocol):
    def __init__(self, arm: MockArm) -> None:
        self.arm = arm
        self.lines = dp.LineBuffer()
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport
        transport.write(dp.encode_line(dp.GREETING))

    def connection_lost(self, exc) -> None:
        self.transport = None

    def data_received(self, data: bytes) -> None:
        try:
            lines = self.lines.receive_data(data)
        except ProtocolError as exc:
            log.warning("mock dashboard: %s", exc)
            self.transport.abort()  # type: ignore[union-attr]
            return
        for line in lines:
            if not line.strip():
                continue
            reply, close = answer(self.arm, line)
            self.transport.write(dp.encode_line(reply))  # type: ignore[union-attr]
            if close:
                self.transport.close()  # type: ignore[union-attr]
                return
