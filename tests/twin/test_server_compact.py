"""The compact encoding end to end: the twin server, a JSON and a msgpack client side by side."""

import asyncio
import json
import time

import msgpack
from websockets.asyncio.client import connect

from grasplook.config import SecuritySettings, TwinSettings
from grasplook.twin import compact
from grasplook.twin.client import TwinClient
from grasplook.twin.messages import State
from grasplook.twin.server import TwinServer
from tests.twin.test_compact import _object, _state, assert_same_within_rounding


class MovingScene:
    """A robot that moves and nine tracks, each seen again about three times a second."""

    def __init__(self):
        self.commands = []

    def state(self):
        t = time.monotonic()
        objects = [_object(k, t, seen_t=t - ((t + 0.04 * k) % 0.38), x=0.3 + 0.01 * (t % 1.0)) for k in range(9)]
        return _state(0, t, q0=0.2 * (t % 3.0), objects=objects, engaged=True)

    def on_command(self, message):
        self.commands.append(message.command)


def make_server(scene):
    return TwinServer(
        TwinSettings(port=0, rate_hz=50), SecuritySettings(),
        hello=lambda authorized: {"type": "hello", "control": {"authorized": authorized}},
        state=scene.state, on_command=scene.on_command, health=lambda: {"status": "ok"},
        metrics=lambda: (b"", "text/plain"))


async def test_json_and_msgpack_clients_see_the_same_states_and_msgpack_is_a_fraction_of_the_bytes():
    scene = MovingScene()
    server = make_server(scene)
    await server.start()
    task = asyncio.create_task(server.run_broadcast())
    url = f"ws://127.0.0.1:{server.port}/twin"
    try:
        async with TwinClient(url) as plain, TwinClient(url, encoding="msgpack") as packed:
            assert plain.encoding_used == "json" and packed.encoding_used == "msgpack"
            first = await packed.next_state()
            plain.drain_states()
            json_start, compact_start = plain.twin_bytes, packed.twin_bytes
            by_seq = {}
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:  # a second and a half: a full table and deltas
                state = await plain.next_state()
                by_seq[state["seq"]] = state
            json_bytes, compact_bytes = plain.twin_bytes - json_start, packed.twin_bytes - compact_start
            compared = 0
            last = max(by_seq)
            for _ in range(500):  # bounded: the msgpack client's states up to the last JSON one
                state = await packed.next_state()
                if state["seq"] >= last:
                    break
                if state["seq"] in by_seq:
                    assert_same_within_rounding(state, by_seq[state["seq"]])
                    State.model_validate(state)
                    compared += 1
            assert first["robot"]["mode"] == "RUNNING"
            assert compared >= 50, compared
            assert packed.dropped_states == 0 and plain.dropped_states == 0
            assert compact_bytes < json_bytes / 5, (compact_bytes, json_bytes)
    finally:
        task.cancel()
        await server.close()


async def test_no_subprotocol_or_an_unknown_one_is_json_and_compact_clients_may_send_either_form():
    scene = MovingScene()
    server = make_server(scene)
    await server.start()
    try:
        url = f"ws://127.0.0.1:{server.port}/twin"
        async with connect(url, subprotocols=["chat.v9"]) as ws:
            assert ws.subprotocol is None
            assert json.loads(await ws.recv())["type"] == "hello"
        async with connect(url, subprotocols=["chat.v9", compact.SUBPROTOCOL]) as ws:
            assert ws.subprotocol == compact.SUBPROTOCOL
            hello = await ws.recv()
            assert isinstance(hello, bytes) and compact.decode(hello)["type"] == "hello"
            await ws.send(json.dumps({"type": "command", "command": "stop", "id": 1}))
            assert compact.decode(await ws.recv()) == {"type": "ack", "id": 1, "command": "stop"}
            await ws.send(compact.encode({"type": "command", "command": "engage", "id": 2}))
            assert compact.decode(await ws.recv()) == {"type": "ack", "id": 2, "command": "engage"}
            await ws.send(msgpack.packb([1, 2]))
            error = compact.decode(await ws.recv())
            assert error["type"] == "error" and error["code"] == "bad_message" and "map" in error["message"]
        assert scene.commands == ["stop", "engage"]
    finally:
        await server.close()
