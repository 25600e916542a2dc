"""The study's camera mode end to end: `grasplook serve --mock` with several video streams,
read by a raw websocket client (no GraspLook code on the client side but the byte layout
from docs/protocol.md), then the recorded streams served again by the replay.

Rates and sizes stay modest (320×240 at 4 fps) so that a loaded 2-core machine meets them.
"""

import asyncio
import json
import struct
import time
import urllib.request

import cv2
import numpy as np
import pytest
from websockets.asyncio.client import connect

from tests.e2e.daemon import start_daemon

pytestmark = pytest.mark.slow

FPS = 4.0
WINDOW_S = 5.0


def write_clip(path, frames: int = 10) -> str:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (320, 240))
    for k in range(frames):
        image = np.full((240, 320, 3), 60, np.uint8)
        image[:, 30 * k:30 * k + 30] = (0, 0, 255)
        writer.write(image)
    writer.release()
    return str(path)


def video_config(clip: str) -> str:
    common = f"width = 320, height = 240, fps = {FPS}, max_width_px = 320"
    return ("[" + ", ".join([
        f'{{id = "wrist", name = "Gripper camera", source = "mock:tool", {common}, record_rate_hz = 2.0}}',
        f'{{id = "isometric", name = "Isometric view", source = "mock:isometric", {common}}}',
        f'{{id = "clip", source = "file:{clip}", {common}}}',
        f'{{id = "unplugged", source = "uvc:/dev/video97", {common}}}',
    ]) + "]")


@pytest.fixture
def daemon(tmp_path):
    d = start_daemon(tmp_path, {"GRASPLOOK_VIDEO": video_config(write_clip(tmp_path / "clip.avi"))})
    yield d
    if d.process.poll() is None:
        d.process.kill()
        d.process.wait()


def parse(data: bytes) -> tuple[int, float, float, np.ndarray]:
    """The documented layout: <4sHdd header, then one JPEG."""
    magic, index, t_mono_s, t_wall_s = struct.unpack_from("<4sHdd", data)
    assert magic == b"GLV1"
    image = cv2.imdecode(np.frombuffer(data[22:], np.uint8), cv2.IMREAD_COLOR)
    assert image is not None, "the payload after the header is not a decodable JPEG"
    return index, t_mono_s, t_wall_s, image


async def receive_frames(ws, cameras: list[str], window_s: float) -> dict[int, list]:
    """Opt in to `cameras`, wait for a first frame of each, then collect for `window_s`."""
    for k, camera in enumerate(cameras):
        await ws.send(json.dumps({"type": "command", "command": "camera", "camera": camera, "enabled": True,
                                  "id": f"cam-{k}"}))
    frames: dict[int, list] = {}
    acks, started_s, latest_t = set(), None, 0.0
    async with asyncio.timeout(60):
        while started_s is None or time.monotonic() - started_s < window_s:
            raw = await ws.recv()
            if isinstance(raw, str):
                message = json.loads(raw)
                if message["type"] == "ack":
                    acks.add(message["id"])
                assert message["type"] != "error", message
                if message["type"] == "state":
                    latest_t = message["t"]
                continue
            index, t_mono_s, t_wall_s, image = parse(raw)
            if started_s is not None:
                frames.setdefault(index, []).append((t_mono_s, t_wall_s, image, latest_t))
            elif index not in frames:
                frames[index] = []  # first frame of this camera: counting starts when all have one
                if len(frames) == len(cameras):
                    started_s = time.monotonic()
    assert acks == {f"cam-{k}" for k in range(len(cameras))}
    return frames


async def test_two_cameras_a_file_and_a_missing_device(daemon):
    async with connect(daemon.twin_url, max_size=2**22) as ws:
        hello = json.loads(await ws.recv())
        cameras = hello["cameras"]
        assert [c["id"] for c in cameras] == ["wrist", "isometric", "clip", "unplugged"]
        assert cameras[0] == {"id": "wrist", "name": "Gripper camera", "width": 320, "height": 240, "fps": FPS,
                              "available": cameras[0]["available"], "reason": cameras[0]["reason"]}
        stalled_s = daemon.host_stall_s()
        frames = await receive_frames(ws, ["wrist", "isometric", "clip"], WINDOW_S)
        stalled_s = daemon.host_stall_s() - stalled_s  # time the host took from everyone meanwhile
    assert set(frames) == {0, 1, 2}
    for index, got in frames.items():
        # >= 80 % of the configured rate over the time the machine was running
        assert len(got) >= 0.8 * FPS * (WINDOW_S - stalled_s), (index, len(got), stalled_s)
        assert all(image.shape == (240, 320, 3) for _, _, image, _ in got)
        times = [t for t, _, _, _ in got]
        assert times == sorted(times)
        assert all(abs(t_wall - time.time()) < 30 for _, t_wall, _, _ in got)
        # capture times are on the server's monotonic clock, the clock of the states' `t`
        assert all(abs(state_t - t) < 5.0 for t, _, _, state_t in got if state_t)
        # the pictures change: the mock views carry their capture time, the clip moves its bar
        changed = sum(not np.array_equal(a[2], b[2]) for a, b in zip(got, got[1:]))
        assert changed >= len(got) // 2, (index, changed)
    bars = {int(np.argmax(image[120, :, 2])) // 30 for _, _, image, _ in frames[2]}
    assert len(bars) >= 5  # the file streams frame after frame (and loops)

    with urllib.request.urlopen(daemon.endpoints["health_url"], timeout=5) as response:
        video = {c["id"]: c for c in json.load(response)["video"]}
    assert video["wrist"]["available"] and video["clip"]["available"] and video["isometric"]["available"]
    unplugged = video["unplugged"]
    assert not unplugged["available"] and "uvc:/dev/video97: no such device" in unplugged["reason"]
    assert unplugged["failures"] >= 2  # retried with back-off
    assert video["wrist"]["frames"] >= 0.8 * FPS * (WINDOW_S - stalled_s)

    # A new client's hello tells it the same.
    async with connect(daemon.twin_url) as ws:
        late = {c["id"]: c for c in json.loads(await ws.recv())["cameras"]}
    assert not late["unplugged"]["available"] and "no such device" in late["unplugged"]["reason"]
    assert late["clip"]["available"] and late["clip"]["reason"] is None

    assert daemon.terminate() == 0

    # The wrist stream was recorded (2 Hz) and the replay serves it again.
    from grasplook.trials.reader import read_recording
    from grasplook.twin.replay import ReplayServer

    sessions = sorted((daemon.log_path.parent / "sessions").iterdir())
    recording = read_recording(sessions[-1])
    recorded = recording.channel("video/wrist")
    assert len(recorded) >= 4 and recorded[0][1]["format"] == "jpeg"
    async with ReplayServer(sessions[-1], port=0, speed=4.0) as server:
        async with connect(server.url) as ws:
            replay_hello = json.loads(await ws.recv())
            assert replay_hello["cameras"][0]["id"] == "wrist" and replay_hello["cameras"][0]["available"]
            await ws.send(json.dumps({"type": "command", "command": "camera", "enabled": True, "id": 1}))
            replayed = []
            async with asyncio.timeout(30):
                while len(replayed) < 3:
                    raw = await ws.recv()
                    if isinstance(raw, bytes):
                        replayed.append(parse(raw))
    assert {index for index, *_ in replayed} == {0}
