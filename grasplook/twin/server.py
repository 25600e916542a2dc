"""The digital-twin websocket server with `/health`, `/metrics` and the browser viewer.

One broadcaster task builds the `state` message once per tick (JSON encoded once) and
offers it to every client. Each client has three bounded outboxes, sent in this order:
replies to its own requests (ack/error/pong, up to 64), states (`twin.queue_size`, newest
win), and video frames (the newest one per camera it opted in to, cameras taken in turn;
grasplook/video/header.py). A slow client loses old states and frames but
never its replies, never slows the broadcaster and never grows memory. Each client has
its own sender task (the only place that awaits the socket) and its own receive loop.

A client that asks for the ``grasplook.msgpack`` subprotocol gets binary MessagePack frames
(twin/compact.py) and, instead of the full state each tick, its own rounded deltas and
``objects`` messages (twin/deltas.py), encoded by its sender as it sends them, and its
video frames in parts. Video gives way: a frame (or part) leaves only while the link has room
(twin/pacing.py), so a state never queues behind a backlog of video.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import hmac
import itertools
import json
import logging
import ssl
import time
from http import HTTPStatus
from typing import Any, Awaitable, Callable

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed
from websockets.frames import CloseCode
from websockets.http11 import Request, Response

from grasplook import aio
from grasplook.config import SecuritySettings, TwinSettings
from grasplook.twin import compact
from grasplook.twin.deltas import DeltaEncoder
from grasplook.twin.http_front import HttpHandler, diverting_connection
from grasplook.twin.link import min_rtt_s, unsent_bytes
from grasplook.twin.messages import (
    READ_ONLY_COMMANDS,
    Auth,
    MessageError,
    Ping,
    XrInput,
    parse_client_message,
    validate_client_message,
)
from grasplook.twin.server_clients import (
    REPLY_OUTBOX,
    Client,
    TokenBucket,
    congested,
    decode_compact,
    error_message,
    http_response,
    origin_ok,
    static_response,
)
from grasplook.video.header import split_frame

log = logging.getLogger("grasplook.twin")
VIDEO_POLL_S = 0.004  # how often a held video part looks at the link again

TWIN_PATH = "/twin"

CommandHandler = Callable[[Any], "str | None"]  # returns an error text to reject, None to accept
# (client id, XrInput) -> the reply (xr_feedback, or an error dict); the spine feeds the haptic tracker.
XrInputHandler = Callable[[int, Any], "dict | None"]


class TwinServer:
    def __init__(self, settings: TwinSettings, security: SecuritySettings, *, hello: Callable[[bool], dict],
                 state: Callable[[], dict], on_command: CommandHandler, health: Callable[[], dict],
                 metrics: Callable[[], tuple[bytes, str]], on_xr_input: XrInputHandler | None = None,
                 on_disconnect: Callable[[int], None] | None = None, http_handler: HttpHandler | None = None,
                 max_http_body_bytes: int = 16384, more_metrics: Callable[[], Awaitable[bytes]] | None = None) -> None:
        self.settings = settings
        # Requests other than GET (POST /webrtc, DELETE: grasplook/remote/relay.py); None: 405.
        self._http_handler = http_handler
        self._max_http_body_bytes = max_http_body_bytes
        self._on_xr_input = on_xr_input
        self._on_disconnect = on_disconnect
        self._numbers = itertools.count(1)
        self._token = security.control_token
        self._hello = hello
        self._state = state
        self._on_command = on_command
        self._health = health
        self._metrics = metrics
        self._more_metrics = more_metrics  # another process's families, appended (the WebRTC gateway's)
        self.clients: set[Client] = set()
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
                                   close_timeout=1.0, compression=None, server_header="grasplook",
                                   subprotocols=[compact.SUBPROTOCOL], select_subprotocol=compact.select_subprotocol,
                                   create_connection=diverting_connection(self._http_handler,
                                                                          self._max_http_body_bytes))
        self.port = next(iter(self._server.sockets)).getsockname()[1]
        log.info("twin websocket on %s://%s:%d%s", self.scheme, self.settings.host, self.port, TWIN_PATH)

    async def close(self) -> None:
        server, self._server = self._server, None
        await aio.close_server(server, timeout_s=2.0)  # each connection's close handshake is bounded by 1 s

    # --- HTTP --------------------------------------------------------------------------
    async def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        if path == TWIN_PATH:
            if not origin_ok(request, self.settings.allowed_origins):
                self.counters["connections_refused"] += 1
                return connection.respond(HTTPStatus.FORBIDDEN, "origin not allowed: add it to twin.allowed_origins\n")
            if len(self.clients) >= self.settings.max_clients:
                self.counters["connections_refused"] += 1
                return connection.respond(HTTPStatus.SERVICE_UNAVAILABLE, "too many twin clients\n")
            return None
        if path == "/health":
            body = json.dumps(self._health()).encode()
            return http_response(HTTPStatus.OK, body, "application/json")
        if path == "/metrics":
            body, content_type = self._metrics()
            if self._more_metrics is not None:
                body += await self._more_metrics()
            return http_response(HTTPStatus.OK, body, content_type)
        return static_response(path)

    # --- per connection ----------------------------------------------------------------
    async def _handle(self, connection: ServerConnection) -> None:
        if connection.request is None or connection.request.path.split("?", 1)[0] != TWIN_PATH:
            await connection.close(1008, "the twin websocket is at /twin")
            return
        client = Client(connection, collections.deque(maxlen=self.settings.queue_size), authorized=not self._token,
                         commands=TokenBucket(self.settings.command_rate_hz),
                         inputs=TokenBucket(self.settings.input_rate_hz),
                         number=next(self._numbers),
                         encoder=DeltaEncoder() if connection.subprotocol == compact.SUBPROTOCOL else None)
        await connection.send(client.encode(self._hello(client.authorized)))
        self.clients.add(client)
        sender = asyncio.create_task(self._send_loop(client), name="twin-sender")
        try:
            async for frame in connection:
                reply = self._receive(client, frame)
                if reply is not None:
                    if len(client.replies) == REPLY_OUTBOX:
                        client.stats.dropped += 1
                    client.replies.append(client.encode(reply))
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

    async def _send_loop(self, client: Client) -> None:
        held = False  # a video part waits for the link: look again soon, not only when woken
        try:
            while True:
                if held:
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(VIDEO_POLL_S):
                            await client.wake.wait()
                else:
                    await client.wake.wait()
                client.wake.clear()
                held = False
                while True:
                    if client.replies:
                        message = client.replies.popleft()
                    elif client.states and client.encoder is not None:  # a full state: this client's deltas
                        for part in client.encoder.messages(client.states.popleft()):
                            data = compact.encode(part)
                            client.pacer.wrote(len(data))
                            await client.connection.send(data)
                        client.stats.sent += 1
                        continue
                    elif client.states:
                        message = client.states.popleft()
                    elif client.parts or client.camera_frames:
                        if not client.pacer.may_send(time.monotonic(), unsent_bytes(client.connection),
                                                     min_rtt_s(client.connection)):
                            held = True  # the twin first: this video waits until the link has room
                            break
                        if not client.parts:  # oldest-offered camera first: cameras take turns
                            self._next_frame(client)
                        message = client.parts.popleft()
                    else:
                        break
                    client.pacer.wrote(len(message))
                    await client.connection.send(message)
                    client.stats.sent += 1
        except ConnectionClosed:
            pass

    @staticmethod
    def _next_frame(client: Client) -> None:
        index = next(iter(client.camera_frames))
        frame = client.camera_frames.pop(index)
        if client.encoder is None:
            client.parts.append(frame)  # JSON clients: whole GLV1 frames, as always
            return
        client.frame_numbers[index] += 1
        client.parts.extend(split_frame(frame, client.frame_numbers[index], client.pacer.part_bytes))

    def _offer(self, client: Client, state: str | dict) -> None:
        if len(client.states) == client.states.maxlen:
            client.stats.dropped += 1  # the oldest state goes
        client.states.append(state)
        client.wake.set()

    def _token_ok(self, token: str | None) -> bool:
        return bool(self._token) and token is not None and hmac.compare_digest(token.encode(), self._token.encode())

    def _receive(self, client: Client, frame: str | bytes) -> dict | None:
        try:
            if isinstance(frame, bytes) and client.encoder is not None:
                message = validate_client_message(decode_compact(frame))
            else:
                message = parse_client_message(frame)
        except MessageError as exc:
            if not client.commands.take(time.monotonic()):
                self.counters["rate_limited"] += 1
                return error_message(None, "rate_limited",
                                     f"more than {self.settings.command_rate_hz:g} messages per second")
            self.counters[exc.code] += 1
            return error_message(exc.message_id, exc.code, str(exc))
        if isinstance(message, XrInput):
            return self._xr_input(client, message)
        if not client.commands.take(time.monotonic()):
            self.counters["rate_limited"] += 1
            return error_message(None, "rate_limited",
                                 f"more than {self.settings.command_rate_hz:g} messages per second")
        if isinstance(message, Ping):
            return {"type": "pong", "id": message.id, "client_t": message.client_t, "server_t": time.monotonic()}
        if isinstance(message, Auth):
            if self._token_ok(message.token):
                client.authorized = True
                return {"type": "ack", "id": message.id, "command": "auth"}
            self.counters["unauthorized"] += 1
            return error_message(message.id, "unauthorized", "wrong control token" if self._token else
                          "no control token is configured; every local client already has control")
        if message.command not in READ_ONLY_COMMANDS and not (client.authorized or self._token_ok(message.token)):
            self.counters["unauthorized"] += 1
            return error_message(message.id, "unauthorized",
                                 f"{message.command} needs control: send auth with the token")
        if message.command == "camera":
            problem = self._set_camera(client, message.camera, message.enabled)
            if problem is not None:
                self.counters["rejected"] += 1
                return error_message(message.id, "rejected", problem)
            return {"type": "ack", "id": message.id, "command": "camera"}
        client.stats.commands += 1
        problem = self._on_command(message)
        if problem is not None:
            self.counters["rejected"] += 1
            client.stats.rejected += 1
            return error_message(message.id, "rejected", problem)
        return {"type": "ack", "id": message.id, "command": message.command}

    def _xr_input(self, client: Client, message: XrInput) -> dict | None:
        """A controller sample: needs control, like every command that moves the arm."""
        if not client.inputs.take(time.monotonic()):
            self.counters["rate_limited"] += 1
            return error_message(message.id, "rate_limited",
                                 f"more than {self.settings.input_rate_hz:g} xr_input per second")
        if not (client.authorized or self._token_ok(message.token)):
            self.counters["unauthorized"] += 1
            return error_message(message.id, "unauthorized", "xr_input needs control: send auth with the token")
        if self._on_xr_input is None:
            self.counters["rejected"] += 1
            return error_message(message.id, "rejected", "this server takes no xr_input")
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
        text = None  # JSON encoded once for all JSON clients; compact clients take the dict (twin/deltas.py)
        for client in self.clients:
            if client.encoder is not None:
                self._offer(client, state)
                continue
            if text is None:
                text = json.dumps(state, separators=(",", ":"))
            self._offer(client, text)

    def _set_camera(self, client: Client, camera_id: str | None, enabled: bool) -> str | None:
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
