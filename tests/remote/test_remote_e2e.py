"""The cell over WebRTC on loopback: `serve --mock` and `grasplook remote gateway` as subprocesses,
an independent aiortc client signalling by POST /webrtc (tests/remote/client.py), and a twin
client at the cell watching what the arm did (tests/remote/observer.py)."""

import asyncio
import json
import subprocess
import sys
import time

import pytest

from tests.remote import scenario, turn
from tests.remote.cell import Cell
from tests.remote.client import RemoteOperator, post
from tests.remote.observer import StateObserver

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]

OFFER_LIKE = "v=0\r\no=- 1 1 IN IP4 0.0.0.0\r\ns=-\r\nt=0 0\r\n"


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    with Cell(tmp_path_factory.mktemp("cell")) as cell:
        observer = StateObserver(cell.daemon.twin_url, cell.cafile).start()
        cell.observer = observer
        yield cell
        observer.stop()


def offer(cell, body: bytes, token: str | None = "", content_type="application/sdp", length: int | None = None):
    headers = {"Content-Type": content_type}
    if token is not None:
        headers["Authorization"] = f"Bearer {token or cell.token}"
    if length is not None:
        headers["Content-Length"] = str(length)
    return post(cell.whip_url, body, headers, cell.cafile)


def test_refusals_create_nothing_and_move_nothing(cell):
    before = cell.observer.last
    no_token = offer(cell, OFFER_LIKE.encode(), token=None)
    assert no_token.status == 401 and no_token.body.count(b"\n") == 1
    assert no_token.headers["www-authenticate"].startswith("Bearer")
    assert offer(cell, OFFER_LIKE.encode(), token="not-the-token").status == 401
    bad = offer(cell, OFFER_LIKE.encode())  # an SDP with no data channels, no ICE, no DTLS
    assert bad.status == 400 and b"data channels" in bad.body
    assert offer(cell, b"\xff\xfe not text").status == 400
    assert offer(cell, b"v=0\r\n", content_type="text/plain").status == 415
    big = offer(cell, b"v=0\r\n" + b"a=x\r\n" * 4000)  # 20 kB > max_offer_bytes (16 kB)
    assert big.status == 413 and b"exceeds" in big.body
    time.sleep(0.3)
    assert "connected as" not in cell.gateway_text()
    after = cell.since_check = cell.observer.since(before.t_s)
    assert all(not s.engaged for s in after)
    assert max(scenario.distance_m(s.tcp_m, before.tcp_m) for s in after) < 1e-4


async def test_remote_operator_drives_follows_releases_and_stops_on_a_silent_link(cell):
    observer = cell.observer
    await scenario.wait_ready(observer)
    op = RemoteOperator(cell.whip_url, cell.token, cell.cafile)
    await op.connect()
    try:
        delta = (-0.02, 0.0, -0.01)
        # (up to 30 s: under make test-stalls a stall every ~2 s can disengage several settles in a row)
        error = await scenario.engage_and_follow(op, observer, delta, settle_s=30.0)
        assert error < scenario.FOLLOW_M, f"the tool is {error * 1e3:.1f} mm from handle x scale"
        # every accepted packet answered on the same channel, engaged and following
        assert len(op.replies) > 0.9 * op.seq
        assert op.replies[-1].flags & 1 and op.replies[-1].seq in op.sent, (op.re_engages, cell.daemon.disengages())
        # twin states over `twin`, each with the link's figures
        assert len(op.states) > 100
        link = op.state["link"]
        assert link["rtt_ms"] is not None and 0 < link["rtt_ms"] < 50 and link["loss"] == 0.0
        assert link["in_kbit_s"] > 50 and not link["degraded"]
        # command channel: the websocket's JSON, unchanged; the gateway authorised the operator
        assert (await op.command({"type": "ping"}))["type"] == "pong"
        assert (await op.command({"type": "command", "command": "set_scale", "value": 3}))["type"] == "ack"
        # the operator falls silent for 2 s with the button held: the cell's own clock stops the arm
        outcome = await scenario.cut_link(op, observer, op.hold_m, cut=None)
        off = outcome["first_off"]
        assert off is not None, "the arm stayed engaged with no input"
        assert off.t_s - outcome["cut_s"] <= scenario.STALE_S + scenario.STATE_PERIOD_S + scenario.CONTROL_TICK_S + 0.02
        assert outcome["moved_after_m"] < 0.001
        assert not outcome["resumed"], "the arm resumed without a release and a press"
        assert await scenario.release_and_press(op, observer, op.hold_m, stall_ms=cell.host_stall_ms)
        released = await scenario.release(op, observer, op.hold_m)
        assert released is not None and released < 0.2
    finally:
        await op.close()
    await asyncio.sleep(0.3)
    assert "ended: DELETE" in cell.gateway_text()


@pytest.mark.skipif(turn.available() is not None, reason=str(turn.available()))
async def test_relay_only_ice_through_coturn(cell, tmp_path):
    with turn.Coturn(tmp_path) as coturn:
        op = RemoteOperator(cell.whip_url, cell.token, cell.cafile, ice_servers=[coturn.ice_server], relay_only=True)
        await op.connect()
        try:
            local, _ = op.selected_candidate_types()
            assert local == "relay", f"the pair in use starts from a {local} candidate, not coturn's relay"
            await scenario.hold(op, (0.0, 0.0, 0.0), 0.5, buttons=0)
            assert len(op.replies) > 50 and op.states, "no GLF1 replies or states through the relay"
            assert (await op.command({"type": "ping"}))["type"] == "pong"
        finally:
            await op.close()


