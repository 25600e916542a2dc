"""Video gives way to the twin: GLVP parts, the pacer, and a 2 Mbit/s link with both cameras on."""

import asyncio
import os
import statistics
import time

import pytest

from grasplook.twin.client import TwinClient
from grasplook.twin.pacing import VideoPacer
from grasplook.video.errors import FrameHeaderError
from grasplook.video.header import FrameAssembler, FrameHeader, encode_frame, is_frame_part, split_frame
from tests.twin.rate_relay import RateRelay
from tests.twin.test_server_compact import MovingScene, make_server
from tests.unstalled import Unstalled


def test_a_frame_in_parts_on_literal_bytes_and_back():
    frame = encode_frame(FrameHeader(2, 1.0, 2.0), b"\xff\xd8abc")  # 22 + 5 bytes
    parts = split_frame(frame, 7, 20)
    assert parts[0] == b"GLVP" + bytes([2, 0, 7, 0, 0, 0, 0, 0, 2, 0]) + frame[:20]
    assert parts[1] == b"GLVP" + bytes([2, 0, 7, 0, 0, 0, 1, 0, 2, 0]) + frame[20:]
    assembler = FrameAssembler()
    assert assembler.add(parts[0]) is None and is_frame_part(parts[1])
    whole = assembler.add(parts[1])
    assert whole is not None and whole.header == FrameHeader(2, 1.0, 2.0) and whole.jpeg == b"\xff\xd8abc"


def test_a_newer_frame_gives_up_the_unfinished_one_and_a_late_joiner_waits_for_a_first_part():
    frames = [encode_frame(FrameHeader(0, float(n), 0.0), b"\xff\xd8" + bytes(100)) for n in range(3)]
    a, b, c = (split_frame(f, n, 40) for n, f in enumerate(frames))
    assembler = FrameAssembler()
    assert assembler.add(a[1]) is None  # joined mid-frame
    assert assembler.add(a[2]) is None
    assert assembler.add(b[0]) is None and assembler.add(b[1]) is None
    got = [assembler.add(p) for p in c]
    assert all(g is None for g in got[:-1]) and got[-1].header.capture_monotonic_s == 2.0
    assert assembler.incomplete == 1
    with pytest.raises(FrameHeaderError):
        assembler.add(b"GLVP" + bytes([0, 0, 1, 0, 0, 0, 3, 0, 2, 0]))  # part 3 of 2


def test_the_pacer_holds_video_while_the_link_is_full_and_learns_its_rate():
    pacer = VideoPacer(min_budget_bytes=4096, target_delay_s=0.02)
    assert pacer.may_send(0.0, 0)
    pacer.wrote(30_000)
    assert not pacer.may_send(0.01, 30_000) and pacer.held == 1
    # 250 kB/s drain: after 0.1 s 25 kB are delivered and 5 kB still ahead.
    assert not pacer.may_send(0.1, 5_000)
    assert pacer.rate_bytes_s == pytest.approx(250_000, rel=0.05)
    assert pacer.budget_bytes == 5_000
    assert pacer.may_send(0.12, 4_000)
    wide = VideoPacer()
    wide.wrote(10_000_000)
    wide.observe(0.0, 0)
    wide.wrote(10_000_000)
    wide.observe(0.2, 0)  # a link that takes 50 MB/s: a budget for 10 ms of it, parts of 64 KiB
    assert wide.budget_bytes == 500_000 and wide.part_bytes == 65536
    wide.min_rtt_s = 0.1  # 100 ms of it is on the wire, not queued
    assert wide.budget_bytes == 5_500_000


def _percentile(values, p):
    values = sorted(values)
    return values[min(len(values) - 1, int(p / 100 * len(values)))]


@pytest.mark.timeout(40)
async def test_on_a_2_mbit_link_with_two_cameras_the_twin_keeps_its_rate_and_age():
    rate_bytes_s = 250_000  # 2 Mbit/s, the server -> client direction
    server = make_server(MovingScene())
    server.camera_ids = ("wrist", "isometric")
    await server.start()
    broadcast = asyncio.create_task(server.run_broadcast())
    jpeg = b"\xff\xd8" + os.urandom(27_000)  # the demo's 640x360 JPEGs: ~27 kB each, 15 fps per camera

    async def cameras():
        while True:
            for index in (0, 1):
                server.broadcast_camera(index, encode_frame(FrameHeader(index, time.monotonic(), time.time()), jpeg))
            await asyncio.sleep(1 / 15)

    video = asyncio.create_task(cameras())
    try:
        with RateRelay(("127.0.0.1", server.port), rate_bytes_s) as relay, Unstalled() as unstalled:
            async with TwinClient(f"ws://127.0.0.1:{relay.port}/twin", encoding="msgpack") as twin:
                for camera in server.camera_ids:
                    assert (await twin.camera(True, camera=camera))["type"] == "ack"
                await asyncio.sleep(1.0)  # the pacer learns the link
                twin.drain_states()
                unstalled.since_now()
                ages, t0, frames, dropped = [], time.monotonic(), 0, twin.dropped_states
                while time.monotonic() - t0 < 4.0:
                    state = await twin.next_state(timeout_s=2.0)
                    ages.append(time.monotonic() - state["t"])  # one process: one monotonic clock
                    while twin._frames:
                        twin._frames.popleft()
                        frames += 1
                elapsed = time.monotonic() - t0
        rate_hz, p50, p99 = len(ages) / elapsed, statistics.median(ages), _percentile(ages, 99)
        fps = frames / elapsed
        print(f"2 Mbit/s: twin {rate_hz:.1f}/s age p50 {p50 * 1e3:.1f} ms p99 {p99 * 1e3:.1f} ms; video {fps:.1f} fps")
        unstalled.or_skip()  # one process: a host stall froze server and client, the figures are its
        assert rate_hz > 47 and twin.dropped_states - dropped <= 2, (rate_hz, twin.dropped_states)
        assert p99 <= 0.040, (p50, p99)
        assert 1.0 < fps < 30.0  # the video took what was left (it offers 30 fps, the link takes about 8)
    finally:
        video.cancel()
        broadcast.cancel()
        await server.close()


async def test_the_link_reports_what_is_still_ahead_and_its_round_trip():
    from types import SimpleNamespace

    from grasplook.twin.link import min_rtt_s, unsent_bytes

    accepted = asyncio.get_running_loop().create_future()
    server = await asyncio.start_server(lambda r, w: accepted.set_result((r, w)), "127.0.0.1", 0)
    reader, writer = await asyncio.open_connection("127.0.0.1", server.sockets[0].getsockname()[1])
    peer_reader, peer_writer = await accepted
    try:
        connection = SimpleNamespace(transport=writer.transport)
        assert unsent_bytes(connection) == 0
        writer.write(b"x" * 4_000_000)  # the peer reads nothing: it stays ahead, in the kernel and here
        await asyncio.sleep(0.05)
        assert unsent_bytes(connection) > 1_000_000
        rtt = min_rtt_s(connection)
        assert rtt is not None and 0.0 <= rtt < 0.01  # loopback
        assert unsent_bytes(SimpleNamespace(transport=None)) == 0 and min_rtt_s(object()) is None
    finally:
        writer.transport.abort()
        peer_writer.close()
        server.close()
