"""The digital-twin websocket server with `/health`, `/metrics` and the browser viewer.

One broadcaster task builds the `state` message once per tick (JSON encoded once) and
offers it to every client. Each client has three bounded outboxes, sent in this order:
replies to its own requests (ack/error/pong, up to 64), states (`twin.queue_size`, newest
win), and video frames (the newest one per camera it opted in to, cameras taken in turn;
grasplook/video/header.py). A slow client loses old states and frames but
never its replies, never slows the broadcaster and never grows memory. Each client has
its own sender task (the only place that awaits the socket) and its own receive loop.
"""

from __future__ import annotations

import asyncio
import collections
import hmac
import itertools
import json
import logging
import ssl
import time
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Any, Callable

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.frames import CloseCode
from websockets.http11 import Request, Response

from grasplook import aio
from grasplook.config import SecuritySettings, TwinSettings
from grasplook.twin.messages import READ_ONLY_COMMANDS, Auth, MessageError, Ping, XrInput, parse_client_message

log = logging.getLogger("grasplook.twin")

TWIN_PATH = "/twin"

CommandHandler = Callable[[Any], "str | None"]  # returns an error text to reject, None to accept
# (client id, XrInput) -> the reply (xr_feedback, or an error dict); the spine feeds the haptic tracker.
XrInputHandler = Callable[[int, Any], "dict | None"]


@dataclass
class ClientStats:
    sent: int = 0
    dropped: int = 0
    commands: int = 0
    rejected: int = 0


REPLY_OUTBOX = 64


@dataclass(eq=False)  # identity hashing: clients live in a set
class _Client:
    connection: ServerConnection
    states: collections.deque  # newest win
    authorized: bool
    replies: collections.deque = field(default_factory=lambda: collections.deque(maxlen=REPLY_OUTBOX))
    camera_frames: dict[int, bytes] = field(default_factory=dict)  # camera index -> newest frame
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    cameras: set[int] = field(default_factory=set)  # camera indices this client opted in to
    stats: ClientStats = field(default_factory=ClientStats)
    bucket: float = 0.0
    bucket_t: float = 0.0
    input_bucket: float = 0.0   # xr_input messages have a bucket of their own (twin.input_rate_hz)
    input_bucket_t: float = 0.0
    number: int = 0             # this connection's id (the xr_input source name)


