"""The study's camera mode, `/?mode=camera`, in headless Chromium: the chosen video streams side
by side without the 3D scene, each with its age; against the fake twin and the real daemon
(`serve --mock` with two mock cameras and one camera that is not there).
Screenshots: artifacts/screenshots/camera-mode-*.png.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from twin_fake import FakeTwinThread, free_port
from viewer_helpers import wait_for

pytestmark = pytest.mark.browser
ROOT = Path(__file__).resolve().parents[2]
# The tiles at the conftest's smaller window change height by a few pixels as their captions
# change (seen at 960x600: 411 and 420 px): these tests compare a tile's pixels over time, at
# the size the camera mode was laid out for.
CAMERA_MODE_WINDOW_PX = (1280, 800)


def tile_image(browser, camera: str) -> np.ndarray:
    png = browser.find_element("css selector", f".camera-tile[data-camera={camera}] img").screenshot_as_png
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


def assert_streams_change(browser, cameras: list[str]) -> None:
    """Each tile's pixels differ between two moments a second apart (live, not a still)."""
    before = {c: tile_image(browser, c) for c in cameras}
    counts = browser.execute_script("return {...window.grasplookViewer.cameraFrames}")
    time.sleep(1.5)
    wait_for(browser, " && ".join(f"window.grasplookViewer.cameraFrames[{json.dumps(c)}] > {counts[c] + 2}"
                                  for c in cameras), 10)
    for camera in cameras:
        after = tile_image(browser, camera)
        assert after.shape == before[camera].shape
        changed = np.count_nonzero(np.abs(after.astype(int) - before[camera].astype(int)).max(axis=2) > 24)
        assert changed > 30, f"camera {camera}: the picture did not change ({changed} pixels)"


def test_camera_mode_on_the_fake_twin(browser, screenshot):
    browser.set_window_size(*CAMERA_MODE_WINDOW_PX)
    with FakeTwinThread() as twin:
        browser.get(f"http://127.0.0.1:{twin.port}/?mode=camera")
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'")
        assert wait_for(browser, "document.querySelectorAll('.camera-tile').length") == 2
        assert browser.execute_script("return window.grasplookViewer.scene") is None  # no 3D scene
        assert not browser.find_element("id", "view").is_displayed()
        wait_for(browser, "window.grasplookViewer.cameraFrames.wrist > 2 && "
                          "window.grasplookViewer.cameraFrames.isometric > 2")
        # the frame counters count frames received; an <img> between two frames (its new blob
        # still decoding, as a stall can catch it) has naturalWidth 0: wait for both drawn
        widths = wait_for(browser, "(() => { const w = [...document.querySelectorAll('.camera-tile img')]"
                                   ".map((img) => img.naturalWidth); return w.every((x) => x > 0) ? w : null; })()")
        assert widths == [640, 320]
        assert_streams_change(browser, ["wrist", "isometric"])
        ages = wait_for(browser, "Object.keys(window.grasplookViewer.cameraAges).length === 2 && "
                                 "window.grasplookViewer.cameraAges")
        assert all(-0.05 < age < 2.0 for age in ages.values()), ages
        assert browser.find_element("css selector", ".camera-tile[data-camera=wrist] .age").text.endswith("ms")
        screenshot("camera-mode-fake")

        # ?cameras= picks the streams.
        browser.get(f"http://127.0.0.1:{twin.port}/?mode=camera&cameras=isometric")
        wait_for(browser, "document.querySelectorAll('.camera-tile').length === 1")
        wait_for(browser, "window.grasplookViewer.cameraFrames.isometric > 2")
        assert "wrist" not in browser.execute_script("return window.grasplookViewer.cameraFrames")


@pytest.fixture
def daemon(tmp_path):
    port = free_port()
    ready = tmp_path / "ready.json"
    common = "width = 320, height = 240, fps = 5.0"
    video = ("[" + ", ".join([f'{{id = "wrist", name = "Gripper camera", source = "mock:tool", {common}}}',
                              f'{{id = "isometric", name = "Isometric view", source = "mock:isometric", {common}}}',
                              f'{{id = "unplugged", source = "uvc:/dev/video97", {common}}}']) + "]")
    env = dict(os.environ, GRASPLOOK_TWIN__PORT=str(port),
               GRASPLOOK_TWIN__ALLOWED_ORIGINS=f'["http://127.0.0.1:{port}"]',
               GRASPLOOK_HAPTIC__UDP_PORT="0", GRASPLOOK_HAPTIC__TCP_PORT="0",
               GRASPLOOK_ROBOT__RTDE_PORT="0", GRASPLOOK_ROBOT__SCRIPT_PORT="0",
               GRASPLOOK_ROBOT__DASHBOARD_PORT="0", GRASPLOOK_GRIPPER__PORT="0",
               GRASPLOOK_MOCK__CAMERA="false", GRASPLOOK_VIDEO=video,
               GRASPLOOK_RECORDING__DIRECTORY=str(tmp_path / "sessions"))
    log_path = tmp_path / "daemon.log"
    with log_path.open("w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "grasplook", "serve", "--mock", "--ready-file", str(ready)],
                                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while not (ready.exists() and ready.stat().st_size):
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"daemon did not become ready (rc {proc.poll()}):\n{log_path.read_text()[-3000:]}")
            time.sleep(0.2)
        yield {"url": f"http://127.0.0.1:{port}/", "log": log_path}
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


@pytest.mark.slow
def test_camera_mode_on_the_real_daemon_shows_two_live_streams(browser, screenshot, daemon):
    browser.set_window_size(*CAMERA_MODE_WINDOW_PX)
    browser.get(daemon["url"] + "?mode=camera")
    try:
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'", 20)
        assert wait_for(browser, "document.querySelectorAll('.camera-tile').length") == 3
        wait_for(browser, "window.grasplookViewer.cameraFrames.wrist > 3 && "
                          "window.grasplookViewer.cameraFrames.isometric > 3", 40)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\ndaemon log:\n{daemon['log'].read_text()[-3000:]}") from None
    assert browser.execute_script("return window.grasplookViewer.scene") is None
    reason = browser.find_element("css selector", ".camera-tile[data-camera=unplugged] .reason").text
    assert "unavailable" in reason and "no such device" in reason, reason
    assert_streams_change(browser, ["wrist", "isometric"])
    ages = browser.execute_script("return window.grasplookViewer.cameraAges")
    assert set(ages) >= {"wrist", "isometric"} and all(-0.05 < a < 3.0 for a in ages.values()), ages
    screenshot("camera-mode-daemon")
