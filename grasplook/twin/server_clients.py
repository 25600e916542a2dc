"""The twin server's per-connection state and its small helpers (HTTP responses, error messages).

`Client` is one websocket connection as twin/server.py serves it: its outboxes (replies,
states, the newest frame per camera, the parts of the frame going out), its rate buckets, its
video pacer and, for the compact encoding, its delta stream.
"""

from __future__ import annotations

import asyncio
import collections
import json
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Any

from websockets.asyncio.server import ServerConnection
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from grasplook.twin import compact
from grasplook.twin.deltas import DeltaEncoder
from grasplook.twin.messages import MessageError
from grasplook.twin.pacing import VideoPacer


@dataclass
class ClientStats:
    sent: int = 0
    dropped: int = 0
    commands: int = 0
    rejected: int = 0


REPLY_OUTBOX = 64


@dataclass
class TokenBucket:
    """*rate_hz* messages a second in bursts of up to *rate_hz*, full at first: `take()` says whether one may pass."""

    rate_hz: float
    tokens: float | None = None   # None: full
    t_s: float = 0.0

    def take(self, now_s: float) -> bool:
        elapsed_s = now_s - self.t_s
        self.tokens = self.rate_hz if self.tokens is None else min(self.rate_hz, self.tokens + elapsed_s * self.rate_hz)
        self.t_s = now_s
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


@dataclass(eq=False)  # identity hashing: clients live in a set
class Client:
    connection: ServerConnection
    states: collections.deque  # newest win
    authorized: bool
    replies: collections.deque = field(default_factory=lambda: collections.deque(maxlen=REPLY_OUTBOX))
    camera_frames: dict[int, bytes] = field(default_factory=dict)  # camera index -> newest frame
    parts: collections.deque = field(default_factory=collections.deque)  # the frame going out (compact: GLVP)
    frame_numbers: collections.Counter = field(default_factory=collections.Counter)  # camera -> frames sent
    pacer: VideoPacer = field(default_factory=VideoPacer)  # video gives way to the twin (twin/pacing.py)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    cameras: set[int] = field(default_factory=set)  # camera indices this client opted in to
    stats: ClientStats = field(default_factory=ClientStats)
    commands: TokenBucket = field(default_factory=lambda: TokenBucket(0.0))  # twin.command_rate_hz
    inputs: TokenBucket = field(default_factory=lambda: TokenBucket(0.0))    # xr_input's own: twin.input_rate_hz
    number: int = 0             # this connection's id (the xr_input source name)
    encoder: DeltaEncoder | None = None  # the compact encoding's stream (twin/deltas.py); None: JSON

    def encode(self, message: dict) -> str | bytes:
        return json.dumps(message) if self.encoder is None else compact.encode(message)



def congested(connection: Any, max_buffered_bytes: int = 256 * 1024) -> bool:
    """True when ``connection`` (a websockets ServerConnection) still holds more than
    ``max_buffered_bytes`` unsent: the server should skip this video frame for it."""
    transport = getattr(connection, "transport", None)
    return transport is not None and transport.get_write_buffer_size() > max_buffered_bytes


def decode_compact(frame: bytes) -> dict:
    try:
        return compact.decode(frame)
    except compact.CompactDecodeError as exc:
        raise MessageError("bad_message", str(exc)) from None


def error_message(message_id, code: str, message: str) -> dict:
    return {"type": "error", "id": message_id, "code": code, "message": message}


def http_response(status: HTTPStatus, body: bytes, content_type: str) -> Response:
    headers = Headers([("Content-Type", content_type), ("Content-Length", str(len(body))),
                       ("Cache-Control", "no-store")])
    return Response(status.value, status.phrase, headers, body)


def origin_ok(request: Request, allowed_origins) -> bool:
    """Non-browser clients send no Origin; browsers must be same-origin or allow-listed."""
    origin = request.headers.get("Origin")
    if origin is None or origin in allowed_origins:
        return True
    host = request.headers.get("Host")
    return host is not None and origin in (f"http://{host}", f"https://{host}")


def static_response(path: str) -> Response:
    from grasplook.web import resolve  # the viewer's files, an allow-list

    found = resolve(path)
    if found is None:
        return http_response(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")
    body, content_type = found
    return http_response(HTTPStatus.OK, body, content_type)
