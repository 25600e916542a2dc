"""The browser viewer against the real daemon: `python -m grasplook serve --mock`.

Every port is chosen by the OS (environment overrides, docs/protocol.md), except the twin
port, which is picked free first so the page's Origin can be allowed. A haptic sender
holds the dead-man and moves the handle, so the mock robot really moves; the page's
STOP button must then halt it. Screenshots: artifacts/screenshots/daemon-*.png.
"""

from __future__ import annotations

import gc
import json
import math
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from twin_fake import free_port
from viewer_helpers import ARM_SHARE_MIN, arm_share, wait_for

from tests.e2e.daemon import disengages_in, stopped_by

# A daemon start with perception and cameras, then seconds of watching: 20-40 s here, more
# under host stalls (make test-stalls).
pytestmark = [pytest.mark.browser, pytest.mark.slow, pytest.mark.timeout(150)]
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):  # one daemon per module: a start with perception and cameras costs ~10 s
    yield from run_daemon(tmp_path_factory.mktemp("daemon"))


def run_daemon(tmp_path, **extra_env):
    """serve --mock on free ports; yields the ready file's endpoints plus "log" and "proc"."""
    pytest.importorskip("grasplook.daemon.app", reason="the daemon (grasplook/daemon/app.py) is not there yet")
    port = free_port()
    ready = tmp_path / "ready.json"
    env = dict(os.environ,
               GRASPLOOK_TWIN__PORT=str(port),
               GRASPLOOK_TWIN__ALLOWED_ORIGINS=f'["http://127.0.0.1:{port}"]',
               GRASPLOOK_HAPTIC__UDP_PORT="0", GRASPLOOK_HAPTIC__TCP_PORT="0",
               GRASPLOOK_ROBOT__RTDE_PORT="0", GRASPLOOK_ROBOT__SCRIPT_PORT="0",
               GRASPLOOK_ROBOT__DASHBOARD_PORT="0", GRASPLOOK_GRIPPER__PORT="0",
               GRASPLOOK_RECORDING__DIRECTORY=str(tmp_path / "sessions"), **extra_env)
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
        info = json.loads(ready.read_text())
        info["log"] = log_path
        info["proc"] = proc
        yield info
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


class HapticSender:
    """Releases, then holds the dead-man (bit 0) and moves the handle in a small circle, 200 Hz.

    After the machine disengaged it (``carry_on``: the daemon's log says why), it lets go for
    50 ms and presses again, as an operator does; after any other disengage it keeps holding.
    The button is worked by an `OperatorHand` (grasplook/mocks/haptic/operator.py, the rules).

    It runs in a process of its own under SCHED_FIFO 30 where permitted, as a haptic device's
    sender does (docs/deployment.md): a thread in this process, beside the browser driver, the
    daemon's children and SwiftShader on two CPUs, went 100 ms without sending, and the daemon
    rightly called that haptic_stale."""

    PRIORITY = 30

    def __init__(self, address: str, carry_on=lambda: False) -> None:
        host, port = address.rsplit(":", 1)
        self.address = (host, int(port))
        self.carry_on = carry_on
        context = multiprocessing.get_context("fork")  # carry_on (a closure) goes with it
        self.stop_event = context.Event()
        self.may_carry_on = context.Event()  # cleared by the test before a stop of its own (STOP)
        self.may_carry_on.set()
        self._re_presses = context.Value("i", 0)
        self._process = context.Process(target=self._main, daemon=True)

    @property
    def re_presses(self) -> int:
        return self._re_presses.value

    def start(self) -> None:
        self._process.start()

    def join(self, timeout_s: float) -> None:
        self._process.join(timeout_s)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(2)

    def _main(self) -> None:
        # The fork inherited this test process's whole heap: a full collection over it would
        # stop the sender for 100 ms and more. Those objects are never freed here: out of GC.
        gc.freeze()
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.PRIORITY))
        except (AttributeError, PermissionError, OSError):
            pass  # no rtprio here: normal priority, as a lab script without the limit
        self.run()

    def run(self) -> None:
        from grasplook.haptic.force_reply import ReplyError
        from grasplook.haptic.force_reply import decode as decode_reply
        from grasplook.haptic.packet import HapticPacket, encode
        from grasplook.mocks.haptic.operator import OperatorHand

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(self.address)
        sock.setblocking(False)
        seq, t0 = 0, time.monotonic()
        hand = OperatorHand(carry_on=self.carry_on)
        while not self.stop_event.is_set() and time.monotonic() - t0 < 60:
            now = time.monotonic()
            t = now - t0
            while True:
                try:
                    reply = decode_reply(sock.recv(256))
                except (BlockingIOError, InterruptedError):
                    break
                except (OSError, ReplyError):
                    continue
                hand.reply(reply.seq, reply.engaged)
            hand.may_carry_on = self.may_carry_on.is_set()
            before = hand.re_engages
            position = (0.03 * math.sin(t * 2.0), 0.03 * math.cos(t * 2.0) - 0.03, 0.0)
            buttons = hand.buttons(1 if t > 0.1 else 0, now)  # the daemon engages on a press it has seen
            if hand.re_engages > before:
                with self._re_presses.get_lock():
                    self._re_presses.value += 1
            hand.remember(seq, now, position)
            try:
                sock.send(encode(HapticPacket(seq, time.monotonic(), position, 0.0, buttons)))
            except OSError:
                pass
            seq += 1
            time.sleep(0.005)
        sock.close()


