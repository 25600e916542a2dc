"""`grasplook replay` in the compact encoding: the same states and video as its JSON, via TwinClient."""

import asyncio

import cv2
import numpy as np

from grasplook.trials.recorder import SessionRecorder
from grasplook.twin.client import TwinClient, TwinClientError
from grasplook.twin.messages import State
from grasplook.twin.replay import ReplayServer
from grasplook.video.worker import compressed_image


async def _all(url, encoding, camera):
    states, frames = [], []
    async with TwinClient(url, encoding=encoding) as twin:
        if camera:
            assert (await twin.camera(True, camera="isometric"))["type"] == "ack"
        async with asyncio.timeout(15):
            while True:
                try:
                    states.append(await twin.next_state())
                except TwinClientError:  # the replay finished and closed
                    break
                while twin._frames:
                    frames.append(twin._frames.popleft())
        return twin.encoding_used, states, frames


async def test_replay_sends_the_compact_encoding_to_a_client_that_asks(tmp_path):
    hello = {"type": "hello", "cameras": [{"id": "isometric", "name": "Iso", "width": 64, "height": 48, "fps": 5.0}]}
    jpegs = [cv2.imencode(".jpg", np.full((48, 64, 3), 20 * i, np.uint8))[1].tobytes() for i in range(4)]
    with SessionRecorder(tmp_path, session_id="c", metadata={"hello": hello}) as rec:
        for i in range(40):
            rec.write("robot", 1.0 + i * 0.02, {"q_rad": [0.01 * i] * 6, "tcp_pose": [0.1] * 6})
        for i, jpeg in enumerate(jpegs):
            rec.write("video/isometric", 1.2 + i * 0.1, compressed_image("isometric", 1.2 + i * 0.1, jpeg))
    async with ReplayServer(rec.session_dir, port=0, speed=2.0, rate_hz=50.0) as server:
        (plain_enc, plain, _), (packed_enc, packed, frames) = await asyncio.gather(
            _all(server.url, "json", False), _all(server.url, "msgpack", True))
    assert (plain_enc, packed_enc) == ("json", "msgpack")
    assert len(packed) == len(plain) > 30
    for a, b in zip(packed, plain):
        State.model_validate(a)
        assert a["seq"] == b["seq"] and a["t"] == b["t"]
        assert all(abs(x - y) <= 5.1e-5 for x, y in zip(a["robot"]["q"], b["robot"]["q"]))  # rounded to 1e-4
    assert [f.jpeg for f in frames] == jpegs[len(jpegs) - len(frames):] and frames
