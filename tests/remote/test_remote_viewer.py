"""The browser viewer over WebRTC across the test network: headless Chromium in the operator's
namespace opens https://GATEWAY/?remote=1 (the gateway serves the viewer and takes its offer),
under `continental`; the arm is drawn, the banner shows the link's figures, and a camera opted in
to arrives over `camera` (GLVP parts, put back together by webrtc.js) and is shown; and the
WebXR page the same way (`?remote=1&mode=xr`, IWER's emulated Quest 3 as tests/web/test_xr.py):
the session draws, the joints follow the daemon's, the VR camera panel is fed over `camera`.

Root, Debian's chromium and chromium-driver; skipped with the reason elsewhere. About 30 s of a
browser drawing on the CPU: `make test-wan` runs it (WAN_PROFILES set), `make test` does not."""

import json
import os
import re
import shutil
import tempfile
import threading
from pathlib import Path

import pytest

from grasplook.config import Settings
from tests.net import netns
from tests.net.impairment import PROFILES
from tests.remote.cell import Cell
from tests.remote.measure_gateway import CAMERAS
from tests.web.viewer_helpers import (
    ARM_SHARE_MIN,
    CHROMEDRIVER,
    CHROMIUM,
    arm_share,
    chromium_driver,
    inject_iwer,
    wait_for,
)

SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"
pytestmark = [pytest.mark.slow, pytest.mark.browser, pytest.mark.timeout(150),
              pytest.mark.skipif("WAN_PROFILES" not in os.environ, reason="`make test-wan` runs it (WAN_PROFILES)"),
              pytest.mark.skipif(netns.available() is not None, reason=str(netns.available())),
              pytest.mark.skipif(not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()),
                                 reason=f"needs {CHROMIUM} and {CHROMEDRIVER} (make system-deps)")]


def chromium():
    profile = tempfile.mkdtemp(prefix="grasplook-remote-chromium-")
    driver = chromium_driver(Path(profile),
                             "--ignore-certificate-errors",  # the cell's self-signed certificate
                             # host candidates as addresses, not mDNS names (aiortc cannot resolve .local)
                             "--disable-features=WebRtcHideLocalIpsWithMdns")
    return driver, profile


def open_page(tmp_path, tag: str, query: str, steps) -> tuple[dict, str]:
    """The cell (viewers allowed, both mock cameras) under `continental`, Chromium in the operator's
    namespace at the gateway's *query* (IWER installed for ?mode=xr); *steps(driver, outcome)* does
    the rest. The outcome and the gateway's log; what went wrong is raised with that log."""
    with netns.TwoPlaces(PROFILES["continental"], tag=tag, seed=5) as net, \
            Cell(tmp_path, netns=net.cell, gateway_host=netns.CELL_IP,
                 extra_env={"GRASPLOOK_REMOTE__ALLOW_VIEWERS": "true", "GRASPLOOK_VIDEO": CAMERAS}) as cell:
        outcome, error = browse_in(net, cell.whip_url.removesuffix("/webrtc") + query, steps)
        gateway_log = cell.gateway_text()
    if error is not None:
        raise AssertionError(f"{query} over WebRTC failed; gateway log:\n{gateway_log[-3000:]}") from error
    return outcome, gateway_log


def browse_in(net, page: str, steps) -> tuple[dict, BaseException | None]:
    outcome: dict = {}

    def browse():  # chromedriver and Chromium start inside the operator's namespace
        try:
            with netns.inside(net.operator):
                driver, profile = chromium()
            try:
                driver.set_page_load_timeout(30)
                if "mode=xr" in page:
                    inject_iwer(driver)
                driver.get(page)
                steps(driver, outcome)
            finally:
                driver.quit()
                shutil.rmtree(profile, ignore_errors=True)
        except BaseException as exc:  # re-raised in the test
            outcome["error"] = exc

    thread = threading.Thread(target=browse, name="remote-viewer")
    thread.start()
    thread.join(120)
    return outcome, outcome.pop("error", None)


