"""Haptic packet version 1 (docs/protocol.md), sans-I/O.

Little-endian, 52 bytes, ``struct`` format ``<4sIdddddI``: magic ``b"GLH1"``, seq (uint32),
t (float64 s), x, y, z (float64 m, haptic frame), gripper (float64, 0 open … 1 closed),
buttons (uint32, bit 0 = engage). Over TCP each packet is preceded by its length as a
little-endian uint16.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import ClassVar

MAGIC = b"GLH1"
PACKET = struct.Struct("<4sIdddddI")
PACKET_SIZE = PACKET.size  # 52
TCP_LENGTH = struct.Struct("<H")

BUTTON_ENGAGE = 1 << 0
BUTTON_TRIAL = 1 << 1
BUTTON_SCALE_UP = 1 << 2
BUTTON_SCALE_DOWN = 1 << 3
BUTTON_LOCAL_WALLS = 1 << 4  # a sender flag, not a button: it renders the walls itself (teleop/wall_model.py)
BUTTONS_DEFINED = BUTTON_ENGAGE | BUTTON_TRIAL | BUTTON_SCALE_UP | BUTTON_SCALE_DOWN | BUTTON_LOCAL_WALLS


class PacketError(ValueError):
    """A packet that must be dropped; `reason` is the drop counter's label."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"haptic packet dropped ({reason}): {detail}")
        self.reason = reason


@dataclass(frozen=True, slots=True)
class HapticPacket:
    seq: int
    t_s: float
    position_m: tuple[float, float, float]  # handle position, haptic frame
    gripper: float
    buttons: int

    @property
    def engaged(self) -> bool:
        return bool(self.buttons & BUTTON_ENGAGE)


def encode(packet: HapticPacket) -> bytes:
    x, y, z = packet.position_m
    return PACKET.pack(MAGIC, packet.seq & 0xFFFFFFFF, packet.t_s, x, y, z, packet.gripper, packet.buttons)


def encode_tcp(packet: HapticPacket) -> bytes:
    return TCP_LENGTH.pack(PACKET_SIZE) + encode(packet)


def decode(data: bytes) -> HapticPacket:
    """Parse one packet; raise PacketError naming the drop reason."""
    if len(data) != PACKET_SIZE:
        raise PacketError("bad_length", f"expected {PACKET_SIZE} bytes, got {len(data)}")
    magic, seq, t_s, x, y, z, gripper, buttons = PACKET.unpack(data)
    if magic != MAGIC:
        raise PacketError("bad_magic", f"expected magic {MAGIC!r}, got {magic!r}")
    if not (math.isfinite(t_s) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)
            and math.isfinite(gripper)):
        raise PacketError("non_finite", "a field is NaN or infinite")
    if not 0.0 <= gripper <= 1.0:
        raise PacketError("gripper_range", f"gripper {gripper!r} is outside 0…1")
    if abs(x) > 10.0 or abs(y) > 10.0 or abs(z) > 10.0:
        raise PacketError("position_range", "a handle coordinate exceeds 10 m")
    return HapticPacket(seq, t_s, (x, y, z), gripper, buttons)


class TcpDeframer:
    """Split a TCP byte stream (uint16 length prefix + one fixed-size payload, repeated) into
    payloads across arbitrary segment boundaries. Haptic packets here; the force replies
    subclass it with their own size and error (haptic/force_reply.py)."""

    payload_size: ClassVar[int] = PACKET_SIZE
    error: ClassVar[type[ValueError]] = PacketError

    def __init__(self) -> None:
        self._buffer = bytearray()

    def feed(self, data: bytes) -> list[bytes]:
        """Return the complete payloads in `data`; raise `error` on a bad length prefix.

        A bad length is unrecoverable for the stream (framing is lost), so the caller
        closes the connection.
        """
        self._buffer += data
        payloads = []
        while len(self._buffer) >= TCP_LENGTH.size:
            (length,) = TCP_LENGTH.unpack_from(self._buffer)
            if length != self.payload_size:
                self._buffer.clear()
                raise self.error("tcp_bad_length", f"length prefix {length}, expected {self.payload_size}")
            end = TCP_LENGTH.size + length
            if len(self._buffer) < end:
                break
            payloads.append(bytes(self._buffer[TCP_LENGTH.size:end]))
            del self._buffer[:end]
        return payloads
