"""The Force Dimension Omega.7 through the ``forcedimension-core`` bindings: open, read, apply, close.

Imported only here (``pip install 'grasplook[haptic]'`` plus Force Dimension's SDK and udev
rules), so :class:`Omega7` is the only code that calls the SDK. Also the device-side
conversions the bridge uses: which device button drives which packet bit (`ButtonMap`) and
the gripper gap as the packet's closed fraction (`gripper_fraction`).
"""

from __future__ import annotations

import ctypes
import importlib
import logging
import math
from dataclasses import dataclass
from typing import Any

from grasplook.haptic.force_reply import ZERO_FORCE
from grasplook.haptic.packet import BUTTON_ENGAGE, BUTTON_SCALE_DOWN, BUTTON_SCALE_UP, BUTTON_TRIAL
from grasplook.integrations.errors import HapticDeviceError, MissingExtraError

log = logging.getLogger("grasplook.haptic_bridge")

INSTALL_HINT = ("pip install 'grasplook[haptic]' (forcedimension-core) and install Force Dimension's SDK "
                "(libdhd/libdrd) with its udev rules; see docs/clients.md")


@dataclass(frozen=True)
class ButtonMap:
    """Device button index (bit of ``dhd.getButtonMask``) for each packet bit; None = unused."""

    engage: int | None = 0          # the Omega.7's gripper button: hold to move the robot
    trial: int | None = None
    scale_up: int | None = None
    scale_down: int | None = None

    def packet_buttons(self, device_mask: int) -> int:
        bits = 0
        for index, bit in ((self.engage, BUTTON_ENGAGE), (self.trial, BUTTON_TRIAL),
                           (self.scale_up, BUTTON_SCALE_UP), (self.scale_down, BUTTON_SCALE_DOWN)):
            if index is not None and device_mask >> index & 1:
                bits |= bit
        return bits


def gripper_fraction(gap_m: float, open_gap_m: float, closed_gap_m: float = 0.0) -> float:
    """Omega.7 gripper gap (m) -> packet gripper: 0.0 fully open … 1.0 fully closed, clamped."""
    span_m = open_gap_m - closed_gap_m
    if not math.isfinite(gap_m) or span_m <= 0:
        return 0.0
    return min(1.0, max(0.0, (open_gap_m - gap_m) / span_m))


@dataclass(frozen=True)
class DeviceReading:
    position_m: tuple[float, float, float]
    gripper_gap_m: float
    button_mask: int


class Omega7:
    """Thin adapter over ``forcedimension_core.dhd``: open, read, close. Not thread-safe."""

    def __init__(self, *, device_index: int | None = None, gravity_compensation: bool = True,
                 dhd: Any = None) -> None:
        self._dhd = dhd if dhd is not None else _import_dhd()
        self.device_index = device_index
        self.gravity_compensation = gravity_compensation
        self.device_id: int | None = None
        self.name = "?"
        self.left_handed = False
        self._position = [0.0, 0.0, 0.0]
        self._gap = ctypes.c_double()

    def open(self) -> None:
        dhd = self._dhd
        device_id = dhd.open() if self.device_index is None else dhd.openID(self.device_index)
        if device_id < 0:
            which = "the first device" if self.device_index is None else f"device {self.device_index}"
            raise HapticDeviceError(f"Force Dimension: cannot open {which}: {dhd.errorGetLastStr()} "
                                    f"(is it plugged in and powered, and are the udev rules installed?)")
        self.device_id = device_id
        self.name = dhd.getSystemName(device_id) or "unknown device"
        is_left_handed = getattr(dhd, "isLeftHanded", None)
        if is_left_handed is None:
            log.warning("these Force Dimension bindings have no isLeftHanded: assuming a right-handed device")
        else:
            self.left_handed = bool(is_left_handed(device_id))
        if self.gravity_compensation:
            self._check("enableForce", dhd.enableForce(True, device_id))
        log.info("opened %s (id %d, %s-handed)", self.name, device_id, "left" if self.left_handed else "right")

    def rate_hz(self) -> float | None:
        """The device's communication refresh rate (``getComFreq``, kHz -> Hz), if known."""
        khz = self._dhd.getComFreq(self.device_id)
        return khz * 1000.0 if khz and khz > 0 else None

    def read(self) -> DeviceReading:
        dhd, device_id = self._dhd, self.device_id
        self._check("getPosition", dhd.getPosition(self._position, device_id))
        self._check("getGripperGap", dhd.getGripperGap(self._gap, device_id))
        mask = dhd.getButtonMask(device_id)
        return DeviceReading((self._position[0], self._position[1], self._position[2]),
                             self._gap.value, int(mask))

    def apply(self, force_n: tuple[float, float, float], gripper_force_n: float) -> None:
        """Command the handle force (N, device frame) and gripper force (N); gravity compensation
        is added by the SDK. A no-op while forces are off."""
        if not self.gravity_compensation:
            return
        self._check("setForceAndGripperForce",
                    self._dhd.setForceAndGripperForce(force_n, gripper_force_n, self.device_id))

    def close(self) -> None:
        if self.device_id is None:
            return
        if self.gravity_compensation:
            self._dhd.setForceAndGripperForce(ZERO_FORCE, 0.0, self.device_id)
            self._dhd.enableForce(False, self.device_id)
        self._dhd.close(self.device_id)
        self.device_id = None

    def _check(self, call: str, status: int) -> None:
        if status < 0:  # 0 or TIMEGUARD (1) mean success
            raise HapticDeviceError(f"Force Dimension {self.name}: dhd.{call} failed: {self._dhd.errorGetLastStr()}")


def _import_dhd() -> Any:
    try:
        return importlib.import_module("forcedimension_core.dhd")
    except ImportError as exc:
        raise MissingExtraError(f"haptic-bridge needs the Force Dimension bindings: {exc}. {INSTALL_HINT}") from exc
    except OSError as exc:  # the bindings load libdrd when imported
        raise MissingExtraError(f"haptic-bridge: the Force Dimension SDK library did not load: {exc}. "
                                f"{INSTALL_HINT}") from exc
