"""Per-source sequence tracking and staleness for haptic packets, sans-I/O.

One `HapticTracker` owns the "current sample" the control loop reads. Rules:

- One source drives at a time. A packet from another source is dropped
  (`source_change`) while the current source is fresh; once the current source
  has been stale for `stale_s`, the next valid packet from any source takes over
  (and the control loop disengages on the change, see teleop.control).
- Sequence numbers: a packet whose seq is not "after" the last accepted one
  (serial-number arithmetic, RFC 1982, so the 2^32 wrap is handled) is dropped as
  `duplicate` (equal) or `reordered` (behind).
- A packet older than `stale_s` by the sender's own clock relative to the newest
  packet accepted from that source is dropped as `stale`.
- One input device at a time: the haptic endpoints (sources ``udp:``/``tcp:``) or a WebXR
  controller on the twin websocket (``xr:``). A packet from the device not selected is
  dropped (`not_selected_input`); only `select()` (the twin's select_input) switches.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from grasplook.haptic.packet import HapticPacket

_HALF = 1 << 31
INPUT_DEVICES = ("haptic", "xr")
XR_SOURCE_PREFIX = "xr:"


def input_device_of(source: str) -> str:
    """"xr" for a twin-websocket controller source, "haptic" for the UDP/TCP endpoints."""
    return "xr" if source.startswith(XR_SOURCE_PREFIX) else "haptic"


def seq_after(a: int, b: int) -> bool:
    """True when uint32 sequence number `a` comes after `b` (RFC 1982 arithmetic)."""
    diff = (a - b) & 0xFFFFFFFF
    return diff != 0 and diff < _HALF


@dataclass(frozen=True, slots=True)
class HapticSample:
    packet: HapticPacket
    source: str          # "udp:127.0.0.1:40000" / "tcp:127.0.0.1:40002"
    received_s: float    # local monotonic time of arrival


class HapticTracker:
    def __init__(self, stale_s: float, input_device: str = "haptic") -> None:
        if input_device not in INPUT_DEVICES:
            raise ValueError(f"input_device must be one of {INPUT_DEVICES}, not {input_device!r}")
        self.stale_s = stale_s
        self.input_device = input_device
        self.latest: HapticSample | None = None
        self.accepted = 0
        self.dropped: Counter[str] = Counter()
        self.last_drop: str | None = None  # the newest drop's reason
        self._last_seq: dict[str, int] = {}

    def drop(self, reason: str) -> None:
        self.dropped[reason] += 1
        self.last_drop = reason

    def offer(self, packet: HapticPacket, source: str, now_s: float) -> HapticSample | None:
        """Accept or drop `packet`; return the new current sample when accepted."""
        if input_device_of(source) != self.input_device:
            self.drop("not_selected_input")
            return None
        latest = self.latest
        if latest is not None and latest.source != source and now_s - latest.received_s < self.stale_s:
            self.drop("source_change")
            return None
        last_seq = self._last_seq.get(source)
        if last_seq is not None and not seq_after(packet.seq, last_seq):
            self.drop("duplicate" if packet.seq == last_seq else "reordered")
            return None
        if latest is not None and latest.source == source and packet.t_s < latest.packet.t_s - self.stale_s:
            self.drop("stale")
            return None
        self._last_seq[source] = packet.seq
        sample = HapticSample(packet, source, now_s)
        self.latest = sample
        self.accepted += 1
        return sample

    def select(self, input_device: str) -> bool:
        """Let `input_device` drive from now on; True when that is a change. The current sample
        is forgotten, so the control loop sees no fresh input (and disengages) until the new
        device sends."""
        if input_device not in INPUT_DEVICES:
            raise ValueError(f"input device must be one of {', '.join(INPUT_DEVICES)}, not {input_device!r}")
        if input_device == self.input_device:
            return False
        self.input_device = input_device
        self.latest = None
        return True

    def fresh(self, now_s: float) -> HapticSample | None:
        """The current sample if it arrived within `stale_s`, else None."""
        latest = self.latest
        if latest is None or now_s - latest.received_s > self.stale_s:
            return None
        return latest

    def forget_source(self, source: str) -> None:
        """A TCP sender disconnected: its next connection starts a new sequence."""
        self._last_seq.pop(source, None)
