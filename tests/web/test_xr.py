"""The VR view on the real daemon (`serve --mock`), in headless Chromium with IWER's emulated
Meta Quest 3 injected before the page loads (tests/web/vendor/iwer.min.js, forceInstall).
Screenshots (both eyes): artifacts/screenshots/xr-*.png, copied to docs/xr-*.png by hand."""

from __future__ import annotations

import json
import math
import time

import pytest
from test_viewer_daemon import run_daemon
from viewer_helpers import inject_iwer, wait_for

from tests.e2e.daemon import disengages_in, stopped_by

pytestmark = [pytest.mark.browser, pytest.mark.slow]
TOKEN = "xr-test-token"


@pytest.fixture(scope="module")
def xr_daemon(tmp_path_factory):  # one daemon for the module's tests: a start costs ~10 s here
    yield from run_daemon(tmp_path_factory.mktemp("xr"), GRASPLOOK_SECURITY__CONTROL_TOKEN=TOKEN,
                          GRASPLOOK_MAPPING__SCALE="2",
                          # SwiftShader draws both eyes at a few Hz on a loaded CI machine: a longer stale limit
                          GRASPLOOK_HAPTIC__STALE_S="0.5")


def _tcp(browser):
    return browser.execute_script("return window.grasplookViewer.twin.state.robot.tcp.slice(0, 3)")


def _squeeze(browser, value: float) -> None:
    browser.execute_script(f"window.xrDevice.controllers.right.updateButtonValue('squeeze', {value});")


def _engage(browser, daemon, tries: int = 5) -> None:
    """Release, squeeze and wait for the daemon to engage; where a host stall disengaged it
    first (make test-stalls: before this poll saw it engaged), release and squeeze again, as an
    operator would. Any other failure to engage fails the test."""
    for _ in range(tries):
        stalls_before = disengages_in(daemon["log"].read_text(errors="replace")).count("host_stall")
        _squeeze(browser, 0)
        time.sleep(0.3)
        _squeeze(browser, 1)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if browser.execute_script("return window.grasplookViewer.twin.state.teleop.engaged") is True:
                return
            if disengages_in(daemon["log"].read_text(errors="replace")).count("host_stall") > stalls_before:
                break  # a stall disengaged it: press again
            time.sleep(0.1)
        else:
            break
    raise AssertionError(browser.execute_script(
        "const x = window.grasplookViewer.xr; return JSON.stringify([x.lastError, x.lastFeedback, x.sent, "
        "x.drive, window.grasplookViewer.twin.state.teleop, x.controllerBase])"))


