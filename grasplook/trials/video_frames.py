"""A recorded camera frame: its message on the ``video/<camera id>`` channel, and how the
daemon's process hands it to the video recorder's child (video_recorder.py) over a pipe.

The message is a foxglove.CompressedImage in its JSON encoding (``data`` in base64), so
Foxglove's Image panel plays it next to the robot data; the LeRobot export and the replay
decode it back to the JPEG.

On the pipe a frame is one ``send_bytes`` of a small fixed header, the channel name and the
JPEG as it is: building it is one copy of the JPEG, with no base64, JSON or pickling (the work
that, done in the daemon's process, held the interpreter the control loop runs in). An empty
message ends the stream.
"""

from __future__ import annotations

import base64
import struct

VIDEO_PREFIX = "video/"

#: capture time (s, the daemon's monotonic clock) and the channel name's length in bytes
_HEADER = struct.Struct("<dH")


def compressed_image(camera_id: str, t_s: float, jpeg: bytes) -> dict:
    """A foxglove.CompressedImage message in its JSON encoding (``data`` in base64)."""
    sec = int(t_s)
    return {"timestamp": {"sec": sec, "nsec": int(round((t_s - sec) * 1e9)) % 1_000_000_000},
            "frame_id": camera_id, "data": base64.b64encode(jpeg).decode("ascii"), "format": "jpeg"}


def pack_frame(channel: str, t_s: float, jpeg: bytes) -> bytes:
    """One frame for the pipe: header, channel name (UTF-8), JPEG."""
    name = channel.encode()
    return _HEADER.pack(t_s, len(name)) + name + jpeg


def unpack_frame(data: bytes) -> tuple[str, float, bytes]:
    """``(channel, t_s, jpeg)`` of a :func:`pack_frame` message; ValueError when it is not one."""
    if len(data) < _HEADER.size:
        raise ValueError(f"a frame message of {len(data)} bytes is shorter than its header")
    t_s, name_len = _HEADER.unpack_from(data)
    end = _HEADER.size + name_len
    if len(data) < end:
        raise ValueError("a frame message ends inside its channel name")
    return data[_HEADER.size:end].decode(), t_s, data[end:]


def camera_of(channel: str) -> str:
    """The camera id of a ``video/<camera id>`` channel (the message's ``frame_id``)."""
    return channel[len(VIDEO_PREFIX):] if channel.startswith(VIDEO_PREFIX) else channel
