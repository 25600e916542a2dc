"""Video that gives way: when one connection may take its next video part (no sockets, no clocks).

A twin state and the camera frames share one websocket, so a state sent after a frame waits for
every byte of it. The server therefore lets a video part out only while the bytes still ahead on
the connection — its transport's buffer plus what the kernel holds unsent or unacknowledged — are
under a budget: ``max(min_budget_bytes, rate * (min_rtt + target_delay_s))``, ``rate`` being the
bytes per second the peer is measured to take (:meth:`VideoPacer.observe`) and ``min_rtt`` the
connection's smallest round trip (TCP_INFO): ``rate * min_rtt`` bytes are on the wire, not queued.
On a wide link the budget is large and video flows at its full rate; on a narrow one the video's
frame rate drops (newest frame wins per camera) and a state waits behind at most about
``target_delay_s`` of video plus one part, whose size follows the rate (:attr:`part_bytes`).
"""

from __future__ import annotations

from dataclasses import dataclass

MIN_BUDGET_BYTES = 3000
TARGET_DELAY_S = 0.01   # the video queued ahead of a state, at the measured rate
PART_DELAY_S = 0.005    # compact connections get frames in parts this long at the rate (video/header.py)
MIN_PART_BYTES = 1400
MAX_PART_BYTES = 65536
WINDOW_S = 0.1          # the rate is measured over windows of this length


@dataclass
class VideoPacer:
    min_budget_bytes: int = MIN_BUDGET_BYTES
    target_delay_s: float = TARGET_DELAY_S
    rate_bytes_s: float = 0.0   # what the peer is measured to take
    min_rtt_s: float = 0.0      # the connection's smallest round trip (0: unknown)
    written: int = 0            # bytes handed to the connection, all messages
    held: int = 0               # video parts held back for the link
    _mark_t: float | None = None
    _mark_delivered: int = 0

    def wrote(self, n_bytes: int) -> None:
        self.written += n_bytes

    def observe(self, now_s: float, unsent_bytes: int) -> None:
        """``unsent_bytes``: what is still ahead on the connection now (transport + kernel)."""
        delivered = self.written - unsent_bytes
        if self._mark_t is None:
            self._mark_t, self._mark_delivered = now_s, delivered
            return
        dt = now_s - self._mark_t
        if dt < WINDOW_S:
            return
        rate = max(0.0, (delivered - self._mark_delivered) / dt)
        if unsent_bytes > 0:  # the link was the limit: this is what it takes
            self.rate_bytes_s = rate if self.rate_bytes_s == 0.0 else 0.5 * self.rate_bytes_s + 0.5 * rate
        else:                 # it took all we gave: at least this much
            self.rate_bytes_s = max(self.rate_bytes_s, rate)
        self._mark_t, self._mark_delivered = now_s, delivered

    @property
    def budget_bytes(self) -> int:
        return max(self.min_budget_bytes, int(self.rate_bytes_s * (self.min_rtt_s + self.target_delay_s)))

    @property
    def part_bytes(self) -> int:
        return min(MAX_PART_BYTES, max(MIN_PART_BYTES, int(self.rate_bytes_s * PART_DELAY_S)))

    def may_send(self, now_s: float, unsent_bytes: int, min_rtt_s: float | None = None) -> bool:
        """Whether a video part may go now; counts the parts held back."""
        if min_rtt_s is not None:
            self.min_rtt_s = min_rtt_s
        self.observe(now_s, unsent_bytes)
        if unsent_bytes < self.budget_bytes:
            return True
        self.held += 1
        return False
