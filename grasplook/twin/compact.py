"""The compact twin encoding, ``grasplook.msgpack``: bytes in, messages out (no sockets, no clocks).

A client asks for it with the websocket's ``Sec-WebSocket-Protocol: grasplook.msgpack``; without
it the twin speaks JSON text frames, unchanged (docs/protocol.md, "Compact encoding"). In the
compact encoding every twin message is one binary frame holding one MessagePack map:

- a map key is either a string or a positive integer, the index of that name in :data:`KEYS`
  (append-only: a name keeps its index forever; a decoder keeps an index it does not know as is);
- in ``state`` and ``objects`` messages floats are float32 (rounded values need no more:
  grasplook/twin/deltas.py), except the clock fields in :data:`FLOAT64_KEYS` and their contents;
  every other message uses float64.

A video frame stays a binary frame starting ``GLV1`` (0x47: a MessagePack integer, never a map),
so the first byte tells the two apart (:func:`is_video_frame`). A client may send its messages
as JSON text or as compact binary frames; both are validated by grasplook/twin/messages.py.
"""

from __future__ import annotations

from typing import Any

import msgpack
from websockets.typing import Subprotocol

SUBPROTOCOL = Subprotocol("grasplook.msgpack")

#: Interned map keys: index -> name. Append only (clients in three languages hold this table:
#: grasplook/web/twin_codec.js, clients/unity/.../TwinCompact.cs).
KEYS: tuple[str, ...] = (
    "type", "seq", "t", "full", "robot", "teleop", "objects", "perception", "trial", "removed",
    "connected", "q", "tcp", "gripper", "gripper_object", "gripper_connected", "mode", "safety",
    "program_ready", "program_stopped_by_user",
    "engaged", "scale", "locks", "target", "hold_reason", "force", "haptic_n", "base_n", "gripper_n",
    "following", "limit", "following_error_m", "input",
    "id", "class", "score", "position", "distance_bbox", "distance_mask", "age", "visible", "stale",
    "enabled", "reason", "state", "detector", "weights", "source", "fps", "frames", "tracks",
    "latency_ms", "inference_ms", "centering_ms", "frames_without_pose", "restarts", "last_error",
)
KEY_INDEX: dict[str, int] = {name: index for index, name in enumerate(KEYS)}
assert len(KEYS) < 128  # each index is one byte (a MessagePack positive fixint)

#: Message types whose floats are packed as float32.
FLOAT32_TYPES = frozenset({"state", "objects"})
#: Fields that stay float64 inside those messages: clocks, s.
FLOAT64_KEYS = frozenset({"t"})

_PACK64 = msgpack.Packer(autoreset=True)
_PACK32 = msgpack.Packer(autoreset=True, use_single_float=True)


class CompactDecodeError(ValueError):
    """The bytes are not one compact twin message (not MessagePack, or not a map)."""


def select_subprotocol(connection: Any, offered: Any) -> Subprotocol | None:
    """For websockets' ``serve(select_subprotocol=...)``: this encoding when the client offers it,
    otherwise none (JSON), whatever else it offers."""
    return SUBPROTOCOL if SUBPROTOCOL in offered else None


def is_video_frame(data: bytes) -> bool:
    """True for a GLV1 video frame (grasplook/video/header.py), False for a compact message."""
    return data[:4] == b"GLV1"


def encode(message: dict[str, Any]) -> bytes:
    """One twin message (a JSON-shaped dict) as compact bytes."""
    out: list[bytes] = []
    _pack(message, out, message.get("type") in FLOAT32_TYPES)
    return b"".join(out)


def _pack(value: Any, out: list[bytes], single: bool) -> None:
    if isinstance(value, dict):
        out.append(_PACK64.pack_map_header(len(value)))
        for key, item in value.items():
            out.append(_PACK64.pack(KEY_INDEX.get(key, key)))
            _pack(item, out, single and key not in FLOAT64_KEYS)
    elif isinstance(value, (list, tuple)):
        out.append(_PACK64.pack_array_header(len(value)))
        for item in value:
            _pack(item, out, single)
    elif isinstance(value, float):
        out.append((_PACK32 if single else _PACK64).pack(value))
    else:
        out.append(_PACK64.pack(value))


def _named(pairs: list[tuple[Any, Any]]) -> dict[Any, Any]:
    return {(KEYS[k] if type(k) is int and 0 <= k < len(KEYS) else k): v for k, v in pairs}


def decode(data: bytes) -> dict[Any, Any]:
    """Compact bytes back to the JSON-shaped message. Raises CompactDecodeError."""
    try:
        message = msgpack.unpackb(data, raw=False, strict_map_key=False, object_pairs_hook=_named)
    except (ValueError, TypeError, msgpack.UnpackException, RecursionError) as exc:
        raise CompactDecodeError(f"not a MessagePack message: {exc}") from None
    if not isinstance(message, dict):
        raise CompactDecodeError(f"a compact message must be a map, got {type(message).__name__}")
    return message
