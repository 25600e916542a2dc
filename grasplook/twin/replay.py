"""Play a recorded session back through a twin websocket, at real or faster speed.

Each client that connects to ``ws://HOST:PORT/twin`` gets a ``hello`` and then the session's
``state`` messages from the beginning, paced by their recorded times divided by ``speed``.
``seq`` counts from 1 per connection, as on the live server. Commands are refused
(``error rejected``); ``ping`` is answered. Every message is the live protocol's
(grasplook/twin/messages.py, docs/protocol.md): built by twin/views.py and twin/state.py.

The ``hello`` is the one the daemon recorded (its ``hello`` metadata) when that is a valid
hello, else built from the recorded ``config`` and robot model; ``server`` says that this is a
replay, and control is never granted. States come from the ``twin_state`` channel when the
daemon recorded it (verbatim); otherwise they are rebuilt at ``rate_hz`` from the robot,
gripper, target, detections and events channels, each holding the latest sample at or before
its time (the live twin's sampling), through the last robot sample or event, whichever is later.
``rate_hz=None`` sends one state per robot sample.
Rebuilt objects carry their index as ``id`` and the detection's age; a recording without
``program_ready`` (older daemons) counts a RUNNING robot as ready.

Recorded video (``video/<camera id>`` channels, foxglove.CompressedImage) is served again:
the hello lists the recorded hello's ``cameras`` (``available`` where frames were recorded),
the ``camera`` command opts in as on the live server, and each frame goes out as a GLV1
binary frame stamped with its recorded capture time, in step with the states.

A client that asks for the ``grasplook.msgpack`` subprotocol gets the replay in the compact
encoding, as from the live server: deltas, ``objects`` messages, video in GLVP parts.
"""

from __future__ import annotations

import asyncio
import json
import logging
from pathlib import Path
from typing import Any

from grasplook import aio
from grasplook.trials.channels import VIDEO_PREFIX
from grasplook.trials.reader import Recording, read_recording
from grasplook.twin import compact
from grasplook.twin.deltas import DeltaEncoder
from grasplook.twin.replay_states import build_states, hello_message, recorded_video
from grasplook.video.header import split_frame

log = logging.getLogger(__name__)

REPLAY_CHANNELS = ("robot", "gripper", "target", "detections", "events", "twin_state", VIDEO_PREFIX)
#: a compact replay connection's video parts, bytes (a replay has no link to pace for)
PART_BYTES = 16384


