"""A small asyncio client for the digital-twin websocket (docs/protocol.md).

The reference client: the end-to-end tests use it, and it is the shortest
correct description of how to talk to the twin from Python::

    async with TwinClient("ws://127.0.0.1:8765/twin") as twin:   # waits for hello
        print(twin.hello["robot_model"])
        state = await twin.next_state(timeout_s=1.0)
        reply = await twin.command("set_scale", value=2, token="secret")
        assert reply["type"] == "ack", reply
        rtt_s = await twin.ping()

One background task reads the socket: ``state`` messages go to a bounded queue
(oldest dropped when a consumer falls behind, so memory stays bounded),
replies (``ack``/``error``/``pong``) resolve the request that carries their
``id``, and binary frames (video frames: a GLV1 header and a JPEG, after
``camera(True)``) go to a small queue of their own, decoded by the shared codec::

    await twin.camera(True, camera="isometric")
    frame = await twin.next_frame(camera="isometric")   # grasplook.video.header.VideoFrame
    age_s = state_t_s - frame.header.capture_monotonic_s

``TwinClient(url, encoding="msgpack")`` asks for the compact encoding (the ``grasplook.msgpack``
subprotocol: twin/compact.py); the client folds its deltas and ``objects`` messages back into
whole states (twin/deltas.py), so ``next_state()`` returns the same shape either way, with numbers
rounded as the compact encoding rounds them. A server without it answers in JSON
(``encoding_used`` says which).

Errors::

    GraspLookError
    └── TwinClientError             the twin connection failed or closed
        └── TwinProtocolError       the server sent something docs/protocol.md does not allow

Timeouts raise the built-in ``TimeoutError``.
"""

from __future__ import annotations

import asyncio
import collections
import itertools
import json
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed

from grasplook import aio
from grasplook.twin import compact
from grasplook.twin.incoming import Incoming, TwinClientError, TwinProtocolError
from grasplook.video.header import VideoFrame

__all__ = ["DEFAULT_URL", "ENCODINGS", "TwinClient", "TwinClientError", "TwinProtocolError"]

DEFAULT_URL = "ws://127.0.0.1:8765/twin"
ENCODINGS = ("json", "msgpack")


_CLOSED = object()  # sentinel put in the state queue when the reader stops


