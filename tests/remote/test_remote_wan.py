"""The cell over WebRTC across the test network (tests/net/netns.py): `serve --mock` and the
gateway in the cell's namespace, the independent aiortc client in the operator's, each profile's
delay, jitter, loss and rate between them, and a real cut of the link.

`make test` runs it under `continental`; `make test-wan` under every profile
(WAN_PROFILES="lan metro continental poor"). Root only: skipped with the reason elsewhere.
"""

import os

import pytest

from grasplook.config import Settings
from grasplook.twin.compact import SUBPROTOCOL
from tests.e2e.daemon import disengages_in
from tests.net import netns
from tests.net.impairment import PROFILES
from tests.remote import measure_twin_age, scenario
from tests.remote.cell import Cell, in_namespace
from tests.remote.client import RemoteOperator
from tests.remote.measure_gateway import CAMERAS
from tests.remote.observer import StateObserver

STACKS_MS = 10.0
SETTINGS = Settings()
WAN_PROFILES = os.environ.get("WAN_PROFILES", "continental").split()
pytestmark = [pytest.mark.slow, pytest.mark.timeout(180),
              pytest.mark.skipif(netns.available() is not None, reason=str(netns.available()))]


@pytest.mark.parametrize("name", ["lan", "metro", "continental", "poor"])
def test_remote_operator_across_the_profile(name, tmp_path):
    if name not in WAN_PROFILES:
        pytest.skip(f"{name}: `make test-wan` runs every profile (WAN_PROFILES)")
    p = PROFILES[name]
    with netns.TwoPlaces(p, tag=f"w{name[:3]}", seed=3) as net, \
            Cell(tmp_path, netns=net.cell, gateway_host=netns.CELL_IP) as cell:
        observer = StateObserver(cell.daemon.twin_url, cell.cafile, namespace=net.cell).start()
        try:
            result = in_namespace(net.operator, lambda: session(cell, observer, net))
        finally:
            observer.stop()
    error_m, link, cut, pressed, released, re_engages = result
    assert error_m < scenario.FOLLOW_M, f"{name}: the tool is {error_m * 1e3:.1f} mm from handle x scale"
    print(f"{name}: link as the operator saw it {link}; re-engaged {re_engages} times")
    # The link figures the operator sees: the median of the gateway's pings over the hold. Never
    # below the path's round trip; above it by at most its spread, the two aiortc stacks' own time
    # (Python on a shared 2-core VM: up to ~10 ms) and one more round trip: every channel shares one
    # SCTP association, one send queue and one congestion window, so a ping (and a haptic reply)
    # can wait behind twin states for up to a round trip while the window is full.
    rtt_ms, spread_ms, path_ms = link["rtt_ms"], p.rtt_jitter_s * 1e3, p.rtt_s * 1e3
    assert path_ms - 2 * spread_ms - 0.5 <= rtt_ms <= 2 * path_ms + 3 * spread_ms + STACKS_MS, link
    assert link["loss"] is not None and link["loss"] <= max(0.02, 4 * p.mean_loss)
    remote = SETTINGS.remote
    assert link["degraded"] == (rtt_ms > remote.degraded_rtt_ms or link["loss"] > remote.degraded_loss), link
    # a cut link: the cell's clock holds the arm within stale_s + one state period of the last packet
    # that could arrive (sent just before the cut, one way later), and nothing resumes after it
    off = cut["first_off"]
    assert off is not None, f"{name}: the arm stayed engaged across a cut link"
    one_way_max_s = p.delay_s + 4 * p.jitter_s
    bound_s = one_way_max_s + scenario.STALE_S + scenario.STATE_PERIOD_S + scenario.CONTROL_TICK_S + 0.02
    assert off.t_s - cut["cut_s"] <= bound_s, f"{name}: held {off.t_s - cut['cut_s']:.3f} s after the cut"
    assert cut["moved_after_m"] < 0.001
    assert not cut["resumed"], f"{name}: the arm resumed after the cut without a release and a press"
    assert pressed, f"{name}: a release and a press did not engage again after the cut"
    assert released is not None and released < 0.2 + p.rtt_s


async def session(cell, observer, net):
    await scenario.wait_ready(observer)
    op = RemoteOperator(cell.whip_url, cell.token, cell.cafile, namespace=net.operator)
    await op.connect(timeout_s=30.0)
    try:
        delta = (-0.02, 0.0, -0.01)
        error_m = await scenario.engage_and_follow(op, observer, delta, settle_s=12.0)
        assert op.replies and op.replies[-1].flags & 1, \
            f"no engaged GLF1 reply across the link; disengages: {disengages_in(cell.daemon.log())}"
        assert len(op.states) > 50, "no twin states across the link"
        link = op.state["link"]
        cut = await scenario.cut_link(op, observer, op.hold_m, cut=net.cut)
        pressed = await scenario.release_and_press(op, observer, op.hold_m)
        released = await scenario.release(op, observer, op.hold_m)
        return error_m, link, cut, pressed, released, op.re_engages
    finally:
        await op.close()


@pytest.mark.parametrize("name", ["lan", "metro", "continental", "poor"])
def test_video_gives_way_to_the_twin_across_the_profile(name, tmp_path):
    """Both cameras on `camera` beside the compact twin and a 200 Hz haptic stream: the frames
    arrive whole from their GLVP parts, and the twin keeps its rate and, at p99, stays within
    40 ms of the path's own one-way delay (what the impairment stage held each packet)."""
    if name not in WAN_PROFILES:
        pytest.skip(f"{name}: `make test-wan` runs every profile (WAN_PROFILES)")
    with netns.TwoPlaces(PROFILES[name], tag=f"v{name[:3]}", seed=7) as net, \
            Cell(tmp_path, netns=net.cell, gateway_host=netns.CELL_IP, extra_env={"GRASPLOOK_VIDEO": CAMERAS}) as cell:
        figures = in_namespace(net.operator, lambda: measure_twin_age.session(cell, net, 5.0, SUBPROTOCOL, True))
    print(f"{name} with both cameras: {figures}")
    assert figures["video_fps"] > 0 and figures["states_per_s"] > 0, figures
    if figures["host_stall_ms"] > 0:  # the host froze the cell (make test-stalls): no age can be judged
        pytest.skip(f"the daemon spent {figures['host_stall_ms']} ms in host stalls during the measurement")
    assert figures["states_per_s"] >= 45, figures
    assert figures["age_ms_p99"] <= figures["path_one_way_ms_p99"] + 40, figures
    assert figures["video_fps"] >= (5 if name != "poor" else 0.2), figures  # poor: degrading, not gone
    assert figures["replies_per_packet"] >= 0.9 and figures["accepted_over_sent_minus_loss"] >= 0.95, figures
