"""How the gateway's SCTP association sends: a window floor for the twin and the force replies,
and FORWARD TSNs paced (aiortc's association, by its internals).

Every data channel of a peer shares one SCTP association.

**The window.** SCTP's congestion control is a window of bytes in flight (RFC 9260 7.2): after
a loss it halves, never below four packets (4 × 1160 bytes of user data in aiortc), and grows
by one packet per round trip only while it is fully used. On a long lossy path that floor is a
rate: 4 640 bytes per round trip, 29 kB/s at 160 ms, about what the twin (50 states/s) and the
GLF1 replies (200-1 000 /s) need together. Under `poor` (150 ms RTT, 3 % bursty loss) the window
sat on its floor and the twin and the replies queued in aiortc a third of the time. So the
window is kept at least ``HEADROOM`` times what that essential traffic puts in flight — its
measured rate times the round trip (the pings' median; SCTP's own estimate until there is one)
— capped at ``MAX_FLOOR_BYTES``. That traffic is application-limited and small; on a link too
narrow even for it the unordered channels lose states (newest wins) rather than queue them.
While a camera is on, the floor also holds the video's budget (grasplook/remote/video.py): a
window sized by the queueing delay the pings see rather than by SCTP's halving at each random
loss, which video never fills past its budget, so the twin's and the replies' share stays free.

**FORWARD TSN.** A message on an unordered channel without retransmissions that is lost is
abandoned, and the receiver is told to skip it with a FORWARD TSN (RFC 3758). aiortc sends one
on every acknowledgement until the peer has acknowledged it: at 200-1 000 acknowledgements a
second and a 150 ms round trip, 30-150 FORWARD TSNs per lost packet, each its own packet, each
answered by an acknowledgement. Measured under `poor`: 1 046 packets/s and 1 Mbit/s on the
wire for 250 kbit/s of messages, tbf's 2 Mbit/s queue full (100 ms) whenever the jitter bunched
packets, and every message 90 ms later than the path itself. The newest FORWARD TSN carries
everything the earlier ones did, so at most one goes each ``FORWARD_TSN_INTERVAL_S``; the one
held back goes at the end of the interval. Nothing waits on it: an unordered message is
delivered the moment it arrives.

aiortc 1.16 (pinned in pyproject.toml) has no setting for either; both are applied by wrapping
the association's ``_transmit`` — every decision to send passes through it — and checked by
tests/remote/test_sctp_sender.py against the real association. Without those internals the
gateway logs it once and sends as aiortc does.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from typing import Any, Callable

log = logging.getLogger("grasplook.remote")

USERDATA_BYTES = 1160        # aiortc's DATA chunk payload (one packet of user data)
MIN_FLOOR_BYTES = 4 * USERDATA_BYTES  # SCTP's own floor after a loss
MAX_FLOOR_BYTES = 64 * USERDATA_BYTES
HEADROOM = 2.0
RATE_WINDOW_S = 1.0
FORWARD_TSN_INTERVAL_S = 0.05
_INTERNALS = ("_cwnd", "_transmit", "_srtt", "_forward_tsn_chunk")


class EssentialRate:
    """Bytes per second of the traffic the floor is for, over the last RATE_WINDOW_S (no clocks:
    the caller passes its monotonic time)."""

    def __init__(self, window_s: float = RATE_WINDOW_S) -> None:
        self.window_s = window_s
        self._sends: deque[tuple[float, int]] = deque()
        self._bytes = 0

    def add(self, now_s: float, n_bytes: int) -> None:
        self._sends.append((now_s, n_bytes))
        self._bytes += n_bytes
        self._expire(now_s)

    def bytes_per_s(self, now_s: float) -> float:
        self._expire(now_s)
        return self._bytes / self.window_s

    def _expire(self, now_s: float) -> None:
        while self._sends and self._sends[0][0] < now_s - self.window_s:
            self._bytes -= self._sends.popleft()[1]


def floor_bytes(rate_bytes_s: float, srtt_s: float | None) -> int:
    """The window the essential traffic needs: HEADROOM × rate × round trip, within SCTP's own
    floor and MAX_FLOOR_BYTES (SCTP's floor while the round trip is not yet measured)."""
    if srtt_s is None or srtt_s <= 0 or rate_bytes_s <= 0:
        return MIN_FLOOR_BYTES
    return int(min(MAX_FLOOR_BYTES, max(MIN_FLOOR_BYTES, HEADROOM * rate_bytes_s * srtt_s)))


def tune(association: Any, floor: Callable[[float | None], int]) -> bool:
    """Before each transmission, lift ``association._cwnd`` to ``floor(srtt_s)`` if below it, and
    hold a FORWARD TSN back if one went less than FORWARD_TSN_INTERVAL_S ago. False (and a
    warning) where the association lacks the internals this relies on."""
    if not all(hasattr(association, name) for name in _INTERNALS):
        log.warning("this aiortc's SCTP association has no %s: its window floor and FORWARD TSN pacing are "
                    "off (on a long lossy link states may queue behind SCTP)", "/".join(_INTERNALS))
        return False
    transmit = association._transmit
    loop = asyncio.get_running_loop()
    next_forward_tsn_s = 0.0
    retry_pending = False

    async def tuned_transmit() -> None:
        nonlocal next_forward_tsn_s, retry_pending
        association._cwnd = max(association._cwnd, floor(association._srtt))
        held = None
        if association._forward_tsn_chunk is not None:
            now_s = loop.time()
            if now_s < next_forward_tsn_s:
                held, association._forward_tsn_chunk = association._forward_tsn_chunk, None
                if not retry_pending:
                    retry_pending = True
                    loop.call_at(next_forward_tsn_s, send_held)
            else:
                next_forward_tsn_s = now_s + FORWARD_TSN_INTERVAL_S
        try:
            await transmit()
        finally:
            if held is not None and association._forward_tsn_chunk is None:
                association._forward_tsn_chunk = held  # unless a newer one replaced it meanwhile

    def send_held() -> None:
        nonlocal retry_pending
        retry_pending = False
        if association._forward_tsn_chunk is not None and association.state == "connected":
            asyncio.ensure_future(tuned_transmit()).add_done_callback(_log_failure)

    association._transmit = tuned_transmit
    return True


def _log_failure(task: asyncio.Future) -> None:
    if not task.cancelled() and task.exception() is not None:  # the association closed meanwhile
        log.debug("a held FORWARD TSN could not go: %s", task.exception())
