"""The haptic input's checks: packets seen on the UDP endpoint, or the Force Dimension SDK and its
device on this PC (the Omega.7 is opened, read and closed again; forces are never enabled)."""

from __future__ import annotations

import asyncio
import errno
import importlib
import socket
import time
from dataclasses import dataclass, field
from types import ModuleType
from typing import Callable

from grasplook.config import HapticSettings
from grasplook.doctor.result import Check, fail, ok, warn
from grasplook.haptic.packet import PacketError, decode

INSTALL_HINT = "pip install 'grasplook[haptic]' and Force Dimension's SDK with its udev rules (docs/clients.md)"
SDK_MODULE = "forcedimension_core.dhd"
DRD_MODULE = "forcedimension_core.drd"


@dataclass
class Heard:
    """What arrived on the UDP endpoint while listening."""

    error: str = ""
    packets: int = 0
    invalid: int = 0
    senders: set[str] = field(default_factory=set)
    first_s: float = 0.0
    last_s: float = 0.0

    @property
    def rate_hz(self) -> float:
        span = self.last_s - self.first_s
        return (self.packets - 1) / span if self.packets > 1 and span > 0 else 0.0


async def listen_udp(host: str, port: int, listen_s: float) -> Heard:
    """Bind the haptic UDP endpoint (exclusively: a running server shows as in use) for ``listen_s``."""
    heard = Heard()
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        heard.error = "in use" if exc.errno == errno.EADDRINUSE else str(exc)
        return heard
    sock.setblocking(False)
    loop = asyncio.get_running_loop()
    deadline = time.monotonic() + listen_s
    try:
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                async with asyncio.timeout(remaining):
                    data, addr = await loop.sock_recvfrom(sock, 2048)
            except TimeoutError:
                break
            try:
                decode(data)
            except PacketError:
                heard.invalid += 1
                continue
            now = time.monotonic()
            heard.first_s = heard.first_s or now
            heard.last_s = now
            heard.packets += 1
            heard.senders.add(addr[0])
    finally:
        sock.close()
    return heard


@dataclass
class Device:
    """What the SDK said; ``error`` when it did not load or found nothing."""

    loaded: bool = False
    error: str = ""
    count: int = 0
    name: str = ""
    left_handed: bool | None = None
    calibrated: bool | None = None


def probe_sdk(importer: Callable[[str], ModuleType] = importlib.import_module) -> Device:
    """Load the SDK; open the first device, read its name, handedness and calibration, close it."""
    device = Device()
    try:
        dhd = importer(SDK_MODULE)
    except (ImportError, OSError) as exc:  # the bindings load libdhd when imported
        device.error = str(exc) or type(exc).__name__
        return device
    device.loaded = True
    device.count = int(dhd.getDeviceCount())
    if device.count <= 0:
        return device
    device_id = dhd.open()
    if device_id < 0:
        device.error = f"cannot open it: {dhd.errorGetLastStr()}"
        return device
    try:
        device.name = dhd.getSystemName(device_id) or "unknown device"
        device.left_handed = bool(dhd.isLeftHanded(device_id))
        try:  # [unverified against a real device] drd.isInitialized: homed/calibrated since power-up
            device.calibrated = bool(importer(DRD_MODULE).isInitialized(device_id))
        except (ImportError, OSError, AttributeError):
            device.calibrated = None
    finally:
        dhd.close(device_id)
    return device


async def check_haptic(s: HapticSettings, *, listen_s: float = 1.0,
                       importer: Callable[[str], ModuleType] = importlib.import_module) -> list[Check]:
    if s.input_device == "xr":
        return [ok("haptic.input", "input_device = xr: a WebXR controller drives (no haptic device to check)")]
    heard = await listen_udp(s.udp_host, s.udp_port, listen_s)
    where = f"udp {s.udp_host}:{s.udp_port}"
    if heard.error or heard.packets or heard.invalid:  # a sender is running, or the port is not ours
        return [udp_check(heard, where, listen_s, s.allowed_sources)]
    device = await asyncio.to_thread(probe_sdk, importer)
    if not device.loaded:
        return [fail("haptic.sdk", f"no packets on {where} within {listen_s:g} s, and the Force Dimension SDK "
                                   f"did not load ({device.error})",
                     f"{INSTALL_HINT}; or start the sender on the PC the device is on")]
    return [ok("haptic.sdk", "Force Dimension SDK loaded"), device_check(device),
            udp_check(heard, where, listen_s, s.allowed_sources)]


def udp_check(heard: Heard, where: str, listen_s: float, allowed: tuple[str, ...]) -> Check:
    name = "haptic.udp"
    if heard.error:
        return fail(name, f"{where}: {heard.error}",
                    "stop the program holding it (another grasplook serve?) or change [haptic] udp_port")
    if heard.packets:
        senders = ", ".join(sorted(heard.senders))
        strangers = sorted(heard.senders - set(allowed)) if allowed else []
        if strangers:
            return warn(name, f"{heard.packets} packets from {senders}, not all in [haptic] allowed_sources",
                        f"add {', '.join(strangers)} to [haptic] allowed_sources (the server drops them)")
        return ok(name, f"{heard.packets} packets from {senders} on {where} ({heard.rate_hz:.0f} Hz)")
    if heard.invalid:
        return fail(name, f"{heard.invalid} datagrams on {where}, none a haptic packet (GLH1)",
                    "point that sender elsewhere; the haptic sender speaks docs/protocol.md's packet")
    return warn(name, f"no haptic packets on {where} within {listen_s:g} s",
                f"start the sender (grasplook haptic-bridge --udp HOST:{where.rpartition(':')[2]}) before engaging")


def device_check(device: Device) -> Check:
    name = "haptic.device"
    if device.count <= 0:
        return fail(name, "the SDK finds no Force Dimension device",
                    "plug in and power the Omega.7, install the udev rules, close other programs using it")
    if device.error:
        return fail(name, f"{device.count} device(s) found, {device.error}",
                    "close other programs using it; check the udev rules")
    hand = {True: "left-handed", False: "right-handed", None: "handedness unknown"}[device.left_handed]
    found = f"{device.name} ({hand})"
    if device.calibrated is False:
        return warn(name, f"{found}, not calibrated", "calibrate it (the SDK's autoinit) before the bridge starts")
    return ok(name, found + (", calibrated" if device.calibrated else ""))