async def test_a_reconnect_resumes_nothing_without_a_release_and_a_press(cell):
    observer = cell.observer
    await scenario.wait_ready(observer)
    first = RemoteOperator(cell.whip_url, cell.token, cell.cafile)
    first.carry_on_after(cell.daemon.log)
    await first.connect()
    try:
        await scenario.hold(first, (0.0, 0.0, 0.0), 0.3, buttons=0)
        await scenario.hold(first, (0.0, 0.0, 0.0), 0.5)
        assert await scenario.hold_until(first, observer, (0.0, 0.0, 0.0), lambda s: s.engaged, 2.0), \
            cell.daemon.disengages()
    finally:
        closed_s = time.monotonic()
        await first.close()  # the link goes with the button held
    second = RemoteOperator(cell.whip_url, cell.token, cell.cafile)
    await second.connect()
    try:
        await scenario.hold(second, (0.0, 0.0, 0.0), 1.0)  # still "pressed" on the new connection
        since = observer.since(closed_s)
        off = next((i for i, s in enumerate(since) if not s.engaged), None)
        assert off is not None, "the arm stayed engaged after its link closed"
        assert not any(s.engaged for s in since[off:]), "resumed on a new connection without a release and a press"
        assert await scenario.release_and_press(second, observer, (0.0, 0.0, 0.0), stall_ms=cell.host_stall_ms)
        await scenario.release(second, observer, (0.0, 0.0, 0.0))
    finally:
        await second.close()


async def test_one_remote_driver_at_a_time(cell):
    observer = cell.observer
    await scenario.wait_ready(observer)
    first = RemoteOperator(cell.whip_url, cell.token, cell.cafile)
    second = RemoteOperator(cell.whip_url, cell.token, cell.cafile)
    first.carry_on_after(cell.daemon.log)
    await first.connect()
    await second.connect()
    try:
        # A host stall (make test-stalls) freezes both operators and the cell alike: after it the
        # first's input is stale by the cell's clock and the seat goes to whichever packet the
        # daemon reads first. So a try that fails where a stall touched it is tried again: both
        # fall silent until the seat is free, and the first takes it again (bounded).
        for _ in range(5):
            stalled_ms = cell.host_stall_ms()
            await asyncio.sleep(scenario.STALE_S + 0.1)  # both silent: the seat is free
            await scenario.hold(first, (0.0, 0.0, 0.0), 0.3, buttons=0)  # the first takes it, released
            replies_before, seq_before = len(second.replies), second.seq
            dropped_before = cell.health()["haptic"]["dropped"].get("source_change", 0)
            await asyncio.gather(scenario.hold(first, (0.0, 0.0, 0.0), 1.0),
                                 scenario.hold(second, (0.0, 0.0, 0.0), 1.0))
            # the second's packets are the daemon's source_change drops: no reply, no say over the arm
            dropped = cell.health()["haptic"]["dropped"].get("source_change", 0) - dropped_before
            held = bool(observer.last.engaged and first.replies[-1].flags & 1)
            refused = len(second.replies) == replies_before and dropped >= 0.9 * (second.seq - seq_before)
            if (held and refused) or cell.host_stall_ms() == stalled_ms:
                break
        else:
            pytest.skip("a host stall touched every try")
        assert held, cell.daemon.disengages()
        assert refused, (len(second.replies) - replies_before, dropped, second.seq - seq_before)
    finally:
        await first.close()
        await second.close()


def test_a_viewer_reads_the_twin_and_cannot_drive(cell, tmp_path):
    """A second gateway on the same daemon with [remote] allow_viewers: no token, read-only."""
    ready = tmp_path / "viewer-gateway.json"
    env = {**cell.env, "GRASPLOOK_REMOTE__ALLOW_VIEWERS": "true"}
    with open(tmp_path / "viewer-gateway.log", "wb") as out:
        gateway = subprocess.Popen([sys.executable, "-m", "grasplook", "remote", "gateway", "--daemon-ready-file",
                                    str(cell.tmp / "ready.json"), "--ready-file", str(ready)], env=env, stdout=out,
                                   stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while not ready.exists() and time.monotonic() < deadline and gateway.poll() is None:
            time.sleep(0.05)
        whip_url = json.loads(ready.read_text())["whip_url"]

        async def view():
            viewer = RemoteOperator(whip_url, None, cell.cafile)
            await viewer.connect(labels=("twin", "command"))
            try:
                await asyncio.sleep(0.5)
                states = len(viewer.states)
                refused = await viewer.command({"type": "command", "command": "set_scale", "value": 2})
                # a viewer's haptic channel is closed by the gateway: it never opens
                probe = viewer.pc.createDataChannel("haptic", ordered=False, maxRetransmits=0)
                await asyncio.sleep(0.5)
                return states, refused, probe.readyState
            finally:
                await viewer.close()

        states, refused, haptic_state = asyncio.run(view())
        assert states > 10
        assert refused["type"] == "error" and refused["code"] == "unauthorized"
        assert haptic_state in ("closing", "closed"), f"a viewer's haptic channel is {haptic_state}"
        assert "viewers have no haptic channel" in (tmp_path / "viewer-gateway.log").read_text()
        assert not cell.observer.last.engaged
    finally:
        gateway.terminate()
        gateway.wait(10)