class ReplayServer:
    """``async with ReplayServer(path, port=0) as server:`` then ``server.url``; or ``await serve_forever()``."""

    def __init__(self, session: str | Path | Recording, *, host: str = "127.0.0.1", port: int = 8765,
                 speed: float = 1.0, rate_hz: float | None = 50.0, loop: bool = False) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.recording = session if isinstance(session, Recording) else read_recording(session, REPLAY_CHANNELS)
        self.states = build_states(self.recording, rate_hz)
        self.hello = hello_message(self.recording, speed)
        self.video = recorded_video(self.recording, self.hello)
        self.host, self.port, self.speed, self.loop = host, port, speed, loop
        self._server: Any = None  # websockets' Server while listening

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}/twin"

    async def start(self) -> None:
        """Listen (OSError when the port cannot be bound); `port` is then the bound one."""
        from websockets.asyncio.server import serve

        self._server = await serve(self._handle, self.host, self.port, process_request=self._http,
                                   subprotocols=[compact.SUBPROTOCOL], select_subprotocol=compact.select_subprotocol)
        self.port = self._server.sockets[0].getsockname()[1]

    async def close(self) -> None:
        if self._server is not None:
            await aio.close_server(self._server, timeout_s=2.0)

    async def __aenter__(self) -> "ReplayServer":
        await self.start()
        return self

    async def __aexit__(self, *exc_info) -> None:
        await self.close()

    async def serve_forever(self) -> None:
        async with self:
            await asyncio.Future()

    def _http(self, connection, request):
        from http import HTTPStatus

        if request.path == "/health":
            body = json.dumps({"status": "ok", "replay": self.recording.name, "states": len(self.states)})
            response = connection.respond(HTTPStatus.OK, body + "\n")
            response.headers["Content-Type"] = "application/json"
            return response
        if request.path not in ("/twin", "/"):
            return connection.respond(HTTPStatus.NOT_FOUND, f"no such endpoint {request.path}; use /twin\n")
        return None

    async def _handle(self, ws) -> None:
        cameras: set[int] = set()
        out = _Output(ws)
        reader = asyncio.create_task(self._answer(ws, cameras, out))
        try:
            await out.send(self.hello)
            while True:
                await self._play(out, cameras)
                if not self.loop:
                    break
            await ws.close(1000, "replay finished")
        except Exception as exc:  # ConnectionClosed: the viewer went away, which is normal
            from websockets.exceptions import ConnectionClosed

            if not isinstance(exc, ConnectionClosed):
                raise
        finally:
            reader.cancel()

    async def _play(self, out: _Output, cameras: set[int]) -> None:
        if not self.states:
            return
        clock = asyncio.get_running_loop().time
        t0, start = self.states[0][0], clock()
        frames, f = self.video, 0
        for seq, (t_s, state) in enumerate(self.states, start=1):
            delay = start + (t_s - t0) / self.speed - clock()
            if delay > 0:
                await asyncio.sleep(delay)
            while f < len(frames) and frames[f][0] <= t_s:  # the frames captured up to this state
                if frames[f][1] in cameras:
                    await out.send_frame(frames[f][1], frames[f][2])
                f += 1
            await out.send_state({**state, "seq": seq})

    def _set_camera(self, cameras: set[int], msg: dict) -> str | None:
        ids = [c["id"] for c in self.hello.get("cameras", [])]
        camera = msg.get("camera")
        if not ids:
            return "this recording has no cameras"
        if camera is not None and camera not in ids:
            return f"unknown camera {camera!r}; cameras: {', '.join(ids)}"
        index = 0 if camera is None else ids.index(camera)
        (cameras.add if msg.get("enabled") is True else cameras.discard)(index)
        return None

    async def _answer(self, ws, cameras: set[int], out: _Output) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            async for raw in ws:
                try:
                    msg = compact.decode(raw) if isinstance(raw, bytes) and out.compact else json.loads(raw)
                except (TypeError, ValueError):  # CompactDecodeError is a ValueError
                    await out.send({"type": "error", "id": None, "code": "bad_json", "message": "not JSON"})
                    continue
                mid = msg.get("id") if isinstance(msg, dict) else None
                if isinstance(msg, dict) and msg.get("type") == "command" and msg.get("command") == "camera":
                    problem = self._set_camera(cameras, msg)
                    await out.send({"type": "ack", "id": mid, "command": "camera"} if problem is None else
                                   {"type": "error", "id": mid, "code": "rejected", "message": problem})
                elif isinstance(msg, dict) and msg.get("type") == "ping":
                    await out.send({"type": "pong", "id": mid, "client_t": msg.get("client_t"),
                                    "server_t": asyncio.get_running_loop().time()})
                else:
                    await out.send({"type": "error", "id": mid, "code": "rejected",
                                    "message": "this is a replay; commands are not accepted"})
        except ConnectionClosed:
            pass


class _Output:
    """One replay connection's encoding: JSON, or the compact one (twin/compact.py, twin/deltas.py)
    with its deltas and its video frames in parts, as the live server sends them."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.compact = ws.subprotocol == compact.SUBPROTOCOL
        self._deltas = DeltaEncoder() if self.compact else None
        self._frame_numbers: dict[int, int] = {}

    async def send(self, message: dict) -> None:
        await self.ws.send(compact.encode(message) if self.compact else json.dumps(message))

    async def send_state(self, state: dict) -> None:
        if self._deltas is None:
            await self.ws.send(json.dumps(state))
            return
        for message in self._deltas.messages(state):
            await self.ws.send(compact.encode(message))

    async def send_frame(self, camera: int, frame: bytes) -> None:
        if not self.compact:
            await self.ws.send(frame)
            return
        number = self._frame_numbers[camera] = self._frame_numbers.get(camera, 0) + 1
        for part in split_frame(frame, number, PART_BYTES):
            await self.ws.send(part)