# ~45 s here with the daemon's start (perception, cameras) and SwiftShader drawing both eyes;
# host stalls (make test-stalls) stretch every wait in it (75-100 s measured under the emulator).
@pytest.mark.timeout(240)
def test_vr_session_on_the_real_daemon(browser, screenshot, xr_daemon):
    daemon = xr_daemon
    inject_iwer(browser)
    origin = daemon["twin_url"].replace("ws://", "http://").removesuffix("/twin")
    browser.get(origin + "/")
    wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'", 20)
    wait_for(browser, "window.grasplookViewer.xr && !document.getElementById('enter-vr').disabled", 20)
    flat = browser.execute_script("const s = window.grasplookViewer.scene; "
                                  "return [s.camera.position.toArray(), s.camera.quaternion.toArray(), "
                                  "s.controls.target.toArray()]")

    # The session starts from the button; the XR loop draws.
    browser.find_element("id", "enter-vr").click()
    wait_for(browser, "window.grasplookViewer.xr.presenting && window.grasplookViewer.xr.xrFrames > 10", 20)

    # The joints in the XR scene (world positions, brought back to the base frame) follow the daemon's q.
    err = browser.execute_script("""
        const v = window.grasplookViewer, s = v.scene, q = v.twin.state.robot.q;
        s.update({...v.twin.state, robot: {...v.twin.state.robot, q}});
        const want = v.fk.linkFrames(v.twin.hello.kinematics, q).map(v.fk.positionOf);
        return Math.max(...s.jointMeshes.slice(1).map((m, i) => {
            const got = v.xr.baseOf(m); return Math.hypot(...got.map((g, k) => g - want[i + 1][k])); }));""")
    assert err < 2e-3, err
    in_xr = browser.execute_script("const m = window.grasplookViewer.scene.world.matrix.elements; return m[6];")
    assert in_xr == pytest.approx(-1.0), "the base frame is not turned to WebXR's Y-up in VR"

    # Camera panel: the VR view opts in itself; the panel's texture is redrawn from the binary frames.
    wait_for(browser, "window.grasplookViewer.xr.panel.updates >= 3", 30)

    # An instrument's model stands at its base-frame position (perception of the mock camera).
    perception = wait_for(browser, "window.grasplookViewer.twin.state.perception")
    if perception.get("enabled"):
        far = browser.execute_script("""
            const v = window.grasplookViewer, objs = v.twin.state.objects;
            if (!objs.length || !v.scene.objects.has(objs[0].id)) return null;
            const got = v.xr.baseOf(v.scene.objects.get(objs[0].id).group.children[0]);
            return Math.hypot(...got.map((g, k) => g - objs[0].position[k]));""")
        deadline = time.monotonic() + 30
        while far is None and time.monotonic() < deadline:
            time.sleep(0.3)
            far = browser.execute_script("""
                const v = window.grasplookViewer, objs = v.twin.state.objects;
                if (!objs.length || !v.scene.objects.has(objs[0].id)) return null;
                const got = v.xr.baseOf(v.scene.objects.get(objs[0].id).group.children[0]);
                return Math.hypot(...got.map((g, k) => g - objs[0].position[k]));""")
        assert far is not None, "perception is on but no instrument model appeared in 30 s"
        assert far < 0.01, far
    # Look down at the arm for the screenshot (both eyes side by side), then straight ahead again.
    browser.execute_script("try { window.xrDevice.quaternion.set(-0.42, 0, 0, 0.907); } catch (e) {}")
    time.sleep(1.5)
    screenshot("xr-both-eyes")
    browser.execute_script("try { window.xrDevice.quaternion.set(0, 0, 0, 1); } catch (e) {}")

    # Without the token nothing moves: select_input is refused, xr_input too.
    reply = browser.execute_script("return await window.grasplookViewer.xr.setDrive(true, '')")
    assert reply["code"] == "unauthorized", reply
    tcp0 = _tcp(browser)
    browser.execute_script("window.grasplookViewer.xr.drive = true;")  # stream anyway
    _squeeze(browser, 0)
    time.sleep(0.3)
    _squeeze(browser, 1)
    wait_for(browser, "(window.grasplookViewer.xr.lastError || {}).code === 'unauthorized'", 5)
    browser.execute_script("window.xrDevice.controllers.right.position.y += 0.05;")
    time.sleep(1.0)
    assert math.dist(_tcp(browser), tcp0) < 1e-3
    assert browser.execute_script("return window.grasplookViewer.twin.state.teleop.engaged") is False
    browser.execute_script("window.grasplookViewer.xr.drive = false;")
    _squeeze(browser, 0)

    # With it: select the controller, squeeze after a release, move 5 cm up -> the tool moves 5 cm x scale.
    reply = browser.execute_script(f"return await window.grasplookViewer.xr.setDrive(true, '{TOKEN}')")
    assert reply["type"] == "ack", reply

    def stopped_by_the_machine() -> bool:
        # a host stall, or SwiftShader's few frames a second on a loaded CI machine going
        # silent for longer than the stale limit: an operator squeezes again
        return stopped_by(daemon["log"].read_text(errors="replace"), ("host_stall", "haptic_stale"))

    # The operator's hand moves in strokes of 5 cm, up then down; a stroke that ran engaged from
    # start to end must move the tool 10 cm (x scale 2) along base z, within 5 mm, and no
    # sideways. At the emulator's default severity a stall comes every 2 s or so and can cut a
    # stroke short: press again and make the next stroke, as an operator would (bounded).
    # Up from below the middle of the first stroke's span, down from above it: strokes cut short
    # do not walk the tool out to the workspace's edge, where a whole one could not be made.
    strokes: list[list[float]] = []
    tries: list[str] = []  # each stroke's direction, travel and end, for the failure message
    middle_z = _tcp(browser)[2] + 0.05
    for _ in range(12):
        if not browser.execute_script("return window.grasplookViewer.twin.state.teleop.engaged"):
            _engage(browser, daemon)
        time.sleep(0.5)
        disengaged_before = len(disengages_in(daemon["log"].read_text(errors="replace")))
        start = _tcp(browser)
        up = 1.0 if start[2] < middle_z else -1.0
        browser.execute_script(f"window.xrDevice.controllers.right.position.y += {0.05 * up};")  # WebXR up = base +z
        deadline = time.monotonic() + 10
        moved = [0.0, 0.0, 0.0]
        while time.monotonic() < deadline:
            time.sleep(0.3)
            moved = [a - b for a, b in zip(_tcp(browser), start)]
            if abs(moved[2] - 0.10 * up) < 0.005:
                break
            if not browser.execute_script("return window.grasplookViewer.twin.state.teleop.engaged"):
                break
        reached = abs(moved[2] - 0.10 * up) < 0.005
        time.sleep(0.3)  # settled; and a stall that froze the page just now shows in the log by then
        moved = [a - b for a, b in zip(_tcp(browser), start)]  # where the stroke ended, not where a poll met it
        still = browser.execute_script("return window.grasplookViewer.twin.state.teleop.engaged")
        teleop = browser.execute_script("return window.grasplookViewer.twin.state.teleop")
        tries.append(f"{'up' if up > 0 else 'down'} from z {start[2]:.3f}: {moved[2]:+.3f} m, "
                     f"engaged {still}, limit {teleop.get('limit')}")
        if reached:
            # A whole stroke: a disengage stops the arm short and nothing engages again within a
            # stroke, so the tool got there engaged; a stall after it does not undo it.
            strokes.append([m * up for m in moved])
            break
        named_by = time.monotonic() + 2.0  # a stale disengage is named up to 0.3 s after it
        while not still and time.monotonic() < named_by and \
                len(disengages_in(daemon["log"].read_text(errors="replace"))) == disengaged_before:
            time.sleep(0.1)
        if not stopped_by_the_machine():
            break
    disengages = disengages_in(daemon["log"].read_text(errors="replace"))
    assert len(strokes) == 1, (tries, disengages)
    (moved,) = strokes
    assert abs(moved[2] - 0.10) < 0.005 and math.hypot(moved[0], moved[1]) < 0.005, (strokes, disengages)

    # Releasing the squeeze disengages.
    _squeeze(browser, 0)
    hold = wait_for(browser, "!window.grasplookViewer.twin.state.teleop.engaged && "
                             "window.grasplookViewer.twin.state.teleop.hold_reason", 5)
    assert hold in ("released", "not_engaged", "host_stall"), hold

    # Press again, then stop the emulated frames (a backgrounded headset browser): stale -> disengaged.
    _engage(browser, daemon)
    browser.execute_script("window.__raf = window.requestAnimationFrame; window.requestAnimationFrame = () => 0;")
    hold = wait_for(browser, "!window.grasplookViewer.twin.state.teleop.engaged && "
                             "window.grasplookViewer.twin.state.teleop.hold_reason", 5)
    assert hold in ("haptic_stale", "host_stall"), hold
    browser.execute_script("window.requestAnimationFrame = window.__raf;")

    # Leaving VR puts the flat camera back exactly.
    browser.execute_script("window.grasplookViewer.xr.stop();")
    wait_for(browser, "!window.grasplookViewer.xr.presenting", 10)
    after = browser.execute_script("const s = window.grasplookViewer.scene; "
                                   "return [s.camera.position.toArray(), s.camera.quaternion.toArray(), "
                                   "s.controls.target.toArray()]")
    for a, b in zip(flat, after):
        assert a == pytest.approx(b, abs=1e-9), (flat, after)

    # No request left the daemon's origin.
    urls = browser.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert urls and all(url.startswith(origin + "/") for url in urls), urls
    logs = json.dumps(browser.get_log("browser"))
    assert "cdn" not in logs.lower(), logs[-2000:]


def test_plain_http_lan_origin_says_why_vr_is_unavailable(browser, xr_daemon):
    # An origin that is not loopback over plain HTTP is not a secure context.
    port = xr_daemon["twin_url"].rsplit(":", 1)[1].split("/")[0]
    browser.get(f"http://lan-cell.test:{port}/?mode=xr")  # conftest maps lan-cell.test to 127.0.0.1
    reason = wait_for(browser, "document.getElementById('xr-reason').textContent", 20)
    assert "secure origin" in reason and "docs/xr.md" in reason, reason
    assert browser.execute_script("return document.getElementById('enter-vr').disabled") is True
