"""The gripper's checks: the Robotiq URCap's socket answers GETs. Never a SET: activation moves
the fingers through their whole stroke, so doctor only says whether it is done."""

from __future__ import annotations

import asyncio

from grasplook import aio
from grasplook.config import GripperSettings
from grasplook.doctor.result import Check, fail, ok, warn
from grasplook.io.errors import DeviceError
from grasplook.io.robotiq.protocol import GripperStatus, ObjectStatus, RobotiqClientProtocol, Value, fault_text

QUERIES = ("STA", "OBJ", "FLT", "POS")


async def read_registers(s: GripperSettings, timeout_s: float) -> dict[str, int | None]:
    """STA, OBJ, FLT and POS in one pipelined write; None for a value the URCap answers '?'."""
    protocol = RobotiqClientProtocol()
    async with asyncio.timeout(timeout_s):
        reader, writer = await asyncio.open_connection(s.host, s.port)
        try:
            writer.write(b"".join(protocol.send_get(var) for var in QUERIES))
            values: dict[str, int | None] = {}
            while len(values) < len(QUERIES):
                data = await reader.read(1024)
                if not data:
                    raise DeviceError(f"Robotiq socket {s.host}:{s.port} closed the connection")
                protocol.receive_data(data)
                while (reply := protocol.next_reply()) is not None:
                    if isinstance(reply, Value):
                        values[reply.var] = reply.value
            return values
        finally:
            await aio.close_writer(writer)


async def check_gripper(s: GripperSettings, *, timeout_s: float = 2.0) -> list[Check]:
    if not s.enabled:
        return [ok("gripper.socket", "no gripper configured ([gripper] enabled = false)")]
    where = f"{s.host}:{s.port}"
    try:
        values = await read_registers(s, timeout_s)
    except (OSError, TimeoutError, DeviceError) as exc:
        return [fail("gripper.socket", f"Robotiq URCap socket {where}: {exc or 'timed out'}",
                     "install and enable the Robotiq Grippers URCap on the controller; check [gripper] host/port")]
    checks = [ok("gripper.socket", f"Robotiq URCap socket {where} answers")]
    if any(v is None for v in values.values()):
        checks.append(fail("gripper.activated", "the gripper cannot be read (the URCap answers '?')",
                           "check the gripper's cable and power, and release any emergency stop"))
        return checks
    fault = values["FLT"] or 0
    if fault >= 0x08:
        checks.append(fail("gripper.activated", f"fault 0x{fault:02X}: {fault_text(fault)}",
                           "clear the fault (reactivate on the pendant's Robotiq toolbar) and check the gripper"))
    elif values["STA"] == GripperStatus.ACTIVE:
        checks.append(ok("gripper.activated", f"activated, position {values['POS']}"))
    else:
        state = GripperStatus(values["STA"]).name if values["STA"] in (0, 1, 3) else str(values["STA"])
        checks.append(warn("gripper.activated", f"not activated (STA {state})",
                           "serve activates it at start and the fingers then close and open fully: keep the "
                           "fingers clear, or activate it from the pendant's Robotiq toolbar first"))
    obj = values["OBJ"]
    shown = ObjectStatus(obj).name if obj in (0, 1, 2, 3) else str(obj)
    checks.append(ok("gripper.object_detection", f"object detection readable (OBJ {shown})"))
    return checks
