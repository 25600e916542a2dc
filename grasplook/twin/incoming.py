"""What arrives on a twin connection, decoded: video frames, and messages as whole dicts.

`Incoming.take(frame)` turns one websocket frame into a `VideoFrame` or a message dict (None
when a compact delta completed nothing yet), for either encoding: JSON text, or the compact
encoding (twin/compact.py) whose deltas and ``objects`` messages it folds back into whole
states (twin/deltas.py) and whose video comes in parts. Anything docs/protocol.md does not
allow raises `TwinProtocolError`. Sans-I/O: twin/client.py owns the socket.
"""

from __future__ import annotations

import json
from typing import Any

from grasplook.errors import GraspLookError
from grasplook.twin import compact
from grasplook.twin.deltas import DeltaDecoder
from grasplook.video.errors import FrameHeaderError
from grasplook.video.header import FrameAssembler, VideoFrame, decode_frame, is_frame_part


class TwinClientError(GraspLookError):
    """The twin connection could not be opened, or it closed."""


class TwinProtocolError(TwinClientError):
    """The server sent a message that docs/protocol.md does not allow."""


class Incoming:
    def __init__(self, url: str) -> None:
        self.url = url
        self.deltas: DeltaDecoder | None = None   # set once the server agreed to the compact encoding
        self._assembler = FrameAssembler()        # compact connections get video frames in parts
        #: Bytes of twin messages received (text and compact; video frames not counted).
        self.twin_bytes = 0

    def use_compact(self) -> None:
        self.deltas = DeltaDecoder()

    def take(self, frame: str | bytes) -> VideoFrame | dict[str, Any] | None:
        try:
            if isinstance(frame, bytes) and (self.deltas is None or compact.is_video_frame(frame)):
                return decode_frame(frame)
            if isinstance(frame, bytes) and is_frame_part(frame):
                return self._assembler.add(frame)
        except FrameHeaderError as exc:
            raise TwinProtocolError(f"twin {self.url}: {exc}") from exc
        if isinstance(frame, bytes):
            self.twin_bytes += len(frame)
            return self._compact(frame)
        self.twin_bytes += len(frame.encode())
        return self._text(frame)

    def _text(self, text: str) -> dict[str, Any]:
        try:
            message = json.loads(text)
        except ValueError as exc:
            raise TwinProtocolError(f"twin {self.url}: server sent bad JSON: {exc}") from exc
        if not isinstance(message, dict) or not isinstance(message.get("type"), str):
            raise TwinProtocolError(f"twin {self.url}: server message without a type: {text[:80]!r}")
        return message

    def _compact(self, data: bytes) -> dict[str, Any] | None:
        assert self.deltas is not None
        try:
            message = compact.decode(data)
        except compact.CompactDecodeError as exc:
            raise TwinProtocolError(f"twin {self.url}: {exc}") from exc
        if not isinstance(message.get("type"), str):
            raise TwinProtocolError(f"twin {self.url}: server message without a type: {data[:40]!r}")
        if message["type"] in ("state", "objects"):
            return self.deltas.apply(message)
        return message
