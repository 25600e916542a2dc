"""The link figures of one remote peer (``state.link``), sans-I/O: counts in, figures out.

- **rtt_ms**: the round trip of the peer connection: the median of the last RTT_SAMPLES echoes
  of the gateway's pings on the `link` channel (grasplook/remote/peer.py). A client that opens
  no `link` channel gets its SCTP association's smoothed RTT instead (RFC 4960 6.3.1), which
  runs high: measured here 146 ms on an 80 ms path (acknowledgements wait behind queued data).
- **loss**: the fraction of the operator's haptic packets that did not arrive, from the gaps in
  their sequence numbers (uplink: the direction that moves the arm), over the last window.
- **in_kbit_s / out_kbit_s**: data-channel payload received from / sent to the peer, over the
  last window.
- **degraded**: rtt or loss past ``[remote] degraded_rtt_ms`` / ``degraded_loss``.

Windows are ``[remote] report_interval_s`` long; the caller passes the time (s, monotonic).
"""

from __future__ import annotations

import statistics
from collections import deque
from dataclasses import dataclass, field

SEQ_MOD = 2 ** 32
RTT_SAMPLES = 9


@dataclass
class LinkMeter:
    degraded_rtt_ms: float
    degraded_loss: float
    window_s: float
    rtt_s: float | None = None
    _window_start_s: float | None = None
    _in_bytes: int = 0
    _out_bytes: int = 0
    _highest_seq: int | None = None
    _window_first_seq: int | None = None  # the highest seq when this window began
    _window_received: int = 0
    _figures: dict = field(default_factory=dict)
    _rtt_samples: deque = field(default_factory=lambda: deque(maxlen=RTT_SAMPLES))

    def rtt_sample(self, rtt_s: float) -> None:
        """One measured round trip (a ping's echo), s."""
        self._rtt_samples.append(rtt_s)
        self.rtt_s = statistics.median(self._rtt_samples)

    def received(self, size_bytes: int) -> None:
        self._in_bytes += size_bytes

    def sent(self, size_bytes: int) -> None:
        self._out_bytes += size_bytes

    def haptic_seq(self, seq: int) -> None:
        """One haptic packet's sequence number, as it arrived (any order)."""
        if self._highest_seq is None:
            self._highest_seq = self._window_first_seq = (seq - 1) % SEQ_MOD
        ahead = (seq - self._highest_seq) % SEQ_MOD
        if 0 < ahead < SEQ_MOD // 2:
            self._highest_seq = seq
        self._window_received += 1

    def figures(self, now_s: float) -> dict:
        """The figures of the last whole window (rolled over here when it is due)."""
        if self._window_start_s is None:
            self._window_start_s = now_s
            self._figures = self._make(None, None, None)
        elapsed_s = now_s - self._window_start_s
        if elapsed_s >= self.window_s:
            loss = None
            if self._highest_seq is not None and self._window_first_seq is not None:
                expected = (self._highest_seq - self._window_first_seq) % SEQ_MOD
                if expected > 0:
                    loss = max(0.0, min(1.0, 1.0 - self._window_received / expected))
            self._figures = self._make(loss, self._in_bytes * 8e-3 / elapsed_s, self._out_bytes * 8e-3 / elapsed_s)
            self._window_start_s = now_s
            self._in_bytes = self._out_bytes = self._window_received = 0
            self._window_first_seq = self._highest_seq
        else:
            self._figures["rtt_ms"] = self._rtt_ms()
            self._figures["degraded"] = self._degraded(self._figures["loss"])
        return self._figures

    def _rtt_ms(self) -> float | None:
        return None if self.rtt_s is None else round(self.rtt_s * 1e3, 2)

    def _degraded(self, loss: float | None) -> bool:
        rtt_ms = self._rtt_ms()
        return ((rtt_ms is not None and rtt_ms > self.degraded_rtt_ms)
                or (loss is not None and loss > self.degraded_loss))

    def _make(self, loss: float | None, in_kbit_s: float | None, out_kbit_s: float | None) -> dict:
        return {"rtt_ms": self._rtt_ms(), "loss": None if loss is None else round(loss, 4),
                "in_kbit_s": None if in_kbit_s is None else round(in_kbit_s, 1),
                "out_kbit_s": None if out_kbit_s is None else round(out_kbit_s, 1),
                "degraded": self._degraded(loss)}
