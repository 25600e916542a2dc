"""The browser viewer on the compact encoding: the real TwinServer, headless Chromium.

The page asks for grasplook.msgpack, rebuilds whole states from deltas and objects messages
(grasplook/web/twin_codec.js), and shows a camera whose frames come in GLVP parts.
"""

from __future__ import annotations

import asyncio
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "web"))  # viewer_helpers, the browser fixture
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))           # twin_fake

from twin_fake import OBJECT, FakeTwinApp, FakeTwinThread, camera_image  # noqa: E402
from viewer_helpers import wait_for  # noqa: E402

from grasplook.config import SecuritySettings, TwinSettings  # noqa: E402
from grasplook.twin.server import TwinServer  # noqa: E402
from grasplook.video.header import FrameHeader, encode_frame  # noqa: E402
from grasplook.video.jpeg import encode_jpeg  # noqa: E402
from tests.web.conftest import browser  # noqa: E402,F401  (the fixture)

pytestmark = pytest.mark.browser


class ServerThread:
    """The real twin server (viewer files included) on its own loop, with the fake arm and a camera."""

    def __init__(self) -> None:
        self.app = FakeTwinApp()
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True, name="twin-compact")
        self.server: TwinServer | None = None
        self.tasks: list[asyncio.Task] = []

    def state(self) -> dict:
        state = self.app.state()
        state["objects"] = [dict(OBJECT, id=i, position=[0.3, -0.1 + 0.05 * i, 0.06]) for i in range(3)]
        return state

    async def _camera(self) -> None:
        while True:
            await asyncio.sleep(0.1)
            t_s = time.monotonic()
            jpeg = encode_jpeg(camera_image(t_s, 640, 480), max_width_px=None)
            assert self.server is not None
            self.server.broadcast_camera(0, encode_frame(FrameHeader(0, t_s, time.time()), jpeg))

    def __enter__(self) -> TwinServer:
        self.thread.start()

        async def start() -> TwinServer:
            server = TwinServer(TwinSettings(port=0), SecuritySettings(), hello=self.app.hello, state=self.state,
                                on_command=self.app.on_command, health=lambda: {"status": "ok"},
                                metrics=lambda: (b"", "text/plain"))
            server.camera_ids = ("wrist", "isometric")
            await server.start()
            self.server = server
            self.tasks = [asyncio.create_task(server.run_broadcast()), asyncio.create_task(self._camera())]
            return server

        return asyncio.run_coroutine_threadsafe(start(), self.loop).result(10)

    def __exit__(self, *exc: object) -> None:
        async def stop() -> None:
            for task in self.tasks:
                task.cancel()
            assert self.server is not None
            await self.server.close()

        asyncio.run_coroutine_threadsafe(stop(), self.loop).result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


def test_viewer_speaks_the_compact_encoding_and_shows_objects_and_the_camera(browser):  # noqa: F811
    with ServerThread() as server:
        browser.get(f"http://127.0.0.1:{server.port}/")
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'")
        assert browser.execute_script("return window.grasplookViewer.twin.encodingUsed") == "msgpack"
        wait_for(browser, "document.querySelectorAll('#objects li').length === 3")
        q = browser.execute_script("return window.grasplookViewer.twin.state.robot.q")
        assert len(q) == 6 and all(abs(v - round(v, 4)) < 1e-6 for v in q)  # rounded at the edge (float32)
        first = browser.execute_script("return window.grasplookViewer.twin.statesReceived")
        time.sleep(1.0)
        rate = browser.execute_script("return window.grasplookViewer.twin.statesReceived") - first
        assert rate >= 40, rate
        browser.find_element("id", "camera-enabled").click()
        wait_for(browser, "document.getElementById('camera').naturalWidth === 640")
        # the panel shows the stream's rate and age (the camera sends 10 fps)
        text = wait_for(browser, "(window.grasplookViewer.cameraRates.panel || 0) > 3 && "
                                 "document.getElementById('camera-age').textContent")
        assert text.endswith(" ms") and " fps · " in text, text
        (client,) = server.clients
        assert client.encoder is not None and client.frame_numbers[0] >= 1  # frames went out in GLVP parts


def test_viewer_falls_back_to_json_on_a_server_without_the_compact_encoding(browser):  # noqa: F811
    # A browser fails a handshake that offered a subprotocol the server does not answer with;
    # the page then connects again without it (grasplook/web/connection.js).
    with FakeTwinThread() as twin:
        browser.get(f"http://127.0.0.1:{twin.port}/")
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'")
        assert browser.execute_script("return window.grasplookViewer.twin.encodingUsed") == "json"
        wait_for(browser, "document.querySelectorAll('#objects li').length === 1")