class TwinClient:
    """One connection to the twin websocket.

    ``url``: e.g. ``ws://127.0.0.1:8765/twin``. ``token``: the control token, sent
    as an ``auth`` message right after ``hello`` when given. ``state_backlog``:
    how many unread states are kept (the oldest is dropped beyond that).
    """

    def __init__(
        self,
        url: str = DEFAULT_URL,
        *,
        token: str | None = None,
        open_timeout_s: float = 5.0,
        state_backlog: int = 256,
        frame_backlog: int = 8,
        max_message_bytes: int = 8 * 2**20,
        encoding: str = "json",
    ) -> None:
        if encoding not in ENCODINGS:
            raise ValueError(f"encoding must be one of {', '.join(ENCODINGS)}, got {encoding!r}")
        self.url = url
        self.encoding = encoding
        #: The encoding the server agreed to ("json" until connected, or when it has no compact one).
        self.encoding_used = "json"
        self._incoming = Incoming(url)
        self.token = token
        self.open_timeout_s = open_timeout_s
        self.max_message_bytes = max_message_bytes
        #: The server's ``hello`` (dict), set by ``connect()``.
        self.hello: dict[str, Any] | None = None
        #: The newest ``state`` received (dict), or None.
        self.state: dict[str, Any] | None = None
        #: States the server skipped for this client (gaps in ``seq``) plus states
        #: this client dropped from its own full backlog.
        self.dropped_states = 0
        #: ``error`` messages that answered no request of ours (``id`` null or unknown).
        self.errors: list[dict[str, Any]] = []
        self._states: collections.deque[Any] = collections.deque(maxlen=state_backlog)
        self._frames: collections.deque[VideoFrame] = collections.deque(maxlen=frame_backlog)
        self._wakeup = asyncio.Event()
        self._pending: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._ids = itertools.count(1)
        self._ws: ClientConnection | None = None
        self._reader: asyncio.Task[None] | None = None
        self._hello: asyncio.Future[dict[str, Any]] | None = None
        self._closed_reason: str | None = None
        self._closing = False

    @property
    def twin_bytes(self) -> int:
        """Bytes of twin messages received (text and compact; video frames not counted)."""
        return self._incoming.twin_bytes

    # -- lifetime ---------------------------------------------------------------

    async def connect(self) -> dict[str, Any]:
        """Open the connection, wait for ``hello`` (and ``auth`` if a token is set); return hello."""
        loop = asyncio.get_running_loop()
        self._hello = loop.create_future()
        try:
            self._ws = await connect(
                self.url,
                open_timeout=self.open_timeout_s,
                max_size=self.max_message_bytes,
                ping_interval=None,  # the app-level ping() measures latency instead
                close_timeout=1.0,   # a peer that never answers the close handshake costs 1 s, not 10
                subprotocols=[compact.SUBPROTOCOL] if self.encoding == "msgpack" else None,
            )
        except (OSError, TimeoutError) as exc:
            raise TwinClientError(f"twin {self.url}: cannot connect: {exc}") from exc
        except Exception as exc:  # websockets' InvalidHandshake family, InvalidURI
            raise TwinClientError(f"twin {self.url}: handshake failed: {exc}") from exc
        if self._ws.subprotocol == compact.SUBPROTOCOL:
            self.encoding_used = "msgpack"
            self._incoming.use_compact()
        self._reader = asyncio.create_task(self._read_loop(), name=f"twin-client-reader {self.url}")
        try:
            async with asyncio.timeout(self.open_timeout_s):
                self.hello = await asyncio.shield(self._hello)
        except TimeoutError:
            await self.close()
            raise TimeoutError(f"twin {self.url}: no hello within {self.open_timeout_s} s") from None
        except BaseException:  # cancelled mid-connect, or closed before hello: leave nothing running
            await self.close()
            raise
        if self.token is not None:
            reply = await self.auth(self.token)
            if reply["type"] != "ack":
                await self.close()
                raise TwinClientError(f"twin {self.url}: auth refused: {reply.get('message')}")
        return self.hello

    async def close(self) -> None:
        """Close the connection and stop the reader: bounded (about 2 s), safe to call twice.

        A cancellation of the caller goes through (it used to be swallowed while waiting for
        the reader, which kept a cancelled user of the client running).
        """
        self._closing = True
        if self._ws is not None:
            try:
                async with asyncio.timeout(aio.CLOSE_TIMEOUT_S):
                    await self._ws.close()
            except TimeoutError:
                self._ws.transport.abort()
        if self._reader is not None:
            await aio.stop_task(self._reader)

    async def __aenter__(self) -> TwinClient:
        await self.connect()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.close()

    @property
    def closed(self) -> bool:
        return self._closed_reason is not None

    # -- receiving --------------------------------------------------------------

    async def next_state(self, timeout_s: float = 5.0) -> dict[str, Any]:
        """The oldest unread ``state``; waits up to ``timeout_s`` for one."""
        deadline = time.monotonic() + timeout_s
        while True:
            if self._states:
                item = self._states.popleft()
                if item is _CLOSED:
                    self._states.appendleft(item)  # keep telling later callers
                    raise TwinClientError(f"twin {self.url}: closed ({self._closed_reason})")
                return item
            await self._wait(deadline, "state")

    async def states(self) -> AsyncIterator[dict[str, Any]]:
        """Every ``state`` as it arrives, until the connection closes."""
        while True:
            try:
                yield await self.next_state(timeout_s=3600.0)
            except TwinClientError:
                return

    async def wait_for_state(
        self, predicate: Callable[[dict[str, Any]], bool], timeout_s: float = 5.0
    ) -> dict[str, Any]:
        """The first state (unread backlog first) for which ``predicate(state)`` is true."""
        deadline = time.monotonic() + timeout_s
        while True:
            state = await self.next_state(max(0.0, deadline - time.monotonic()))
            if predicate(state):
                return state

    def drain_states(self) -> int:
        """Forget unread states (so the next one is fresh); returns how many."""
        n = sum(1 for s in self._states if s is not _CLOSED)
        if self._closed_reason is None:
            self._states.clear()
        return n

    def camera_index(self, camera: str | int) -> int:
        """The index (in the hello's ``cameras``) of a camera id; an int is taken as an index."""
        if isinstance(camera, int):
            return camera
        ids = [c.get("id") for c in (self.hello or {}).get("cameras", [])]
        if camera not in ids:
            raise ValueError(f"twin {self.url}: no camera {camera!r}; cameras: {ids}")
        return ids.index(camera)

    async def next_frame(self, timeout_s: float = 5.0, camera: str | int | None = None) -> VideoFrame:
        """The oldest unread video frame (of ``camera``, an id or index; None: of any camera)."""
        index = None if camera is None else self.camera_index(camera)
        deadline = time.monotonic() + timeout_s
        while True:
            for frame in self._frames:
                if index is None or frame.camera_index == index:
                    self._frames.remove(frame)
                    return frame
            if self._closed_reason is not None:
                raise TwinClientError(f"twin {self.url}: closed ({self._closed_reason})")
            await self._wait(deadline, "video frame")

    # -- requests ---------------------------------------------------------------

    async def request(self, message: dict[str, Any], timeout_s: float = 5.0) -> dict[str, Any]:
        """Send ``message`` with a fresh ``id``; return the ``ack``/``error``/``pong`` answering it."""
        if self._ws is None or self._closed_reason is not None:
            raise TwinClientError(f"twin {self.url}: not connected")
        request_id = next(self._ids)
        future: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._pending[request_id] = future
        try:
            try:
                await self._ws.send(json.dumps({**message, "id": request_id}))
            except ConnectionClosed as exc:
                raise TwinClientError(f"twin {self.url}: closed while sending: {exc}") from exc
            try:
                async with asyncio.timeout(timeout_s):
                    return await future
            except TimeoutError:
                raise TimeoutError(
                    f"twin {self.url}: no reply to {message.get('type')} "
                    f"{message.get('command', '')} within {timeout_s} s"
                ) from None
        finally:
            self._pending.pop(request_id, None)

    async def command(
        self, name: str, /, *, token: str | None = None, timeout_s: float = 5.0, **fields: Any
    ) -> dict[str, Any]:
        """Send command ``name`` with ``fields`` (e.g. ``value=3``, ``axes=["z"]``).

        Returns the reply: ``{"type": "ack", ...}`` or ``{"type": "error", "code": ...}``.
        """
        message: dict[str, Any] = {"type": "command", "command": name, **fields}
        if token is not None:
            message["token"] = token
        return await self.request(message, timeout_s)

    async def auth(self, token: str, timeout_s: float = 5.0) -> dict[str, Any]:
        """Ask for control with ``token``; returns ``ack`` or ``error unauthorized``."""
        return await self.request({"type": "auth", "token": token}, timeout_s)

    async def camera(self, enabled: bool = True, timeout_s: float = 5.0, camera: str | None = None) -> dict[str, Any]:
        """Opt this connection in to (or out of) one camera's video frames (None: the first camera)."""
        fields: dict[str, Any] = {"enabled": enabled}
        if camera is not None:
            fields["camera"] = camera
        return await self.command("camera", timeout_s=timeout_s, **fields)

    async def ping(self, timeout_s: float = 5.0) -> float:
        """Round-trip time of one ``ping``/``pong``, seconds."""
        sent_s = time.monotonic()
        reply = await self.request({"type": "ping", "client_t": sent_s}, timeout_s)
        rtt_s = time.monotonic() - sent_s
        if reply.get("type") != "pong":
            raise TwinProtocolError(f"twin {self.url}: ping answered with {reply!r}")
        return rtt_s

    async def send_raw(self, data: str | bytes) -> None:
        """Send a frame as is (tests use this for malformed input)."""
        if self._ws is None:
            raise TwinClientError(f"twin {self.url}: not connected")
        await self._ws.send(data)

    # -- internals --------------------------------------------------------------

    async def _wait(self, deadline: float, what: str) -> None:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError(f"twin {self.url}: no {what} within the timeout")
        self._wakeup.clear()
        try:
            async with asyncio.timeout(remaining):
                await self._wakeup.wait()
        except TimeoutError:
            raise TimeoutError(f"twin {self.url}: no {what} within the timeout") from None

    async def _read_loop(self) -> None:
        assert self._ws is not None
        reason = "closed by the client"
        try:
            async for frame in self._ws:
                item = self._incoming.take(frame)
                if isinstance(item, VideoFrame):
                    self._frames.append(item)
                elif item is not None:
                    self._on_message(item)
                self._wakeup.set()
        except ConnectionClosed as exc:
            reason = f"connection closed: {exc}"
        except TwinProtocolError as exc:
            reason = str(exc)
            await self._ws.close(1002, "protocol error")
        else:
            if not self._closing:
                reason = f"closed by the server ({self._ws.close_code} {self._ws.close_reason or ''})".strip()
        finally:
            self._closed_reason = reason
            self._states.append(_CLOSED)
            for future in self._pending.values():
                if not future.done():
                    future.set_exception(TwinClientError(f"twin {self.url}: {reason}"))
            if self._hello is not None and not self._hello.done():
                self._hello.set_exception(TwinClientError(f"twin {self.url}: {reason} before hello"))
            self._wakeup.set()

    def _on_text(self, text: str) -> None:
        message = self._incoming.take(text)
        if isinstance(message, dict):
            self._on_message(message)

    def _on_message(self, message: dict[str, Any]) -> None:
        kind = message["type"]
        if kind == "state":
            previous = self.state
            if previous is not None and isinstance(message.get("seq"), int):
                gap = message["seq"] - previous.get("seq", message["seq"] - 1) - 1
                self.dropped_states += max(0, gap)
            if len(self._states) == self._states.maxlen:
                self.dropped_states += 1
            self.state = message
            self._states.append(message)
        elif kind == "hello":
            if self._hello is not None and not self._hello.done():
                self._hello.set_result(message)
        elif kind in ("ack", "error", "pong"):
            future = self._pending.get(message.get("id"))  # type: ignore[arg-type]
            if future is not None and not future.done():
                future.set_result(message)
            elif kind == "error":
                self.errors.append(message)
        # Unknown types are ignored: the server may add message types (docs/protocol.md: it adds, never removes).
