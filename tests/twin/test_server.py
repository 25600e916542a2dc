"""The twin server in-process with stand-in callbacks, over loopback."""

import asyncio
import json
import time

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from grasplook.config import SecuritySettings, TwinSettings
from grasplook.twin.server import TwinServer


class Recorder:
    def __init__(self):
        self.commands = []

    def __call__(self, message):
        self.commands.append(message)
        if message.command == "set_scale" and message.value == 4:
            return "scale 4 refused for the test"
        return None


def make_server(token="", padding=0, **twin):
    commands = Recorder()
    server = TwinServer(
        TwinSettings(port=0, **twin), SecuritySettings(control_token=token),
        hello=lambda authorized: {"type": "hello", "control": {"authorized": authorized}},
        state=lambda: {"type": "state", "t": time.monotonic(), "pad": "x" * padding},
        on_command=commands, health=lambda: {"status": "ok"}, metrics=lambda: (b"m 1\n", "text/plain"))
    return server, commands


async def recv_type(ws, kind, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        message = json.loads(await asyncio.wait_for(ws.recv(), timeout))
        if message["type"] == kind:
            return message
    raise AssertionError(f"no {kind} within {timeout} s")


async def test_hello_then_states_with_consecutive_seq():
    server, _ = make_server(rate_hz=50)
    await server.start()
    task = asyncio.create_task(server.run_broadcast())
    try:
        async with connect(f"ws://127.0.0.1:{server.port}/twin") as ws:
            hello = json.loads(await ws.recv())
            assert hello["type"] == "hello" and hello["control"]["authorized"] is True
            seqs = [json.loads(await ws.recv())["seq"] for _ in range(20)]
            assert seqs == list(range(seqs[0], seqs[0] + 20))
    finally:
        task.cancel()
        await server.close()


async def test_read_only_without_token_and_control_with_it():
    server, commands = make_server(token="s3cret")
    await server.start()
    try:
        async with connect(f"ws://127.0.0.1:{server.port}/twin") as ws:
            assert json.loads(await ws.recv())["control"]["authorized"] is False
            await ws.send(json.dumps({"type": "command", "command": "set_scale", "value": 2, "id": 1}))
            reply = await recv_type(ws, "error")
            assert reply["code"] == "unauthorized" and reply["id"] == 1
            await ws.send(json.dumps({"type": "command", "command": "stop", "id": 2}))
            assert (await recv_type(ws, "ack"))["id"] == 2  # anyone may stop
            await ws.send(json.dumps({"type": "auth", "token": "wrong"}))
            assert (await recv_type(ws, "error"))["code"] == "unauthorized"
            await ws.send(json.dumps({"type": "auth", "token": "s3cret", "id": "a"}))
            assert (await recv_type(ws, "ack"))["id"] == "a"
            await ws.send(json.dumps({"type": "command", "command": "set_scale", "value": 2, "id": 3}))
            assert (await recv_type(ws, "ack"))["id"] == 3
            await ws.send(json.dumps({"type": "command", "command": "set_scale", "value": 4, "id": 4}))
            rejected = await recv_type(ws, "error")
            assert rejected["code"] == "rejected" and "refused" in rejected["message"]
        assert [c.command for c in commands.commands] == ["stop", "set_scale", "set_scale"]
    finally:
        await server.close()


async def test_bad_messages_answered_and_connection_survives():
    server, commands = make_server()
    await server.start()
    try:
        async with connect(f"ws://127.0.0.1:{server.port}/twin") as ws:
            await ws.recv()
            for text in ("{", "[]", '{"type": "command", "command": "self_destruct"}'):
                await ws.send(text)
                assert (await recv_type(ws, "error"))["code"] in ("bad_json", "bad_message", "unknown_command")
            await ws.send(json.dumps({"type": "ping", "client_t": 12.5, "id": 9}))
            pong = await recv_type(ws, "pong")
            assert pong["client_t"] == 12.5 and pong["id"] == 9
        assert commands.commands == []
        assert server.counters["bad_json"] == 1 and server.counters["unknown_command"] == 1
    finally:
        await server.close()


async def test_flooding_client_is_rate_limited():
    server, commands = make_server(command_rate_hz=10)
    await server.start()
    try:
        # close_timeout: this client leaves the rate-limit errors unread, and a client whose receive
        # queue is full reads no more, the close frame included: its close would wait the default 10 s
        async with connect(f"ws://127.0.0.1:{server.port}/twin", close_timeout=0.5) as ws:
            await ws.recv()
            for i in range(40):
                await ws.send(json.dumps({"type": "command", "command": "set_scale", "value": 2, "id": i}))
            replies = [json.loads(await asyncio.wait_for(ws.recv(), 2)) for _ in range(server.settings.queue_size)]
            await asyncio.sleep(0.2)
        assert len(commands.commands) <= 13  # the burst of 10 plus what refilled in the meantime
        assert server.counters["rate_limited"] >= 27
        assert replies
    finally:
        await server.close()


async def test_oversized_frame_closes_that_client_only():
    server, _ = make_server(max_message_bytes=1024)
    await server.start()
    task = asyncio.create_task(server.run_broadcast())
    try:
        async with connect(f"ws://127.0.0.1:{server.port}/twin") as good, \
                connect(f"ws://127.0.0.1:{server.port}/twin") as bad:
            await good.recv()
            await bad.recv()
            await bad.send("x" * 5000)
            with pytest.raises(ConnectionClosed):
                for _ in range(100):
                    await asyncio.wait_for(bad.recv(), 2)
            assert bad.close_code == 1009
            assert json.loads(await asyncio.wait_for(good.recv(), 2))["type"] == "state"
    finally:
        task.cancel()
        await server.close()


async def test_slow_client_drops_frames_and_does_not_grow():
    server, _ = make_server(rate_hz=200, queue_size=2, padding=20000)
    await server.start()
    try:
        async with connect(f"ws://127.0.0.1:{server.port}/twin", max_queue=1, close_timeout=0.5) as ws:
            await ws.recv()
            for _ in range(3000):
                server.broadcast_state()  # as fast as possible, the client is not reading
                await asyncio.sleep(0)
            client = next(iter(server.clients))
            assert len(client.states) <= 2
            assert client.stats.dropped > 0
    finally:
        await server.close()


async def test_http_endpoints_and_too_many_clients():
    server, _ = make_server(max_clients=1)
    await server.start()
    try:
        reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
        writer.write(b"GET /health HTTP/1.1\r\nHost: x\r\n\r\n")
        data = await asyncio.wait_for(reader.read(65536), 2)
        assert b"200 OK" in data and b'{"status": "ok"}' in data and b"application/json" in data
        writer.close()
        async with connect(f"ws://127.0.0.1:{server.port}/twin") as ws:
            await ws.recv()
            with pytest.raises(Exception, match="503"):
                async with connect(f"ws://127.0.0.1:{server.port}/twin"):
                    pass
    finally:
        await server.close()


async def test_disallowed_origin_refused():
    server, _ = make_server()
    await server.start()
    try:
        with pytest.raises(Exception, match="403"):
            async with connect(f"ws://127.0.0.1:{server.port}/twin", origin="http://evil.example"):
                pass
        async with connect(f"ws://127.0.0.1:{server.port}/twin", origin="http://127.0.0.1:8765") as ws:
            assert json.loads(await ws.recv())["type"] == "hello"
    finally:
        await server.close()


async def test_same_origin_browser_allowed_on_any_port():
    server, _ = make_server(allowed_origins=())
    await server.start()
    try:
        async with connect(f"ws://127.0.0.1:{server.port}/twin", origin=f"http://127.0.0.1:{server.port}") as ws:
            assert json.loads(await ws.recv())["type"] == "hello"
        with pytest.raises(Exception, match="403"):
            async with connect(f"ws://127.0.0.1:{server.port}/twin", origin="http://127.0.0.1:1"):
                pass
    finally:
        await server.close()


async def test_static_files_are_an_allow_list():
    server, _ = make_server()
    await server.start()
    try:
        for path, status in (("/", b"200 OK"), ("/app.js", b"200 OK"), ("/__init__.py", b"404"),
                             ("/../config.py", b"404")):
            reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
            writer.write(f"GET {path} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
            data = await asyncio.wait_for(reader.read(1 << 20), 2)
            writer.close()
            assert status in data.split(b"\r\n", 1)[0], (path, data[:80])
    finally:
        await server.close()
