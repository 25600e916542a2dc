"""The camera frames bound for one remote peer, let out as GLVP parts one at a time (sans-I/O).

A whole JPEG frame (30-60 kB) handed to the peer's SCTP association went out back to back: a
twin state or GLF1 reply sent after it waited for every byte (160 ms for 40 kB at 2 Mbit/s),
and it took the congestion window from both. So, as on the websocket (grasplook/twin/pacing.py),
each frame is cut into GLVP parts (grasplook/video/header.py, the compact websocket's parts), and
a part goes only when

- nothing else waits on the association (no channel's buffer, nothing held back by SCTP's window):
  a state or reply never waits behind more than the one part ahead of it;
- the bytes ahead on the association (queued plus in flight), with this part, stay within the
  video's budget plus the share of SCTP's window that the twin and the replies leave free
  (*allowance*, grasplook/remote/sctp_sender.py): the window is lifted to hold both, so video
  never fills it and a state or reply never waits for it;
- the budget follows the link's queueing delay, as WebRTC's own media does, from the gateway's
  pings (each round trip above the smallest of the last BASE_SAMPLES): it grows by INCREASE
  while that delay is under INCREASE_BELOW_S and shrinks by DECREASE, at most once a round trip,
  when it is over DECREASE_ABOVE_S. So video fills the pipe and backs off at the first queue in
  the network, before the twin waits behind it; a link's random loss (no queue) does not stop it,
  as SCTP's loss-driven window would.

So on a narrow or lossy link the video's frame rate falls (and a frame with one part lost is
lost) while the twin keeps its rate and age: under `poor` with both cameras on, the twin's age
stayed within 7 ms of the path's own one-way delay at p50 and p99, the video at 0.7 frames/s
and 1-2 s old; on `continental` the video ran at 20 frames/s beside it (docs/remote.md). An
earlier rule that stopped video whenever ``state.link`` said degraded is gone: it was there for
whole frames, and left `poor` with no video at all.

Each camera has at most one frame waiting besides the one going out; a newer frame replaces it
(the newest wins, none queues behind another of the same camera).
"""

from __future__ import annotations

from collections import defaultdict, deque
from dataclasses import dataclass, field

from grasplook.video.errors import FrameHeaderError
from grasplook.video.header import FrameHeader, split_frame

BASE_SAMPLES = 20           # 2 s of pings: the path's own round trip is the smallest of them
INCREASE_BELOW_S = 0.020    # queueing delay under which the budget grows ...
INCREASE = 1.15             # ... by this much each ping
DECREASE_ABOVE_S = 0.040    # queueing delay over which it shrinks ...
DECREASE = 0.85             # ... by this much, at most once a round trip
INITIAL_BUDGET_BYTES = 16_384
MIN_BUDGET_BYTES = 3_000
MAX_BUDGET_BYTES = 262_144    # 20 Mbit/s for 100 ms
MIN_PART_BYTES = 1_146      # one SCTP DATA chunk of aiortc's (1 160 bytes) with the part's header
MAX_PART_BYTES = 4 * 1_160 - 14  # SCTP sends at most 4 packets at once (its burst limit): a bigger part
                                  # would wait in its queue, a state behind it


@dataclass
class DelayBudget:
    """The bytes video may keep ahead on the association, from the link's queueing delay."""

    budget_bytes: float = INITIAL_BUDGET_BYTES
    decreases: int = 0
    _rtts: deque = field(default_factory=lambda: deque(maxlen=BASE_SAMPLES))
    _next_decrease_s: float = 0.0

    def rtt_sample(self, now_s: float, rtt_s: float) -> None:
        self._rtts.append(rtt_s)
        queueing_s = rtt_s - min(self._rtts)
        if queueing_s > DECREASE_ABOVE_S:
            if now_s >= self._next_decrease_s:
                self.budget_bytes = max(MIN_BUDGET_BYTES, self.budget_bytes * DECREASE)
                self._next_decrease_s = now_s + rtt_s
                self.decreases += 1
        elif queueing_s < INCREASE_BELOW_S:
            self.budget_bytes = min(MAX_BUDGET_BYTES, self.budget_bytes * INCREASE)

    @property
    def part_bytes(self) -> int:
        return int(min(MAX_PART_BYTES, max(MIN_PART_BYTES, self.budget_bytes / 8)))


@dataclass
class VideoCounters:
    frames_out: int = 0      # whose last part went
    frames_skipped: int = 0  # replaced by a newer frame of the same camera before they started
    frames_refused: int = 0  # over camera_max_frame_bytes, or not a GLV1 frame
    parts_out: int = 0


@dataclass
class PeerVideo:
    max_frame_bytes: int
    budget: DelayBudget = field(default_factory=DelayBudget)
    counters: VideoCounters = field(default_factory=VideoCounters)
    _waiting: dict[int, bytes] = field(default_factory=dict)  # camera -> its newest frame not started
    _parts: list[bytes] = field(default_factory=list)         # the frame going out, next part last
    _numbers: dict[int, int] = field(default_factory=lambda: defaultdict(int))

    def offer(self, frame: bytes) -> None:
        """A GLV1 frame from the daemon's websocket."""
        try:
            camera = FrameHeader.parse(frame).camera_index
        except FrameHeaderError:
            self.counters.frames_refused += 1
            return
        if len(frame) > self.max_frame_bytes:
            self.counters.frames_refused += 1
            return
        if camera in self._waiting:
            self.counters.frames_skipped += 1
        self._waiting[camera] = frame

    @property
    def pending(self) -> bool:
        return bool(self._parts or self._waiting)

    def next_part(self, *, idle: bool, unsent_bytes: int, allowance_bytes: int = 0) -> bytes | None:
        """The part to send now, or None (nothing to send, or the link has no room for video).
        *idle*: nothing queued on the association; *unsent_bytes*: queued plus in flight."""
        if not self.pending or not idle:
            return None
        if unsent_bytes + self.budget.part_bytes > self.budget.budget_bytes + allowance_bytes:
            return None
        if not self._parts:
            camera = next(iter(self._waiting))  # the camera waiting longest first: cameras take turns
            frame = self._waiting.pop(camera)
            self._numbers[camera] += 1
            self._parts = split_frame(frame, self._numbers[camera], self.budget.part_bytes)[::-1]
        part = self._parts.pop()
        self.counters.parts_out += 1
        if not self._parts:
            self.counters.frames_out += 1
        return part