def daemon_log(info) -> str:
    return info["log"].read_text()[-3000:]


def test_viewer_on_the_real_daemon(browser, screenshot, daemon):
    url = daemon["twin_url"].replace("ws://", "http://").removesuffix("/twin") + "/"
    browser.get(url)
    try:
        wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'", 20)
        wait_for(browser, "window.grasplookViewer.sceneError === null && "
                          "window.grasplookViewer.scene.lastJointPositions.length === 7", 20)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\ndaemon log:\n{daemon_log(daemon)}") from None

    # The page's FK (from hello.kinematics) agrees with the daemon's pose. robot.tcp is the
    # controller's actual_TCP_pose: the flange while the controller's TCP offset is zero (the
    # mock's), flange·tcp2flange once the pendant's TCP is set to the gripper.
    tcp, fk_flange, fk_tcp = browser.execute_script("""
        const v = window.grasplookViewer, s = v.twin.state, kin = v.twin.hello.kinematics;
        const frames = v.fk.linkFrames(kin, s.robot.q);
        return [s.robot.tcp, v.fk.positionOf(frames[6]), v.fk.positionOf(v.fk.tcp2base(kin, s.robot.q))];""")
    assert np.allclose(fk_flange, tcp[:3], atol=2e-3) or np.allclose(fk_tcp, tcp[:3], atol=2e-3), \
        (tcp, fk_flange, fk_tcp)

    # Make the mock robot move: software engage, then press and hold the haptic dead-man
    # (the daemon wants the press after the engage) and move the handle.
    browser.find_element("id", "engage").click()
    wait_for(browser, "document.getElementById('reply').textContent === 'ok: engage'")
    def stopped_by_the_machine() -> bool:
        # A host stall, or (seen once in a full suite under the emulator, not reproduced alone)
        # the sender's packets late past the stale limit right after stalls: the daemon's verdict
        # on a stale sender is tested in tests/safety; this test is about the page, and an
        # operator presses again after either.
        return stopped_by(daemon["log"].read_text(errors="replace"), ("host_stall", "haptic_stale"))

    sender = HapticSender(daemon["haptic_udp"], carry_on=stopped_by_the_machine)
    sender.start()
    try:
        q0 = browser.execute_script("return window.grasplookViewer.twin.state.robot.q")
        try:
            moved = wait_for(browser, f"""(() => {{
                const q = window.grasplookViewer.twin.state.robot.q, q0 = {json.dumps(q0)};
                return q.some((v, i) => Math.abs(v - q0[i]) > 1e-3) && window.grasplookViewer.twin.state.teleop.engaged;
            }})()""", 20)
        except AssertionError as exc:
            log = daemon["log"].read_text(errors="replace")
            teleop = [line for line in log.splitlines() if any(w in line for w in ("engaged", "stale", "stall"))]
            raise AssertionError(f"{str(exc)[:400]}\ndisengages: {disengages_in(log)}\n"
                                 f"sender re-presses: {sender.re_presses}\nengage, stale and stall lines of the "
                                 f"daemon's log:\n" + "\n".join(teleop[-40:])) from None
        assert moved, "the mock robot did not follow the haptic input"
        time.sleep(0.3)
        assert arm_share(screenshot("daemon-moving")) > ARM_SHARE_MIN

        # STOP from the page: the daemon disengages and the arm halts, haptic input still flowing.
        sender.may_carry_on.clear()  # a stop of the test's own: the operator does not press again
        browser.find_element("id", "stop").click()
        wait_for(browser, "document.getElementById('reply').dataset.type === 'ack' && "
                          "document.getElementById('reply').textContent === 'ok: stop'", 10)
        wait_for(browser, "window.grasplookViewer.twin.state.teleop.engaged === false", 5)
        time.sleep(0.5)  # deceleration
        q1 = browser.execute_script("return window.grasplookViewer.twin.state.robot.q")
        time.sleep(0.6)
        q2 = browser.execute_script("return window.grasplookViewer.twin.state.robot.q")
        assert np.allclose(q1, q2, atol=1e-4), f"the arm kept moving after STOP: {q1} -> {q2}"
        screenshot("daemon-stopped")
    finally:
        sender.stop_event.set()
        sender.join(2)


