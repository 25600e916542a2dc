"""Video gives way on a degraded link (grasplook/remote/peer.py): no camera frame goes while
state.link says degraded, nor for VIDEO_RESUME_S after; on a healthy, idle link each goes."""

from grasplook.remote import peer as peer_module
from grasplook.remote.link import LinkMeter
from grasplook.remote.peer import CAMERA, LINK, VIDEO_RESUME_S, DaemonAddress, Peer

FRAME = b"GLV1" + bytes(100)


class Channel:
    readyState = "open"
    bufferedAmount = 0

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, message: bytes) -> None:
        self.sent.append(message)


def test_frames_stop_while_the_link_is_degraded_and_resume_after_it_has_been_well(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(peer_module.time, "monotonic", lambda: now[0])
    meter = LinkMeter(degraded_rtt_ms=150.0, degraded_loss=0.05, window_s=1.0)
    peer = Peer("p1", "operator", DaemonAddress("wss://127.0.0.1:1/twin", ("127.0.0.1", 9)), meter,
                camera_max_frame_bytes=65536, rtt_s=lambda: None)
    camera = peer.channels[CAMERA] = Channel()
    peer.channels[LINK] = Channel()             # the client echoes pings: the meter's own RTT
    meter.rtt_sample(0.02)
    peer._camera_frame(FRAME)
    assert camera.sent == [FRAME]               # healthy and idle: it goes
    for _ in range(9):
        meter.rtt_sample(0.4)                   # the round trip past degraded_rtt_ms
    peer._camera_frame(FRAME)
    assert len(camera.sent) == 1 and peer.counters.frames_skipped == 1
    for _ in range(9):
        meter.rtt_sample(0.02)                  # well again ...
    now[0] += VIDEO_RESUME_S / 2
    peer._camera_frame(FRAME)
    assert len(camera.sent) == 1                # ... but not for long enough
    now[0] += VIDEO_RESUME_S
    peer._camera_frame(FRAME)
    assert len(camera.sent) == 2 and peer.counters.frames_out == 2