def test_the_webxr_page_over_webrtc_under_continental(tmp_path):
    def steps(driver, outcome):
        wait_for(driver, "window.grasplookViewer && window.grasplookViewer.twin.status === 'connected'", 30)
        wait_for(driver, "window.grasplookViewer.xr && !document.getElementById('enter-vr').disabled", 30)
        driver.find_element("id", "enter-vr").click()
        wait_for(driver, "window.grasplookViewer.xr.presenting && window.grasplookViewer.xr.xrFrames > 10", 30)
        outcome["joint_error_m"] = driver.execute_script("""
            const v = window.grasplookViewer, s = v.scene, q = v.twin.state.robot.q;
            s.update({...v.twin.state, robot: {...v.twin.state.robot, q}});
            const want = v.fk.linkFrames(v.twin.hello.kinematics, q).map(v.fk.positionOf);
            return Math.max(...s.jointMeshes.slice(1).map((m, i) => {
                const got = v.xr.baseOf(m); return Math.hypot(...got.map((g, k) => g - want[i + 1][k])); }));""")
        wait_for(driver, "window.grasplookViewer.xr.panel.updates >= 3", 40)  # frames over `camera`
        outcome["banner"] = driver.execute_script("return document.getElementById('link-banner').textContent")

    outcome, gateway_log = open_page(tmp_path, "wxr", "/?remote=1&mode=xr", steps)
    assert outcome["joint_error_m"] < 2e-3, outcome
    assert "WebRTC · RTT" in outcome["banner"] and "connected as viewer" in gateway_log


def test_the_viewer_over_webrtc_under_continental(tmp_path):
    p = PROFILES["continental"]

    def steps(driver, outcome):
        wait_for(driver, "window.grasplookViewer && window.grasplookViewer.twin.status === 'connected'", 30)
        wait_for(driver, "window.grasplookViewer.sceneError === null && "
                         "window.grasplookViewer.scene.lastJointPositions.length === 7", 30)
        wait_for(driver, "window.grasplookViewer.twin.statesReceived > 50", 20)
        wait_for(driver, "/RTT [0-9]/.test((document.getElementById('link-banner') || {}).textContent)", 20)
        # the banner and the link it shows, read at one instant (the transport keeps it)
        outcome["banner"], link = driver.execute_script(
            "return [document.getElementById('link-banner').textContent,"
            " JSON.stringify(window.grasplookViewer.twin._ws.link)]")
        outcome["link"] = json.loads(link)
        outcome["states"] = driver.execute_script("return window.grasplookViewer.twin.statesReceived")
        driver.execute_script("document.getElementById('camera-enabled').click()")  # the panel's camera
        wait_for(driver, "document.getElementById('camera').naturalWidth === 640", 30)
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        shot = SCREENSHOTS / "remote-viewer-continental.png"
        driver.save_screenshot(str(shot))
        outcome["arm_share"] = arm_share(shot)

    outcome, gateway_log = open_page(tmp_path, "wview", "/?remote=1", steps)
    assert outcome["states"] > 20
    assert outcome["arm_share"] > ARM_SHARE_MIN, "the arm is not drawn"
    # The banner shows the link's figures, as state.link has them: the round trip never below the
    # path's (above it by the browser's own time too: headless Chromium draws the scene on the CPU
    # here, and echoes the gateway's pings between frames), "link degraded" exactly when it is.
    match = re.fullmatch(r"(link degraded · )?WebRTC · RTT ([0-9.]+) ms · loss (–|[0-9.]+ %) · (–|[0-9]+ kbit/s)",
                         outcome["banner"])
    assert match is not None, outcome["banner"]
    rtt_ms = float(match.group(2))
    assert rtt_ms >= p.rtt_s * 1e3 - 2 * p.rtt_jitter_s * 1e3, outcome["banner"]
    link = outcome["link"]
    assert link["loss"] is None and match.group(3) == "–"  # a viewer sends no haptic packets to count
    assert bool(match.group(1)) == link["degraded"] == (link["rtt_ms"] > Settings().remote.degraded_rtt_ms)
    assert "connected as viewer" in gateway_log
    print(f"the viewer's banner under continental: {outcome['banner']!r}")
