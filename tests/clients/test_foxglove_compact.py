"""The Foxglove bridge follows the compact encoding: whole states, objects included, from deltas."""

import asyncio

import pytest

from grasplook.twin.messages import State
from tests.twin.test_server_compact import MovingScene, make_server

pytest.importorskip("foxglove", reason="needs foxglove-sdk (pip install -e .[foxglove])")


async def test_the_bridge_reads_the_compact_twin_and_publishes_whole_states():
    from grasplook.integrations.foxglove_bridge import FoxgloveBridge

    server = make_server(MovingScene())
    await server.start()
    broadcast = asyncio.create_task(server.run_broadcast())
    bridge = FoxgloveBridge(f"ws://127.0.0.1:{server.port}/twin", port=0)
    published: list[dict] = []
    bridge.publish_state = lambda state, hello: published.append(state)  # type: ignore[method-assign]
    task = asyncio.create_task(bridge.run())
    try:
        async with asyncio.timeout(10):
            while len(published) < 60:
                await asyncio.sleep(0.05)
        (client,) = server.clients
        assert client.encoder is not None  # the bridge asked for grasplook.msgpack and got it
        for state in published[-10:]:
            State.model_validate(state)
            assert [o["id"] for o in state["objects"]] == list(range(9))
    finally:
        task.cancel()
        await asyncio.wait({task}, timeout=10.0)
        broadcast.cancel()
        await server.close()
