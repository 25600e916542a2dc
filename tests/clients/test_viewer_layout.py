"""What a person sees in the browser viewer: the 3D view fills the main area beside the panel
(all of it in ?mode=xr), camera tiles fill it in ?mode=camera and never cover the view, and every
object's label lies inside the view. Measured in headless Chromium at two window sizes.

The page is served by the fake twin (tests/twin_fake.py); the scene is given a hello and a state
with five instruments around the arm directly (``scene.configure`` / ``scene.update``), and
camera mode's tiles are built as app.js builds them, so the test measures the layout alone,
whatever the websocket is doing. Screenshots: artifacts/screenshots/layout-*.png (the ones in
docs/clients.md are the 1400x900 ones).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/twin_fake.py

from twin_fake import OBJECT, FakeTwinThread  # noqa: E402

from tests.web.viewer_helpers import CHROMEDRIVER, CHROMIUM, chromium_driver, wait_for  # noqa: E402

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]

SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"
SIZES = [(1400, 900), (1024, 700)]
# Instruments around the arm as the mock scene places them, two left of it as the camera looks.
POSITIONS_M = [(0.30, -0.12, 0.06), (-0.25, -0.35, 0.05), (-0.35, 0.05, 0.05), (0.0, -0.45, 0.05),
               (-0.1, 0.3, 0.05)]
TOLERANCE_PX = 1.5

MEASURE = """
const rect = (el) => { const r = el.getBoundingClientRect();
  return {left: r.left, top: r.top, right: r.right, bottom: r.bottom, width: r.width, height: r.height}; };
const v = window.grasplookViewer, s = v.scene;   // camera mode builds no scene
const none = {left: 0, top: 0, right: 0, bottom: 0, width: 0, height: 0};
const out = {main: rect(document.querySelector("main")), aside: rect(document.querySelector("aside")),
  grid: rect(document.getElementById("camera-grid")), canvas: s ? rect(s.renderer.domElement) : none,
  view: rect(document.getElementById("view")),
  tiles: [...document.querySelectorAll("#camera-grid .camera-tile")].map(rect), labels: [],
  window: {width: document.documentElement.clientWidth, height: document.documentElement.clientHeight,
           scrollWidth: document.documentElement.scrollWidth, scrollHeight: document.documentElement.scrollHeight}};
