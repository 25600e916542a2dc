"""Video over WebRTC gives way (grasplook/remote/video.py, peer.py): each frame as GLVP parts, a
part only onto an idle association under the pacer's budget, the newest frame of a camera
replacing its waiting one."""

import asyncio

import pytest

from grasplook.remote.link import LinkMeter
from grasplook.remote.peer import CAMERA, DaemonAddress, Peer
from grasplook.remote.video import DECREASE, INCREASE, MIN_BUDGET_BYTES, MIN_PART_BYTES, DelayBudget, PeerVideo
from grasplook.video.header import FrameAssembler, FrameHeader, encode_frame


def frame(camera: int, t_s: float, jpeg_bytes: int = 100) -> bytes:
    return encode_frame(FrameHeader(camera, t_s, 0.0), b"\xff\xd8" + bytes(jpeg_bytes))


class Channel:
    readyState = "open"
    bufferedAmount = 0

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, message: bytes) -> None:
        self.sent.append(message)


def frames_in(parts: list[bytes]) -> list:
    assembler = FrameAssembler()
    return [f for f in map(assembler.add, parts) if f is not None]


def idle(video: PeerVideo, unsent_bytes: int = 0):
    return video.next_part(idle=True, unsent_bytes=unsent_bytes)


def test_a_frame_goes_in_parts_and_only_onto_an_idle_association():
    video = PeerVideo(max_frame_bytes=65536)
    video.offer(frame(1, 5.0, jpeg_bytes=5000))
    assert video.next_part(idle=False, unsent_bytes=0) is None  # a state or reply waits
    parts = []
    while (part := idle(video)) is not None:
        parts.append(part)
    assert video.budget.part_bytes == 2048      # an eighth of the first budget
    assert len(parts) == 3 and all(len(p) <= 2048 + 14 for p in parts)
    (whole,) = frames_in(parts)
    assert whole.header == FrameHeader(1, 5.0, 0.0) and len(whole.jpeg) == 5002
    assert video.counters.frames_out == 1 and video.counters.parts_out == 3 and not video.pending


def test_the_budget_holds_parts_while_the_pipe_is_full():
    video = PeerVideo(max_frame_bytes=65536)
    video.offer(frame(0, 1.0))
    room = int(video.budget.budget_bytes) - video.budget.part_bytes  # this part's bytes too
    assert video.next_part(idle=True, unsent_bytes=room + 1) is None
    assert video.next_part(idle=True, unsent_bytes=room + 1, allowance_bytes=1) is not None  # the window's free share
    video.offer(frame(0, 2.0))
    assert idle(video, unsent_bytes=room) is not None


def test_the_budget_grows_on_an_empty_path_and_backs_off_once_a_round_trip_at_a_queue():
    budget = DelayBudget()
    start = budget.budget_bytes
    for i in range(10):                          # 1 s of pings at the path's own 80 ms
        budget.rtt_sample(i * 0.1, 0.080 + (i % 3) * 0.005)
    assert budget.budget_bytes == pytest.approx(start * INCREASE ** 10)
    grown = budget.budget_bytes
    budget.rtt_sample(1.0, 0.080 + 0.030)        # 30 ms of queue: between the two thresholds, held
    assert budget.budget_bytes == grown
    budget.rtt_sample(1.1, 0.080 + 0.060)        # a queue: down once ...
    budget.rtt_sample(1.15, 0.080 + 0.070)       # ... and not again within that round trip
    assert budget.budget_bytes == pytest.approx(grown * DECREASE) and budget.decreases == 1
    for i in range(7):                           # a standing queue, a round trip apart: down each time
        budget.rtt_sample(2.0 + i * 0.3, 0.300)
    assert budget.budget_bytes == pytest.approx(grown * DECREASE ** 8) and budget.decreases == 8
    budget.budget_bytes = MIN_BUDGET_BYTES + 1
    budget.rtt_sample(5.0, 0.300)                # never below the floor
    assert budget.budget_bytes == MIN_BUDGET_BYTES and budget.part_bytes == MIN_PART_BYTES


def test_the_newest_frame_of_a_camera_replaces_its_waiting_one_and_cameras_take_turns():
    video = PeerVideo(max_frame_bytes=65536)
    video.offer(frame(0, 1.0))
    video.offer(frame(1, 1.5))
    video.offer(frame(0, 2.0))   # camera 0's first frame had not started: replaced, keeps its turn
    video.offer(b"GLV1 but short")
    video.offer(frame(1, 3.0, jpeg_bytes=70000))  # over max_frame_bytes: refused, 1.5 still waits
    got = frames_in([p for p in iter(lambda: idle(video), None)])
    assert [(f.camera_index, f.header.capture_monotonic_s) for f in got] == [(0, 2.0), (1, 1.5)]
    assert video.counters.frames_skipped == 1 and video.counters.frames_refused == 2


def test_peer_holds_a_part_while_the_association_queues_and_sends_it_once_it_drains():
    async def scenario():
        backlog = [(1160, 4000)]                    # one chunk held back by SCTP's window
        peer = Peer("p2", "operator", DaemonAddress("wss://127.0.0.1:1/twin", ("127.0.0.1", 9)),
                    LinkMeter(degraded_rtt_ms=150.0, degraded_loss=0.05, window_s=1.0),
                    camera_max_frame_bytes=65536, rtt_s=lambda: None, sctp_backlog=lambda: backlog[0])
        camera = peer.channels[CAMERA] = Channel()
        peer._camera_frame(frame(0, 1.0))
        assert camera.sent == [] and peer.video.pending
        backlog[0] = (0, 0)                         # drained: the poll lets it out
        for _ in range(100):
            if camera.sent:
                break
            await asyncio.sleep(0.005)
        assert len(frames_in(camera.sent)) == 1
        await peer.close()

    asyncio.run(scenario())