def _open_viewer(browser, daemon) -> None:
    url = daemon["twin_url"].replace("ws://", "http://").removesuffix("/twin") + "/"
    browser.get(url)
    wait_for(browser, "document.getElementById('conn').dataset.state === 'connected'", 20)


def test_real_daemon_shows_a_mock_camera_object(browser, screenshot, daemon):
    _open_viewer(browser, daemon)
    perception = wait_for(browser, "window.grasplookViewer.twin.state && window.grasplookViewer.twin.state.perception")
    if not perception.get("enabled"):
        pytest.skip(f"the daemon's --mock runs no perception ({perception.get('reason')}): "
                    "state.objects stays empty, so there is no object to show")
    try:
        label = wait_for(browser, "(document.querySelector('#objects li') || {}).textContent", 30)
    except AssertionError:
        raise AssertionError(f"perception is enabled but no object in state.objects after 30 s\n"
                             f"daemon log:\n{daemon_log(daemon)}") from None
    assert label.split()[0] in ("cell_scraper", "micro_tube", "needle_holder", "pasteur_pipette", "pipettor",
                                "centrifuge_tube", "vacuum_tube", "swab"), label
    wait_for(browser, "window.grasplookViewer.scene.objects.size >= 1", 10)  # drawn on a later frame
    screenshot("daemon-object")


def test_real_daemon_streams_the_mock_camera(browser, screenshot, daemon):
    _open_viewer(browser, daemon)
    browser.find_element("id", "camera-enabled").click()
    wait_for(browser, "document.getElementById('reply').textContent === 'ok: camera'")
    try:  # the stream's first frame: the mock camera may still be starting (render child, 2 cores, CPU hogs)
        wait_for(browser, "document.getElementById('camera').naturalWidth > 0", 30)
    except AssertionError as exc:
        health = json.loads(urllib.request.urlopen(daemon["health_url"], timeout=5).read())
        raise AssertionError(f"{exc}\nvideo: {health.get('video')}\nperception: {health.get('perception')}\n"
                             f"daemon log:\n{daemon_log(daemon)}") from None
    screenshot("daemon-camera")