for (const [id, entry] of s ? s.objects : []) {
  const cam = s.camera, c = out.canvas;
  cam.updateMatrixWorld();
  // A label is a sprite anchored at its bottom-left corner and drawn whole (its dark box too):
  // its four corners in view space, projected to the page.
  const label = entry.label;
  label.updateMatrixWorld(true);
  const V = label.position.constructor;
  const p = label.getWorldPosition(new V()).applyMatrix4(cam.matrixWorldInverse);
  const size = label.getWorldScale(new V());
  const corners = [[0, 0], [size.x, 0], [0, size.y], [size.x, size.y]].map(([dx, dy]) => {
    const q = new V(p.x + dx, p.y + dy, p.z).applyMatrix4(cam.projectionMatrix);
    return [c.left + (q.x + 1) / 2 * c.width, c.top + (1 - q.y) / 2 * c.height];
  });
  const xs = corners.map((q) => q[0]), ys = corners.map((q) => q[1]);
  out.labels.push({id, left: Math.min(...xs), right: Math.max(...xs), top: Math.min(...ys), bottom: Math.max(...ys)});
}
return out;
"""

# The tiles app.js builds for ?mode=camera (figure.camera-tile: a frame and its caption).
TILES = """
const grid = document.getElementById("camera-grid");
const card = document.createElement("canvas");
card.width = 640; card.height = 480;
const ctx = card.getContext("2d");
ctx.fillStyle = "#2a6f97"; ctx.fillRect(0, 0, 640, 480); ctx.fillStyle = "#fff"; ctx.fillRect(280, 200, 80, 80);
const tiles = arguments[0].map((name) => {
  const tile = document.createElement("figure");
  tile.className = "camera-tile";
  const img = document.createElement("img");
  img.src = card.toDataURL("image/png");
  const caption = document.createElement("figcaption");
  caption.textContent = name;
  tile.append(img, caption);
  return tile;
});
grid.replaceChildren(...tiles);
grid.hidden = false;
"""


@pytest.fixture(scope="module")
def browser():
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        pytest.skip(f"needs {CHROMIUM} and {CHROMEDRIVER}: make system-deps (apt-get install chromium chromium-driver)")
    pytest.importorskip("selenium.webdriver", reason="needs selenium (pip install -e .[test])")
    profile = tempfile.mkdtemp(prefix="grasplook-chromium-")
    driver = chromium_driver(Path(profile), window_px=None)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def twin():
    with FakeTwinThread() as twin:
        app = twin.app
        live = app.state

        def state() -> dict:  # the same instruments, should the page's websocket deliver states too
            message = live()
            message["objects"] = objects()
            return message

        app.state = state
        yield twin


def objects() -> list[dict]:
    return [dict(OBJECT, id=7 + i, position=list(p)) for i, p in enumerate(POSITIONS_M)]


def open_page(browser, twin, mode: str, size: tuple[int, int]) -> dict:
    browser.set_window_size(*size)
    browser.get(f"http://127.0.0.1:{twin.port}/" + ("" if mode == "twin" else f"?mode={mode}"))
    if mode == "camera":
        # after the hello: app.js builds its own tiles for hello.cameras then, over these
        wait_for(browser, "!!(window.grasplookViewer && window.grasplookViewer.twin.hello)")
        browser.execute_script(TILES, ["Gripper camera", "Isometric view", "RealSense colour"])
        wait_for(browser, "[...document.querySelectorAll('.camera-tile img')].every((i) => i.naturalWidth === 640)")
    else:
        wait_for(browser, "!!(window.grasplookViewer && window.grasplookViewer.scene)")
        frames = browser.execute_script("return window.grasplookViewer.scene.framesRendered")
        browser.execute_script("const s = window.grasplookViewer.scene; s.configure(arguments[0]); "
                               "s.update(arguments[1]);", twin.app.hello(True), twin.app.state())
        wait_for(browser, f"window.grasplookViewer.scene.objects.size === {len(POSITIONS_M)}")
        wait_for(browser, f"window.grasplookViewer.scene.framesRendered > {frames}")  # drawn with the objects
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(SCREENSHOTS / f"layout-{mode}-{size[0]}x{size[1]}.png"))
    return browser.execute_script(MEASURE)


def inside(inner: dict, outer: dict) -> bool:
    return (inner["left"] >= outer["left"] - TOLERANCE_PX and inner["right"] <= outer["right"] + TOLERANCE_PX
            and inner["top"] >= outer["top"] - TOLERANCE_PX and inner["bottom"] <= outer["bottom"] + TOLERANCE_PX)


def overlap(a: dict, b: dict) -> bool:
    return (min(a["right"], b["right"]) - max(a["left"], b["left"]) > TOLERANCE_PX
            and min(a["bottom"], b["bottom"]) - max(a["top"], b["top"]) > TOLERANCE_PX)


def assert_fills(m: dict, what: str, right: float) -> None:
    """``what`` covers the main area from its left edge to ``right``, top to bottom."""
    box, main = m[what], m["main"]
    assert abs(box["left"] - main["left"]) <= TOLERANCE_PX and abs(box["right"] - right) <= TOLERANCE_PX, \
        f"{what} spans x {box['left']:.0f}..{box['right']:.0f}, the main area {main['left']:.0f}..{right:.0f}: {m}"
    assert abs(box["top"] - main["top"]) <= TOLERANCE_PX and abs(box["bottom"] - main["bottom"]) <= TOLERANCE_PX, \
        f"{what} spans y {box['top']:.0f}..{box['bottom']:.0f}, the main area {main['top']:.0f}..{main['bottom']:.0f}"


def assert_window_fits(m: dict) -> None:
    w = m["window"]
    assert w["scrollWidth"] <= w["width"] and w["scrollHeight"] <= w["height"], f"the page scrolls: {w}"
    assert abs(m["main"]["bottom"] - w["height"]) <= TOLERANCE_PX, f"main ends at {m['main']['bottom']}: {w}"


def assert_labels_inside(m: dict) -> None:
    assert len(m["labels"]) == len(POSITIONS_M)
    cut = [label for label in m["labels"] if not inside(label, m["canvas"])]
    assert not cut, f"labels cut at the view's edge {m['canvas']}: {cut}"


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_flat_view_fills_the_main_area(browser, twin, size):
    m = open_page(browser, twin, "twin", size)
    assert m["grid"]["width"] == 0, f"the empty camera grid takes {m['grid']['width']:.0f} px: {m}"
    assert_fills(m, "canvas", right=m["aside"]["left"])
    assert_window_fits(m)
    assert_labels_inside(m)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_xr_page_view_fills_the_whole_main_area(browser, twin, size):
    m = open_page(browser, twin, "xr", size)
    assert m["aside"]["width"] == 0
    assert_fills(m, "canvas", right=m["main"]["right"])
    assert_window_fits(m)
    assert_labels_inside(m)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_camera_mode_tiles_fill_the_main_area(browser, twin, size):
    m = open_page(browser, twin, "camera", size)
    assert_window_fits(m)
    assert m["canvas"]["width"] == 0 and m["view"]["width"] == 0, "camera mode shows the streams, not the 3D view"
    assert_fills(m, "grid", right=m["aside"]["left"])
    assert len(m["tiles"]) == 3
    for i, tile in enumerate(m["tiles"]):
        assert tile["width"] >= 300 and inside({**tile, "bottom": tile["top"]}, m["grid"]), (tile, m["grid"])
        assert not any(overlap(tile, other) for other in m["tiles"][i + 1:])
