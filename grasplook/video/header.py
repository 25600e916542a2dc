"""The binary video frame of the twin websocket: a 22-byte header, then one JPEG (sans-I/O).

Layout, little-endian, ``struct`` format ``<4sHdd``::

    offset  size  field
    0       4     magic b"GLV1"
    4       2     camera index: position in the hello's ``cameras`` list (uint16)
    6       8     capture time on the server's monotonic clock, s (float64; the ``t`` of states)
    14      8     capture time on the server's wall clock, s since the Unix epoch (float64)
    22      ...   one complete JPEG file (starts FF D8)

No socket, no clock in here: the hub, the server, the replay and every client share it::

    data = encode_frame(FrameHeader(0, t_mono_s, t_wall_s), jpeg)
    frame = decode_frame(data)        # FrameHeaderError if the bytes are not a GLV1 frame

Compact (``grasplook.msgpack``) connections get each frame as GLVP parts (``split_frame``,
``FrameAssembler``, below), so that a twin state waits behind one part, never a whole frame.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from grasplook.video.errors import FrameHeaderError

MAGIC = b"GLV1"
HEADER = struct.Struct("<4sHdd")
HEADER_SIZE = HEADER.size  # 22
JPEG_SOI = b"\xff\xd8"
MAX_CAMERA_INDEX = 0xFFFF


@dataclass(frozen=True)
class FrameHeader:
    camera_index: int
    capture_monotonic_s: float
    capture_wall_s: float

    def serialize(self) -> bytes:
        if not 0 <= self.camera_index <= MAX_CAMERA_INDEX:
            raise ValueError(f"camera index must be 0..{MAX_CAMERA_INDEX}, got {self.camera_index}")
        if not (math.isfinite(self.capture_monotonic_s) and math.isfinite(self.capture_wall_s)):
            raise ValueError("capture times must be finite")
        return HEADER.pack(MAGIC, self.camera_index, self.capture_monotonic_s, self.capture_wall_s)

    @classmethod
    def parse(cls, data: bytes | bytearray | memoryview) -> "FrameHeader":
        """The header at the start of ``data`` (which may hold the JPEG after it)."""
        if len(data) < HEADER_SIZE:
            raise FrameHeaderError(f"video frame of {len(data)} bytes is shorter than its {HEADER_SIZE}-byte header")
        magic, index, t_mono_s, t_wall_s = HEADER.unpack_from(data)
        if magic != MAGIC:
            raise FrameHeaderError(f"video frame magic is {bytes(magic)!r}, expected {MAGIC!r}")
        if not (math.isfinite(t_mono_s) and math.isfinite(t_wall_s)):
            raise FrameHeaderError("video frame capture times are not finite")
        return cls(index, t_mono_s, t_wall_s)


@dataclass(frozen=True)
class VideoFrame:
    header: FrameHeader
    jpeg: bytes

    @property
    def camera_index(self) -> int:
        return self.header.camera_index


def encode_frame(header: FrameHeader, jpeg: bytes) -> bytes:
    """Header + JPEG as one binary websocket message."""
    if not jpeg.startswith(JPEG_SOI):
        raise ValueError("the payload of a video frame must be a JPEG (starting FF D8)")
    return header.serialize() + jpeg


def decode_frame(data: bytes | bytearray | memoryview) -> VideoFrame:
    """Split one binary message into header and JPEG. Raises FrameHeaderError."""
    header = FrameHeader.parse(data)
    jpeg = bytes(data[HEADER_SIZE:])
    if not jpeg.startswith(JPEG_SOI):
        raise FrameHeaderError("video frame payload is not a JPEG (no FF D8 after the header)")
    return VideoFrame(header, jpeg)


# --- frame parts (the compact encoding, grasplook.msgpack) ----------------------------------
# A GLV1 frame split into parts small enough that a twin state never waits behind more than one
# of them on the same socket (grasplook/twin/server.py sends states between parts). Each part is
# one binary message, little-endian, ``struct`` format ``<4sHIHH`` then a slice of the frame:
#
#     offset  size  field
#     0       4     magic b"GLVP"
#     4       2     camera index (uint16), as in the frame's own header
#     6       4     frame number (uint32): one more per frame of this camera on this connection
#     10      2     part index (uint16), from 0
#     12      2     part count (uint16), at least 1
#     14      ...   the part's slice of the GLV1 frame (header and JPEG): the parts in order are the frame
PART_MAGIC = b"GLVP"
PART_HEADER = struct.Struct("<4sHIHH")
PART_HEADER_SIZE = PART_HEADER.size  # 14
MAX_PARTS = 0xFFFF


def split_frame(frame: bytes, frame_number: int, max_part_bytes: int) -> list[bytes]:
    """One GLV1 frame (``encode_frame``) as GLVP parts of at most ``max_part_bytes`` of frame each."""
    header = FrameHeader.parse(frame)
    if max_part_bytes < 1:
        raise ValueError(f"max_part_bytes must be at least 1, got {max_part_bytes}")
    count = max(1, -(-len(frame) // max_part_bytes))
    if count > MAX_PARTS:
        raise ValueError(f"a frame of {len(frame)} bytes needs {count} parts of {max_part_bytes}; at most {MAX_PARTS}")
    number = frame_number & 0xFFFFFFFF
    return [PART_HEADER.pack(PART_MAGIC, header.camera_index, number, i, count)
            + frame[i * max_part_bytes:(i + 1) * max_part_bytes] for i in range(count)]


def is_frame_part(data: bytes | bytearray | memoryview) -> bool:
    return bytes(data[:4]) == PART_MAGIC


class FrameAssembler:
    """GLVP parts in, whole GLV1 frames out (one camera's newer frame drops its unfinished older one)."""

    def __init__(self) -> None:
        self._open: dict[int, tuple[int, int, list[bytes]]] = {}  # camera -> (frame number, count, parts)
        self.incomplete = 0  # frames given up unfinished (a newer one started)

    def add(self, data: bytes | bytearray | memoryview) -> VideoFrame | None:
        """The whole frame once its last part is in, else None. Raises FrameHeaderError."""
        if len(data) < PART_HEADER_SIZE:
            raise FrameHeaderError(f"frame part of {len(data)} bytes is shorter than its header")
        magic, camera, number, index, count = PART_HEADER.unpack_from(data)
        if magic != PART_MAGIC or count == 0 or index >= count:
            raise FrameHeaderError(f"not a frame part: magic {bytes(magic)!r}, part {index} of {count}")
        current = self._open.get(camera)
        if current is None or current[0] != number:
            if current is not None:
                self.incomplete += 1
            if index != 0:  # joined or lost mid-frame: wait for the next frame's first part
                self._open.pop(camera, None)
                return None
            current = (number, count, [])
            self._open[camera] = current
        parts = current[2]
        if index != len(parts) or count != current[1]:
            self._open.pop(camera, None)
            self.incomplete += 1
            return None
        parts.append(bytes(data[PART_HEADER_SIZE:]))
        if len(parts) < count:
            return None
        del self._open[camera]
        return decode_frame(b"".join(parts))
