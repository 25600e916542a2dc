"""The haptic device's end of the link: `haptic-bridge --webrtc` and `mock haptic --webrtc` start
`grasplook remote connect` and reach a cell's gateway over WebRTC (loopback here).

The simulated Omega.7 pushes into the cell's floor through the link: the force replies and the
wall model (GLW1, the walls rendered at the handle) come back over the `haptic` channel, and the
cell engaged on the press and disengaged on the release the bridge sends when it stops."""

from __future__ import annotations

import csv
import subprocess
import sys

import pytest

from tests.e2e.daemon import disengages_in, engage_events_in
from tests.e2e.test_kinesthetic_e2e import FLOOR_Z_M
from tests.remote.cell import Cell

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    with Cell(tmp_path_factory.mktemp("connect"), extra_env={"GRASPLOOK_WORKSPACE__FLOOR_Z_M": f"{FLOOR_Z_M:.4f}",
                                                             "GRASPLOOK_PERCEPTION__ENABLED": "false",
                                                             "GRASPLOOK_HAPTIC__STALE_S": "0.5",
                                                             # as tests/e2e/test_kinesthetic_e2e.py: a
                                                             # loaded machine may pause the bridge
                                                             "GRASPLOOK_ROBOT__WATCHDOG_S": "0.5"}) as c:
        yield c


def grasplook(*args: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "grasplook", *args], capture_output=True, text=True,
                          timeout=timeout_s)


def test_the_bridge_over_webrtc_feels_the_floor_rendered_at_the_handle(cell, tmp_path):
    rows = tmp_path / "bridge.csv"
    done = grasplook("haptic-bridge", "--simulate", "--motion", "floor", "--seconds", "3", "--rate", "500",
                     "--csv", str(rows), "--webrtc", cell.whip_url, "--token", cell.token, "--cafile", cell.cafile)
    assert done.returncode == 0, done.stderr[-3000:]
    table = list(csv.DictReader(rows.open()))
    felt_n = max(float(r["fz_n"]) for r in table)
    if felt_n <= 1.0 and "host_stall" in disengages_in(cell.daemon.log()):
        # the cell rightly let go in a host stall (make test-stalls) and the simulated hand holds
        # its press: this run has one engagement, and it is gone
        pytest.skip(f"a host stall disengaged the cell before the floor: {disengages_in(cell.daemon.log())}")
    assert felt_n > 1.0                                                # the floor, through the link
    assert max(float(r["local_fz_n"]) for r in table) > 1.0           # the wall model came back: rendered here
    assert "force replies received" in done.stdout
    events = engage_events_in(cell.daemon.log())
    assert "engaged" in events and events[-1] != "engaged"           # pressed, then released on exit


def test_mock_haptic_over_webrtc_and_its_refusals(cell):
    done = grasplook("mock", "haptic", "--motion", "hold", "--webrtc", cell.whip_url, "--token", cell.token,
                     "--cafile", cell.cafile)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "sent" in done.stdout
    wrong = grasplook("haptic-bridge", "--simulate", "--seconds", "1", "--webrtc", cell.whip_url,
                      "--token", "not-the-token", "--cafile", cell.cafile)
    assert wrong.returncode != 0 and "401" in wrong.stderr            # the cell's refusal, said
    plain = grasplook("haptic-bridge", "--simulate", "--webrtc", cell.whip_url.replace("https", "http"),
                      "--token", cell.token)
    assert plain.returncode == 2 and "https://" in plain.stderr


async def test_a_ping_before_the_link_channel_opens_goes_unanswered_without_raising():
    """On a lossy path the gateway's first pings arrive before our DCEP ACK: a send then raised
    aiortc's InvalidStateError inside its SCTP receive loop and closed every channel (seen under
    `poor`). A real aiortc channel, not yet open: the echo is dropped, not sent."""
    from aiortc import RTCPeerConnection

    from grasplook.remote.connect import Connector, Endpoint

    pc = RTCPeerConnection()
    try:
        link = pc.createDataChannel("link", ordered=False, maxRetransmits=0)
        assert link.readyState == "connecting"
        connector = Connector(Endpoint("https://127.0.0.1:1/webrtc", "token"))
        connector._echo(link, b"GLP1" + bytes(12))
        assert link.bufferedAmount == 0
    finally:
        await pc.close()
