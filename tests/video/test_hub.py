"""grasplook.video.hub + worker: frames reach the loop with headers; a failing camera is reported,
retried with back-off and leaves the others streaming; nothing is encoded nobody wants; recording."""

from __future__ import annotations

import asyncio
import base64
import time

import cv2
import numpy as np
import pytest
from test_sources import write_video

from grasplook.video.errors import VideoSourceError
from grasplook.video.factory import SourceFactory
from grasplook.video.header import decode_frame
from grasplook.video.hub import VideoHub
from grasplook.video.settings import VideoSettings
from grasplook.video.sources import Capture, VideoSource, now_pair
from grasplook.video.worker import compressed_image
from tests.unstalled import Unstalled


async def _collect(hub: VideoHub, seconds: float, wanted=lambda index: True) -> list:
    frames: list = []
    hub.attach(asyncio.get_running_loop(), broadcast=lambda index, data: frames.append((index, data)), wanted=wanted)
    hub.start()
    try:
        await asyncio.sleep(seconds)
    finally:
        await asyncio.to_thread(hub.stop)
    return frames


async def test_file_streams_while_a_missing_device_is_reported_and_retried(tmp_path):
    clip = write_video(tmp_path / "clip.avi", frames=8, size=(320, 240))
    entries = (VideoSettings(id="clip", source=f"file:{clip}", fps=10.0, max_width_px=160),
               VideoSettings(id="gone", source="uvc:/dev/video97", fps=10.0))
    hub = VideoHub(entries, SourceFactory(entries))
    for worker in hub.workers:
        worker.backoff_initial_s = 0.1
    frames = await _collect(hub, 1.6)
    clip_frames = [decode_frame(data) for index, data in frames if index == 0]
    assert not [index for index, _ in frames if index != 0]
    assert len(clip_frames) >= 8, len(clip_frames)  # 10 fps for 1.6 s, with start-up
    images = [cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_COLOR) for f in clip_frames]
    assert all(image.shape == (120, 160, 3) for image in images)  # shrunk to max_width_px
    assert len({int(np.argmax(image[60, :, 1])) for image in images}) > 3  # the picture moves
    times = [f.header.capture_monotonic_s for f in clip_frames]
    assert times == sorted(times) and all(f.camera_index == 0 for f in clip_frames)
    assert abs(clip_frames[-1].header.capture_wall_s - time.time()) < 5.0
    clip, gone = hub.status()
    assert clip["available"] and clip["reason"] is None and clip["frames"] == len(clip_frames)
    assert (clip["width"], clip["height"]) == (160, 120)
    assert not gone["available"] and "uvc:/dev/video97: no such device" in gone["reason"]
    assert gone["failures"] >= 2  # retried: 0.1 s, 0.2 s, 0.4 s, ...
    assert hub.cameras()[1] == {"id": "gone", "name": "gone", "width": 1280, "height": 720, "fps": 10.0,
                                "available": False, "reason": gone["reason"]}


class _Flaky(VideoSource):
    """Delivers `good` frames, then fails as an unplugged camera would. Counts decoded reads."""

    description = "flaky"
    opened = 0
    decoded = 0

    def __init__(self, good: int) -> None:
        self.good = good

    def open(self) -> None:
        type(self).opened += 1

    def read(self, timeout_s: float, want: bool = True):
        time.sleep(0.02)
        if self.good <= 0:
            raise VideoSourceError("flaky: unplugged")
        self.good -= 1
        if not want:
            return Capture(*now_pair())
        type(self).decoded += 1
        return Capture(*now_pair(), image=np.zeros((8, 8, 3), np.uint8))


async def test_a_disconnect_is_reported_then_the_camera_comes_back():
    _Flaky.opened = 0
    entries = (VideoSettings(id="flaky", source="mock:tool", fps=50.0),)
    hub = VideoHub(entries, lambda entry, stop: _Flaky(5))
    hub.workers[0].backoff_initial_s = 0.05
    seen: list = []

    async def watch():
        while True:
            seen.append((hub.workers[0].available, hub.workers[0].reason))
            await asyncio.sleep(0.005)

    watcher = asyncio.create_task(watch())
    frames = await _collect(hub, 1.0)
    watcher.cancel()
    assert _Flaky.opened >= 3 and len(frames) >= 10
    assert (False, "flaky: unplugged") in seen and (True, None) in seen


async def test_nothing_is_decoded_or_sent_while_nobody_wants_it():
    _Flaky.decoded = 0
    entries = (VideoSettings(id="idle", source="mock:tool", fps=50.0),)
    hub = VideoHub(entries, lambda entry, stop: _Flaky(10_000))
    frames = await _collect(hub, 0.4, wanted=lambda index: False)
    assert frames == [] and _Flaky.decoded == 0
    assert hub.workers[0].available  # drained frames still show the camera alive


async def test_recording_at_its_own_rate_hands_over_the_jpeg():
    entries = (VideoSettings(id="rec", source="mock:tool", fps=50.0, record_rate_hz=5.0),)
    hub = VideoHub(entries, lambda entry, stop: _Flaky(10_000))
    written: list = []
    with Unstalled() as stalls:  # host stalls in this process (make test-stalls)
        started_s = time.monotonic()
        hub.set_recorder(lambda channel, t_s, jpeg: written.append((channel, t_s, jpeg)))
        frames = await _collect(hub, 1.0, wanted=lambda index: False)
        ran_s = time.monotonic() - started_s  # the 1 s and the stop, longer where a host stall came in them
    assert frames == []
    # 5 a second, plus the first frame and the one catch-up the schedule allows after each stall
    assert 3 <= len(written) <= 5 * ran_s + 2 + stalls.count, (len(written), ran_s, stalls.count)
    channel, t_s, jpeg = written[-1]
    # the finished JPEG as bytes: base64 and JSON happen in the video recorder's child
    assert channel == "video/rec" and isinstance(jpeg, bytes) and jpeg[:2] == b"\xff\xd8"
    assert started_s <= t_s <= time.monotonic()  # the capture time, on the monotonic clock


def test_compressed_image_is_the_foxglove_message():
    message = compressed_image("rec", 12.25, b"\xff\xd8xyz")
    assert set(message) == {"timestamp", "frame_id", "data", "format"}
    assert message["format"] == "jpeg" and message["frame_id"] == "rec"
    assert message["timestamp"] == {"sec": 12, "nsec": 250_000_000}
    assert base64.b64decode(message["data"]) == b"\xff\xd8xyz"


async def test_realsense_entries_share_the_perception_frames():
    entries = (VideoSettings(id="rs", source="realsense", fps=20.0),)
    problem = ["perception off"]
    factory = SourceFactory(entries, realsense_problem=lambda: problem[0])
    with pytest.raises(VideoSourceError, match="perception off"):
        factory(entries[0], None).open()
    problem[0] = None
    hub = VideoHub(entries, factory)
    loop_frames: list = []
    hub.attach(asyncio.get_running_loop(), broadcast=lambda i, d: loop_frames.append(d), wanted=lambda i: True)
    hub.start()
    try:
        for k in range(20):
            factory.offer(np.full((48, 64, 3), 10 * k, np.uint8), time.monotonic(), rgb=True)
            await asyncio.sleep(0.02)
    finally:
        await asyncio.to_thread(hub.stop)
    assert len(loop_frames) >= 4
    assert hub.status()[0]["width"] == 64
