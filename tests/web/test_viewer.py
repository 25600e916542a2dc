"""The browser viewer in headless Chromium against the fake twin server (tests/twin_fake.py).

The page connects, draws the arm from hello.kinematics (checked against the Python FK and
by looking for the arm's colour in a screenshot), lists the object, shows the camera, and
its STOP button stops the (fake) robot. Screenshots go to artifacts/screenshots/.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from twin_fake import FakeTwinThread
from viewer_helpers import ARM_SHARE_MIN, arm_share, wait_for

pytestmark = pytest.mark.browser


def test_viewer_connects_draws_and_stops(browser, screenshot):
    with FakeTwinThread() as twin:
        browser.get(f"http://127.0.0.1:{twin.port}/")
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'")
        assert wait_for(browser, "window.grasplookViewer && window.grasplookViewer.sceneError === null "
                                 "&& window.grasplookViewer.scene !== null"), "WebGL scene did not start"
        wait_for(browser, "window.grasplookViewer.scene.lastJointPositions.length === 7")
        wait_for(browser, "window.grasplookViewer.scene.framesRendered > 10")

        # The JS forward kinematics agree with the server's tcp (grasplook.kinematics).
        q, tcp, fk_tcp = browser.execute_script("""
            const v = window.grasplookViewer, s = v.twin.state;
            const m = v.fk.tcp2base(v.twin.hello.kinematics, s.robot.q);
            return [s.robot.q, s.robot.tcp, v.fk.positionOf(m)];""")
        assert np.allclose(fk_tcp, tcp[:3], atol=1e-9), (q, tcp, fk_tcp)

        # The object is listed with class, score and distance, and drawn as a marker.
        label = wait_for(browser,
                         "(document.querySelector('#objects li[data-class=centrifuge_tube]') || {}).textContent")
        assert label == "centrifuge_tube 0.97 · 40.9 cm"
        assert browser.execute_script("return window.grasplookViewer.scene.objects.size") == 1

        # Round-trip latency is measured and shown.
        rtt = wait_for(browser, "document.getElementById('rtt').textContent.endsWith('ms') && "
                                "document.getElementById('rtt').textContent")
        assert 0.0 < float(rtt.split()[0]) < 1000.0

        # Camera: opt in, a JPEG arrives and is shown.
        browser.find_element("id", "camera-enabled").click()
        wait_for(browser, "document.getElementById('camera').naturalWidth === 640")
        time.sleep(0.5)
        before = screenshot("viewer-connected")
        assert arm_share(before) > ARM_SHARE_MIN, "the arm's orange is missing from the screenshot"

        # STOP: the fake robot halts and the page shows the ack.
        assert not twin.app.stopped
        browser.find_element("id", "stop").click()
        wait_for(browser, "document.getElementById('reply').textContent === 'ok: stop'")
        assert twin.app.stopped and twin.app.commands[-1] == "stop"
        q1 = browser.execute_script("return window.grasplookViewer.twin.state.robot.q")
        time.sleep(0.3)
        q2 = browser.execute_script("return window.grasplookViewer.twin.state.robot.q")
        assert q1 == q2
        screenshot("viewer-stopped")


def test_viewer_control_token(browser, screenshot):
    with FakeTwinThread(token="s3cret") as twin:
        browser.get(f"http://127.0.0.1:{twin.port}/")
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'")
        from selenium.webdriver.support.ui import Select

        Select(browser.find_element("id", "scale")).select_by_visible_text("5")
        wait_for(browser, "document.getElementById('reply').dataset.type === 'error'")
        assert "unauthorized" in browser.find_element("id", "reply").text
        assert twin.app.scale == 3

        browser.find_element("id", "token").send_keys("s3cret")
        Select(browser.find_element("id", "scale")).select_by_visible_text("4")
        wait_for(browser, "document.getElementById('reply').textContent === 'ok: set_scale'")
        assert twin.app.scale == 4
        browser.find_element("css selector", "#locks input[value=z]").click()
        wait_for(browser, "document.getElementById('reply').textContent === 'ok: set_locks'")
        assert twin.app.locks == ["z"]
        wait_for(browser, "document.getElementById('teleop-status').textContent.includes('locks [z]')")
        screenshot("viewer-token")

        # Esc is STOP too, and needs no token.
        browser.find_element("id", "token").clear()
        from selenium.webdriver.common.keys import Keys

        browser.find_element("tag name", "body").send_keys(Keys.ESCAPE)
        wait_for(browser, "document.getElementById('reply').textContent === 'ok: stop'")
        assert twin.app.stopped


def test_viewer_shows_lost_connection(browser):
    with FakeTwinThread() as twin:
        port = twin.port
        browser.get(f"http://127.0.0.1:{port}/?ws=ws://127.0.0.1:{port}/twin")
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'")
    wait_for(browser, "document.getElementById('conn').dataset.state !== 'connected'")


def test_viewer_draws_the_force_as_an_arrow_at_the_target(browser, screenshot):
    with FakeTwinThread() as twin:
        browser.get(f"http://127.0.0.1:{twin.port}/")
        wait_for(browser, "window.grasplookViewer && window.grasplookViewer.scene !== null "
                          "&& window.grasplookViewer.scene.lastJointPositions.length === 7")
        assert browser.execute_script("return window.grasplookViewer.scene.forceArrow.group.visible") is False
        twin.app.engaged = True
        twin.app.force = {"haptic_n": [0.0, 0.0, 5.0], "base_n": [0.0, 3.0, 4.0], "gripper_n": 0.0}
        wait_for(browser, "window.grasplookViewer.scene.forceArrow.group.visible === true")
        arrow, target = browser.execute_script("""
            const s = window.grasplookViewer.scene, a = s.forceArrow;
            return [{length: a.lengthM, dir: a.direction, shaft: a.shaft.position.toArray()},
                    s.target.position.toArray()];""")
        assert arrow["length"] == pytest.approx(5.0 * 0.02)           # 2 cm per newton
        assert arrow["dir"] == pytest.approx([0.0, 0.6, 0.8])
        # the shaft starts at the target marker and points along the force
        mid = np.array(arrow["shaft"]) - np.array(target)
        assert np.dot(mid, [0.0, 0.6, 0.8]) > 0 and np.linalg.norm(np.cross(mid, [0.0, 0.6, 0.8])) < 1e-6
        screenshot("viewer_force_arrow")
        twin.app.force = {"haptic_n": [0.0, 0.0, 0.0], "base_n": [0.0, 0.0, 0.0], "gripper_n": 0.0}
        wait_for(browser, "window.grasplookViewer.scene.forceArrow.group.visible === false")


def test_viewer_says_when_the_arm_is_not_following(browser, screenshot):
    with FakeTwinThread() as twin:
        twin.app.engaged = True
        browser.get(f"http://127.0.0.1:{twin.port}/")
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'")
        assert wait_for(browser, "window.grasplookViewer && window.grasplookViewer.sceneError === null "
                                 "&& window.grasplookViewer.scene !== null"), "WebGL scene did not start"
        marker = "window.grasplookViewer.scene.target"
        wait_for(browser, f"{marker}.visible")
        assert browser.execute_script("return document.getElementById('follow-banner').hidden") is True
        assert browser.execute_script(f"return {marker}.material.color.getHex()") == 0x22cc55

        twin.app.teleop_override = {"following": False, "limit": "singularity", "following_error_m": 0.0213}
        text = wait_for(browser, "!document.getElementById('follow-banner').hidden && "
                                 "document.getElementById('follow-banner').textContent")
        assert text == "Arm not following: near a singularity · 2.1 cm from your target"
        wait_for(browser, f"{marker}.material.color.getHex() === 0xff3b30")
        screenshot("viewer-not-following")

        twin.app.teleop_override = {"following": False, "limit": "speed", "following_error_m": 0.004}
        wait_for(browser, "document.getElementById('follow-banner').dataset.limit === 'speed'")
        wait_for(browser, f"{marker}.material.color.getHex() === 0xf7b267")

        twin.app.teleop_override = {}
        wait_for(browser, "document.getElementById('follow-banner').hidden")
        wait_for(browser, f"{marker}.material.color.getHex() === 0x22cc55")

        # a disengage the operator did not ask for says why, and what to do
        twin.app.teleop_override = {"engaged": False, "hold_reason": "host_stall", "target": None}
        text = wait_for(browser, "document.getElementById('follow-banner').dataset.hold === 'host_stall' && "
                                 "document.getElementById('follow-banner').textContent")
        assert text.startswith("Disengaged: this machine was paused by its host") and "release and press" in text
        screenshot("viewer-host-stall")
        twin.app.teleop_override = {"engaged": False, "hold_reason": "released", "target": None}
        wait_for(browser, "document.getElementById('follow-banner').hidden")