class TwinServer:
    def __init__(self, settings: TwinSettings, security: SecuritySettings, *, hello: Callable[[bool], dict],
                 state: Callable[[], dict], on_command: CommandHandler, health: Callable[[], dict],
                 metrics: Callable[[], tuple[bytes, str]], on_xr_input: XrInputHandler | None = None,
                 on_disconnect: Callable[[int], None] | None = None) -> None:
        self.settings = settings
        self._on_xr_input = on_xr_input
        self._on_disconnect = on_disconnect
        self._numbers = itertools.count(1)
        self._token = security.control_token
        self._hello = hello
        self._state = state
        self._on_command = on_command
        self._health = health
        self._metrics = metrics
        self.clients: set[_Client] = set()
        #: The cameras' ids in the hello's order (set by the spine); index = position.
        self.camera_ids: tuple[str, ...] = ()
        self._camera_viewers: collections.Counter[int] = collections.Counter()
        self.port = settings.port
        self.seq = 0
        self.missed_ticks = 0
        self.tick_intervals_s: list[float] = []  # filled only when record_intervals is set (benchmarks)
        self.record_intervals = False
        self._server: Server | None = None
        self._last_state_error: type | None = None
        self.counters = {"bad_json": 0, "bad_message": 0, "unknown_command": 0, "unauthorized": 0,
                         "rate_limited": 0, "rejected": 0, "too_large": 0, "connections_refused": 0, "state_errors": 0}

    # --- lifecycle ---------------------------------------------------------------------
    @property
    def scheme(self) -> str:
        """"wss" with [twin] tls_cert / tls_key set, else "ws" (https / http for the same port)."""
        return "wss" if self.settings.tls else "ws"

    def _ssl_context(self) -> ssl.SSLContext | None:
        if not self.settings.tls:
            return None
        context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        context.minimum_version = ssl.TLSVersion.TLSv1_2
        context.load_cert_chain(self.settings.tls_cert, self.settings.tls_key)  # ssl.SSLError / OSError: bad files
        return context

    async def start(self) -> None:
        self._server = await serve(self._handle, self.settings.host, self.settings.port,
                                   process_request=self._process_request, ssl=self._ssl_context(),
                                   max_size=self.settings.max_message_bytes, max_queue=16,
                                   write_limit=2 ** 16, ping_interval=20, ping_timeout=20,
                                   close_timeout=1.0, compression=None, server_header="grasplook")
        self.port = next(iter(self._server.sockets)).getsockname()[1]
        log.info("twin websocket on %s://%s:%d%s", self.scheme, self.settings.host, self.port, TWIN_PATH)

    async def close(self) -> None:
        server, self._server = self._server, None
        await aio.close_server(server, timeout_s=2.0)  # each connection's close handshake is bounded by 1 s

    # --- HTTP --------------------------------------------------------------------------
    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        if path == TWIN_PATH:
            if not self._origin_ok(request):
                self.counters["connections_refused"] += 1
                return connection.respond(HTTPStatus.FORBIDDEN, "origin not allowed: add it to twin.allowed_origins\n")
            if len(self.clients) >= self.settings.max_clients:
                self.counters["connections_refused"] += 1
                return connection.respond(HTTPStatus.SERVICE_UNAVAILABLE, "too many twin clients\n")
            return None
        if path == "/health":
            body = json.dumps(self._health()).encode()
            return _response(HTTPStatus.OK, body, "application/json")
        if path == "/metrics":
            body, content_type = self._metrics()
            return _response(HTTPStatus.OK, body, content_type)
        return self._static(path)

    def _origin_ok(self, request: Request) -> bool:
        """Non-browser clients send no Origin; browsers must be same-origin or allow-listed."""
        origin = request.headers.get("Origin")
        if origin is None or origin in self.settings.allowed_origins:
            return True
        host = request.headers.get("Host")
        return host is not None and origin in (f"http://{host}", f"https://{host}")

    def _static(self, path: str) -> Response:
        from grasplook.web import resolve  # the viewer's files, an allow-list

        found = resolve(path)
        if found is None:
            return _response(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")
        body, content_type = found
        return _response(HTTPStatus.OK, body, content_type)

    # --- per connection ----------------------------------------------------------------
    async def _handle(self, connection: ServerConnection) -> None:
        if connection.request is None or connection.request.path.split("?", 1)[0] != TWIN_PATH:
            await connection.close(1008, "the twin websocket is at /twin")
            return
        client = _Client(connection, collections.deque(maxlen=self.settings.queue_size), authorized=not self._token,
                         bucket=self.settings.command_rate_hz, bucket_t=time.monotonic(),
                         input_bucket=self.settings.input_rate_hz, input_bucket_t=time.monotonic(),
                         number=next(self._numbers))
        await connection.send(json.dumps(self._hello(client.authorized)))
        self.clients.add(client)
        sender = asyncio.create_task(self._send_loop(client), name="twin-sender")
        try:
            async for frame in connection:
                reply = self._receive(client, frame)
                if reply is not None:
                    if len(client.replies) == REPLY_OUTBOX:
                        client.stats.dropped += 1
                    client.replies.append(json.dumps(reply))
                    client.wake.set()
        except ConnectionClosed as exc:
            if exc.sent is not None and exc.sent.code == CloseCode.MESSAGE_TOO_BIG:  # frame over max_message_bytes
                self.counters["too_large"] += 1
        finally:
            self.clients.discard(client)
            self._camera_viewers.subtract(client.cameras)
            sender.cancel()
            if self._on_disconnect is not None:
                self._on_disconnect(client.number)

    async def _send_loop(self, client: _Client) -> None:
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                while True:
                    if client.replies:
                        message = client.replies.popleft()
                    elif client.states:
                        message = client.states.popleft()
                    elif client.camera_frames:  # oldest-offered camera first: cameras take turns
                        message = client.camera_frames.pop(next(iter(client.camera_frames)))
                    else:
                        break
                    await client.connection.send(message)
                    client.stats.sent += 1
        except ConnectionClosed:
            pass

    def _offer(self, client: _Client, state_text: str) -> None:
        if len(client.states) == client.states.maxlen:
            client.stats.dropped += 1  # the oldest state goes
        client.states.append(state_text)
        client.wake.set()

    def _rate_ok(self, client: _Client) -> bool:
        now = time.monotonic()
        rate = self.settings.command_rate_hz
        client.bucket = min(rate, client.bucket + (now - client.bucket_t) * rate)
        client.bucket_t = now
        if client.bucket < 1.0:
            return False
        client.bucket -= 1.0
        return True

    def _input_rate_ok(self, client: _Client) -> bool:
        now = time.monotonic()
        rate = self.settings.input_rate_hz
        client.input_bucket = min(rate, client.input_bucket + (now - client.input_bucket_t) * rate)
        client.input_bucket_t = now
        if client.input_bucket < 1.0:
            return False
        client.input_bucket -= 1.0
        return True

    def _token_ok(self, token: str | None) -> bool:
        return bool(self._token) and token is not None and hmac.compare_digest(token.encode(), self._token.encode())

    def _receive(self, client: _Client, frame: str | bytes) -> dict | None:
        try:
            message = parse_client_message(frame)
        except MessageError as exc:
            if not self._rate_ok(client):
                self.counters["rate_limited"] += 1
                return _error(None, "rate_limited", f"more than {self.settings.command_rate_hz:g} messages per second")
            self.counters[exc.code] += 1
            return _error(exc.message_id, exc.code, str(exc))
        if isinstance(message, XrInput):
            return self._xr_input(client, message)
        if not self._rate_ok(client):
            self.counters["rate_limited"] += 1
            return _error(None, "rate_limited", f"more than {self.settings.command_rate_hz:g} messages per second")
        if isinstance(message, Ping):
            return {"type": "pong", "id": message.id, "client_t": message.client_t, "server_t": time.monotonic()}
        if isinstance(message, Auth):
            if self._token_ok(message.token):
                client.authorized = True
                return {"type": "ack", "id": message.id, "command": "auth"}
            self.counters["unauthorized"] += 1
            return _error(message.id, "unauthorized", "wrong control token" if self._token else
                          "no control token is configured; every local client already has control")
        if message.command not in READ_ONLY_COMMANDS and not (client.authorized or self._token_ok(message.token)):
            self.counters["unauthorized"] += 1
            return _error(message.id, "unauthorized", f"{message.command} needs control: send auth with the token")
        if message.command == "camera":
            problem = self._set_camera(client, message.camera, message.enabled)
            if problem is not None:
                self.counters["rejected"] += 1
                return _error(message.id, "rejected", problem)
            return {"type": "ack", "id": message.id, "command": "camera"}
        client.stats.commands += 1
        problem = self._on_command(message)
        if problem is not None:
            self.counters["rejected"] += 1
            client.stats.rejected += 1
            return _error(message.id, "rejected", problem)
        return {"type": "ack", "id": message.id, "command": message.command}

    def _xr_input(self, client: _Client, message: XrInput) -> dict | None:
        """A controller sample: needs control, like every command that moves the arm."""
        if not self._input_rate_ok(client):
            self.counters["rate_limited"] += 1
            return _error(message.id, "rate_limited", f"more than {self.settings.input_rate_hz:g} xr_input per second")
        if not (client.authorized or self._token_ok(message.token)):
            self.counters["unauthorized"] += 1
            return _error(message.id, "unauthorized", "xr_input needs control: send auth with the token")
        if self._on_xr_input is None:
            self.counters["rejected"] += 1
            return _error(message.id, "rejected", "this server takes no xr_input")
        reply = self._on_xr_input(client.number, message)
        if reply is not None and reply.get("type") == "error":
            self.counters["rejected"] += 1
            reply["id"] = message.id
        return reply

    # --- broadcast ---------------------------------------------------------------------
    def broadcast_state(self) -> None:
        self.seq += 1
        state = self._state()
        state["seq"] = self.seq
        text = json.dumps(state, separators=(",", ":"))
        for client in self.clients:
            self._offer(client, text)

    def _set_camera(self, client: _Client, camera_id: str | None, enabled: bool) -> str | None:
        if not self.camera_ids:
            return "this server has no cameras ([[video]] in the configuration)"
        if camera_id is None:
            index = 0  # no camera named: the first one
        elif camera_id in self.camera_ids:
            index = self.camera_ids.index(camera_id)
        else:
            return f"unknown camera {camera_id!r}; cameras: {', '.join(self.camera_ids)}"
        if enabled and index not in client.cameras:
            client.cameras.add(index)
            self._camera_viewers[index] += 1
        elif not enabled and index in client.cameras:
            client.cameras.discard(index)
            self._camera_viewers[index] -= 1
            client.camera_frames.pop(index, None)
        return None

    def camera_wanted(self, index: int) -> bool:
        """Whether any client opted in to camera ``index``. Safe to call from a camera thread."""
        return self._camera_viewers.get(index, 0) > 0

    def broadcast_camera(self, index: int, frame: bytes) -> None:
        """Offer one video frame (GLV1 header + JPEG) of camera ``index``; newest wins per client."""
        for client in self.clients:
            if index in client.cameras and not congested(client.connection):
                if index in client.camera_frames:
                    client.stats.dropped += 1
                client.camera_frames[index] = frame
                client.wake.set()

    async def run_broadcast(self) -> None:
        """Send `state` at the twin rate on an absolute schedule (no drift)."""
        loop = asyncio.get_running_loop()
        period = 1.0 / self.settings.rate_hz
        deadline = loop.time()
        last = None
        while True:
            deadline += period
            delay = deadline - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            elif -delay > period:  # more than a whole tick late: skip, do not burst
                skipped = int(-delay // period)
                self.missed_ticks += skipped
                deadline += skipped * period
            now = time.monotonic()  # finer than uvloop's millisecond loop clock
            if self.record_intervals and last is not None:
                self.tick_intervals_s.append(now - last)
            last = now
            try:
                self.broadcast_state()
            except Exception as exc:  # noqa: BLE001 — one bad snapshot must not end the stream
                self.counters["state_errors"] += 1
                if type(exc) is not self._last_state_error:
                    self._last_state_error = type(exc)
                    log.exception("building the twin state failed (counted in state_errors; logged once per kind)")


def congested(connection: Any, max_buffered_bytes: int = 256 * 1024) -> bool:
    """True when ``connection`` (a websockets ServerConnection) still holds more than
    ``max_buffered_bytes`` unsent: the server should skip this video frame for it."""
    transport = getattr(connection, "transport", None)
    return transport is not None and transport.get_write_buffer_size() > max_buffered_bytes


def _error(message_id, code: str, message: str) -> dict:
    return {"type": "error", "id": message_id, "code": code, "message": message}


def _response(status: HTTPStatus, body: bytes, content_type: str) -> Response:
    headers = Headers([("Content-Type", content_type), ("Content-Length", str(len(body))),
                       ("Cache-Control", "no-store")])
    return Response(status.value, status.phrase, headers, body)
