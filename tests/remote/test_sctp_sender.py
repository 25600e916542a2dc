"""The gateway's SCTP window floor (grasplook/remote/sctp_sender.py): its arithmetic, the rate it
is sized from, and — on a real aiortc association between two peers on loopback — that a window
cut to one packet (as after SCTP's retransmission timeout) is lifted before the next send."""

import asyncio
import logging

import pytest
from aiortc import RTCPeerConnection

from grasplook.remote.sctp_sender import (
    FORWARD_TSN_INTERVAL_S,
    HEADROOM,
    MAX_FLOOR_BYTES,
    MIN_FLOOR_BYTES,
    USERDATA_BYTES,
    EssentialRate,
    floor_bytes,
    tune,
)


def test_the_floor_is_headroom_times_what_the_essential_traffic_puts_in_flight():
    assert floor_bytes(30_000.0, None) == MIN_FLOOR_BYTES        # no round trip measured yet
    assert floor_bytes(0.0, 0.2) == MIN_FLOOR_BYTES
    assert floor_bytes(30_000.0, 0.16) == int(HEADROOM * 30_000 * 0.16)  # 9 600 bytes
    assert floor_bytes(1e7, 1.0) == MAX_FLOOR_BYTES
    assert floor_bytes(1_000.0, 0.01) == MIN_FLOOR_BYTES


def test_the_essential_rate_counts_the_last_second_only():
    rate = EssentialRate(window_s=1.0)
    for i in range(100):
        rate.add(i * 0.01, 44)       # 100 replies of 44 bytes over one second
    assert rate.bytes_per_s(0.99) == pytest.approx(4400)
    assert rate.bytes_per_s(1.505) == pytest.approx(2200, rel=0.05)
    assert rate.bytes_per_s(3.0) == 0


async def test_without_aiortcs_internals_the_tuning_is_off_and_says_so(caplog):
    with caplog.at_level(logging.WARNING, logger="grasplook.remote"):
        assert tune(object(), lambda srtt_s: 10_000) is False
    assert "window floor and FORWARD TSN pacing are off" in caplog.text


async def connected_pair() -> tuple[RTCPeerConnection, RTCPeerConnection, object, asyncio.Queue]:
    offerer, answerer = RTCPeerConnection(), RTCPeerConnection()
    channel = offerer.createDataChannel("twin", ordered=False, maxRetransmits=0)
    received: asyncio.Queue = asyncio.Queue()
    answerer.on("datachannel", lambda ch: ch.on("message", received.put_nowait))
    opened = asyncio.Event()
    channel.on("open", opened.set)
    await offerer.setLocalDescription(await offerer.createOffer())
    await answerer.setRemoteDescription(offerer.localDescription)
    await answerer.setLocalDescription(await answerer.createAnswer())
    await offerer.setRemoteDescription(answerer.localDescription)
    await asyncio.wait_for(opened.wait(), 20)
    return offerer, answerer, channel, received


async def flight_at_first_sack(with_floor: bool) -> tuple[int, list]:
    """Bytes in flight when the first acknowledgement comes back, after the window was cut to one
    packet (what a T3 expiry leaves, RFC 9260 7.2.3) and 20 messages of 1000 bytes were sent."""
    offerer, answerer, channel, received = await connected_pair()
    try:
        association = offerer.sctp
        asked: list = []
        if with_floor:
            assert tune(association, lambda srtt_s: asked.append(srtt_s) or 12 * USERDATA_BYTES)
        first: list[int] = []
        receive_sack = association._receive_sack_chunk

        async def spy(chunk):
            if not first:
                first.append(association._flight_size)
            await receive_sack(chunk)

        association._receive_sack_chunk = spy
        association._cwnd = USERDATA_BYTES
        for i in range(20):
            channel.send(bytes([i]) * 1000)
        got = [await asyncio.wait_for(received.get(), 10) for _ in range(20)]
        assert sorted(m[0] for m in got) == list(range(20))  # all of them, with or without the floor
        return first[0], asked
    finally:
        await offerer.close()
        await answerer.close()


@pytest.mark.timeout(60)
async def test_a_collapsed_window_is_lifted_to_the_floor_on_a_real_association():
    without, _ = await flight_at_first_sack(with_floor=False)
    lifted, asked = await flight_at_first_sack(with_floor=True)
    assert without <= 2000               # SCTP's own window of 1 160 bytes: the rest waits a round trip
    assert lifted >= 4000 and asked      # the floor: a full burst (SCTP's limit, 4 packets) at once


class FakeAssociation:
    """What tune() touches, with aiortc's habit: _transmit sends a pending FORWARD TSN and clears it."""

    state = "connected"

    def __init__(self) -> None:
        self._cwnd, self._srtt, self._forward_tsn_chunk = 4640, 0.15, None
        self.forward_tsns_sent: list[tuple[float, object]] = []

    async def _transmit(self) -> None:
        if self._forward_tsn_chunk is not None:
            self.forward_tsns_sent.append((asyncio.get_running_loop().time(), self._forward_tsn_chunk))
            self._forward_tsn_chunk = None


async def test_forward_tsns_go_at_most_once_an_interval_and_the_newest_held_one_goes_at_its_end():
    association = FakeAssociation()
    assert tune(association, lambda srtt_s: 4640)
    loop = asyncio.get_running_loop()
    start = loop.time()
    for n in range(40):                       # an acknowledgement every 2.5 ms, each asking for one
        association._forward_tsn_chunk = f"cumulative {n}"
        await association._transmit()
        await asyncio.sleep(0.0025)
    await asyncio.sleep(FORWARD_TSN_INTERVAL_S * 1.5)
    times = [t - start for t, _ in association.forward_tsns_sent]
    sent = [chunk for _, chunk in association.forward_tsns_sent]
    assert sent[0] == "cumulative 0" and sent[-1] == "cumulative 39"  # the first at once, the newest last
    assert 2 <= len(sent) <= 4                # 100 ms of asking: one each 50 ms, not 40
    assert all(b - a >= FORWARD_TSN_INTERVAL_S * 0.9 for a, b in zip(times, times[1:]))
    assert association._forward_tsn_chunk is None


async def test_a_lost_message_is_still_skipped_by_the_receiver_through_the_paced_forward_tsn():
    offerer, answerer, channel, received = await connected_pair()
    try:
        association = offerer.sctp
        assert tune(association, lambda srtt_s: 4640)
        send_chunk, dropped = association._send_chunk, []

        async def lossy(chunk):                # the path loses the 5th message's only transmission
            if getattr(chunk, "user_data", None) == b"\x05" * 100 and not dropped:
                dropped.append(chunk.tsn)
                return
            await send_chunk(chunk)

        association._send_chunk = lossy
        for i in range(12):
            channel.send(bytes([i]) * 100)
            await asyncio.sleep(0.005)
        got = {(await asyncio.wait_for(received.get(), 10))[0] for _ in range(11)}
        assert got == set(range(12)) - {5} and dropped
        for _ in range(200):                   # the receiver's cumulative point passes the lost TSN
            cumulative = answerer.sctp._last_received_tsn
            if cumulative is not None and (cumulative - dropped[0]) % 2**32 < 2**31:
                break
            await asyncio.sleep(0.01)
        else:
            pytest.fail("no FORWARD TSN reached the receiver")
    finally:
        await offerer.close()
        await answerer.close()
