"""HTTP requests other than GET on the twin's port (POST /webrtc and DELETE, docs/protocol.md).

The websockets library's server parses only GET requests (its handshake), so a connection
whose first bytes are another method is diverted before websockets sees them: `RequestReader`
(sans-I/O: bytes in, one `HttpRequest` or a refusal out, bounded) collects it, a handler
answers, the connection closes. GET and websocket upgrades pass through untouched.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Awaitable, Callable

from websockets.asyncio.server import ServerConnection

log = logging.getLogger("grasplook.twin")

MAX_HEAD_BYTES = 8192
DIVERTED_METHODS = (b"POST", b"DELETE", b"PUT", b"PATCH", b"OPTIONS", b"HEAD")
REQUEST_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class HttpRequest:
    method: str
    path: str  # with the query string
    headers: dict[str, str]  # names lower case; a repeated header keeps its last value
    body: bytes


@dataclass(frozen=True)
class HttpResponse:
    status: int
    body: bytes = b""
    content_type: str = "text/plain; charset=utf-8"
    headers: tuple[tuple[str, str], ...] = ()

    @classmethod
    def text(cls, status: int, reason: str) -> HttpResponse:
        """One line of reason, as every refusal here."""
        return cls(status, (reason.rstrip("\n") + "\n").encode())

    def serialize(self) -> bytes:
        phrase = HTTPStatus(self.status).phrase
        lines = [f"HTTP/1.1 {self.status} {phrase}", f"Content-Length: {len(self.body)}", "Connection: close",
                 "Cache-Control: no-store", "Server: grasplook"]
        if self.body:
            lines.append(f"Content-Type: {self.content_type}")
        lines += [f"{name}: {value}" for name, value in self.headers]
        return ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + self.body


HttpHandler = Callable[[HttpRequest], Awaitable[HttpResponse]]


def first_bytes_verdict(data: bytes) -> bool | None:
    """Whether a connection starting with ``data`` is one to divert (None: too few bytes yet)."""
    space = data.find(b" ")
    if space < 0:
        return None if len(data) < 8 else False
    return data[:space] in DIVERTED_METHODS


@dataclass
class RequestReader:
    """Collects one HTTP/1.1 request: `feed(data)` returns None (more needed), an `HttpRequest`,
    or an `HttpResponse` refusing it (400 malformed, 411 no length, 413 too large)."""

    max_body_bytes: int
    _buffer: bytearray = field(default_factory=bytearray)
    _head: tuple[str, str, dict[str, str], int] | None = None
    done: bool = False

    def feed(self, data: bytes) -> HttpRequest | HttpResponse | None:
        if self.done:
            return None
        self._buffer += data
        if self._head is None:
            end = self._buffer.find(b"\r\n\r\n")
            if end < 0:
                if len(self._buffer) > MAX_HEAD_BYTES:
                    return self._refuse(HTTPStatus.REQUEST_HEADER_FIELDS_TOO_LARGE, "request head too large")
                return None
            head = bytes(self._buffer[:end])
            del self._buffer[:end + 4]
            parsed = _parse_head(head)
            if isinstance(parsed, str):
                return self._refuse(HTTPStatus.BAD_REQUEST, parsed)
            method, path, headers = parsed
            if "transfer-encoding" in headers:
                return self._refuse(HTTPStatus.BAD_REQUEST, "transfer codings are not supported: send Content-Length")
            raw_length = headers.get("content-length", "0" if method in ("GET", "DELETE", "OPTIONS", "HEAD") else "")
            if not raw_length.isdigit():
                return self._refuse(HTTPStatus.LENGTH_REQUIRED, "Content-Length required")
            length = int(raw_length)
            if length > self.max_body_bytes:
                return self._refuse(HTTPStatus.REQUEST_ENTITY_TOO_LARGE,
                                    f"body of {length} bytes exceeds {self.max_body_bytes}")
            self._head = (method, path, headers, length)
        method, path, headers, length = self._head
        if len(self._buffer) < length:
            return None
        self.done = True
        return HttpRequest(method, path, headers, bytes(self._buffer[:length]))

    def _refuse(self, status: HTTPStatus, reason: str) -> HttpResponse:
        self.done = True
        return HttpResponse.text(status.value, reason)


def _parse_head(head: bytes) -> tuple[str, str, dict[str, str]] | str:
    try:
        text = head.decode("latin-1")
    except UnicodeDecodeError:  # latin-1 decodes every byte; kept for clarity
        return "request head is not text"
    request_line, *header_lines = text.split("\r\n")
    parts = request_line.split(" ")
    if len(parts) != 3 or parts[2] not in ("HTTP/1.1", "HTTP/1.0") or not parts[1].startswith("/"):
        return f"invalid request line: {request_line[:80]!r}"
    headers: dict[str, str] = {}
    for line in header_lines:
        name, colon, value = line.partition(":")
        if not colon or not name or name != name.strip():
            return f"invalid header line: {line[:80]!r}"
        headers[name.lower()] = value.strip()
    return parts[0], parts[1], headers


def diverting_connection(handler: HttpHandler | None, max_body_bytes: int) -> type[ServerConnection]:
    """A ServerConnection class for websockets' `serve(create_connection=...)` that answers
    non-GET requests with ``handler`` (405 when None) and passes everything else on."""

    class DivertingConnection(ServerConnection):
        _prefix = b""
        _reader: RequestReader | None = None
        _decided = False

        def data_received(self, data: bytes) -> None:
            if not self._decided:
                self._prefix += data
                verdict = first_bytes_verdict(self._prefix)
                if verdict is None:
                    return
                self._decided = True
                data, self._prefix = self._prefix, b""
                if verdict:
                    self._reader = RequestReader(max_body_bytes)
            if self._reader is None:
                super().data_received(data)
                return
            outcome = self._reader.feed(data)
            if isinstance(outcome, HttpResponse):
                self._answer(outcome)
            elif isinstance(outcome, HttpRequest):
                task = self.loop.create_task(self._handle(outcome))
                task.add_done_callback(lambda t: t.cancelled() or t.exception())

        async def _handle(self, request: HttpRequest) -> None:
            if handler is None:
                self._answer(HttpResponse.text(HTTPStatus.METHOD_NOT_ALLOWED, f"{request.method} is not served here"))
                return
            try:
                async with asyncio.timeout(REQUEST_TIMEOUT_S):
                    response = await handler(request)
            except TimeoutError:
                response = HttpResponse.text(HTTPStatus.GATEWAY_TIMEOUT, "no answer in time")
            except Exception:  # noqa: BLE001 — one bad request must not reach the server
                log.exception("HTTP %s %s failed", request.method, request.path)
                response = HttpResponse.text(HTTPStatus.INTERNAL_SERVER_ERROR, "internal error (see the server log)")
            self._answer(response)

        def _answer(self, response: HttpResponse) -> None:
            if not self.transport.is_closing():
                self.transport.write(response.serialize())
                self.transport.close()  # websockets' handshake then ends quietly (no request)

    return DivertingConnection
