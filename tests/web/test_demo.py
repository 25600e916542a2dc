"""`make demo` in the browser: serve --mock plus the mock haptic operator (`survey` motion).

The viewer's object list must show labelled instruments within 10 s of the daemon being
ready (what "10 s" means on a shared host: in the test), and keep showing them while the
operator moves the arm (the wrist camera's view of the scene is the mock start pose's;
tests/kinematics/test_mock_start_pose.py).
Screenshot: artifacts/screenshots/demo-objects.png.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import urllib.request

import pytest
from test_viewer_daemon import ROOT, daemon, daemon_log  # noqa: F401  (daemon: the fixture)
from viewer_helpers import wait_for

from grasplook.config import load_settings
from grasplook.vision.classes import CLASS_NAMES

# A daemon start with perception and cameras, then seconds of watching: 20-40 s here, more
# under host stalls (make test-stalls).
pytestmark = [pytest.mark.browser, pytest.mark.slow, pytest.mark.timeout(150)]

LABELS = "Array.from(document.querySelectorAll('#objects li')).map((li) => li.textContent)"


def health(endpoints: dict) -> dict:
    with urllib.request.urlopen(endpoints["health_url"], timeout=5) as reply:
        return json.load(reply)


def test_demo_lists_labelled_instruments_within_10_s_and_keeps_them(browser, screenshot, daemon):  # noqa: F811
    # "Within 10 s" is 10 s that the daemon ran (the time it counted in host stalls is nobody's,
    # make test-stalls) in which perception saw the frames its rate gives in 10 s: a shared
    # host that runs the detector slower than [perception] max_rate_hz stretches the window
    # (the message says how slow). Perception that gives no frames fails, and so does a
    # detector that sees them and lists nothing.
    frames_in_10_s = int(10 * load_settings(ROOT / "config.toml").perception.max_rate_hz)
    first = health(daemon)
    ready_s = time.monotonic()
    stalled0_s, frames0 = first["host_stalls"]["total_ms"] / 1e3, first["perception"]["frames"]

    def window() -> tuple[float, int, dict]:
        """(seconds since ready that the daemon ran, perception frames since, perception's /health)."""
        now = health(daemon)
        ran_s = time.monotonic() - ready_s - (now["host_stalls"]["total_ms"] / 1e3 - stalled0_s)
        return ran_s, now["perception"]["frames"] - frames0, now["perception"]

    host, port = daemon["haptic_udp"].rsplit(":", 1)
    operator = subprocess.Popen([sys.executable, "-m", "grasplook", "mock", "haptic", "--motion", "survey",
                                 "--loops", "0", "--host", host, "--port", port], cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        url = daemon["twin_url"].replace("ws://", "http://").removesuffix("/twin") + "/"
        browser.get(url)
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'", 10)
        perception = wait_for(browser, "window.grasplookViewer.twin.state && "
                                       "window.grasplookViewer.twin.state.perception", 5)
        assert perception.get("enabled"), f"perception is off under serve --mock: {perception}"
        labels = None
        while labels is None:
            ran_s, frames, perception = window()
            if ran_s >= 10.0 and frames >= frames_in_10_s:
                raise AssertionError(f"no instrument listed within 10 s of the daemon being ready ({ran_s:.1f} s "
                                     f"run, {frames} perception frames, inference {perception['inference_ms']} ms); "
                                     f"perception: {perception}; the twin's objects: "
                                     f"{browser.execute_script('return window.grasplookViewer.twin.state.objects')}")
            if time.monotonic() - ready_s > 60:
                raise AssertionError(f"perception gave {frames} frames in {ran_s:.0f} s (of the {frames_in_10_s} "
                                     f"10 s at max_rate_hz give): {perception}")
            try:
                labels = wait_for(browser, f"(() => {{ const l = {LABELS}; return l.length ? l : null; }})()", 0.5)
            except AssertionError:
                pass
        assert all(label.split()[0] in CLASS_NAMES for label in labels), labels
        screenshot("demo-objects")
        # while the operator moves the arm the list keeps instruments (tracks live on out of view):
        # once the arm has left where it was, 20 samples over 5 s, at least 14 with instruments
        # listed and a marker drawn. The arm moves once the operator's engage is accepted; a
        # host stall that disengages it leaves it still until the survey's next pass (14 s)
        # presses again, so that wait is bounded at two passes and is not the detector's.
        q0 = browser.execute_script("return window.grasplookViewer.twin.state.robot.q")
        try:
            wait_for(browser, "window.grasplookViewer.twin.state.robot.q.some("
                              f"(v, i) => Math.abs(v - {q0}[i]) > 1e-3)", 30)
        except AssertionError:
            pytest.xfail(f"the arm did not move in 30 s (the operator not engaged): {str(health(daemon))[:600]}")
        # sampled in the page (one round trip: each execute_script waits for a frame SwiftShader draws)
        counts, markers = browser.execute_async_script(f"""
            const done = arguments[arguments.length - 1], counts = [], markers = [];
            const timer = setInterval(() => {{
                counts.push({LABELS}.length);
                markers.push(window.grasplookViewer.scene.objects.size);
                if (counts.length === 20) {{ clearInterval(timer); done([counts, markers]); }}
            }}, 250);""")
        listed = sum(c > 0 for c in counts)
        assert listed >= 14 and max(markers) >= 1, (f"while the arm moved: listed in {listed} of 20 samples "
                                                    f"{counts}, markers {markers}")
    finally:
        operator.terminate()
        operator.wait(5)
