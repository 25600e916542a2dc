"""What a path between two places does to a packet: delay, jitter, loss and rate, as a pure model.

Sans-I/O, like the codecs: no sockets and no clocks inside. The caller passes the arrival time
and the size; `Impairment.schedule` answers the departure time, or None for a packet the path
loses. The loopback UDP relay (udp_relay.py) and the namespaced network's bridge (bridge.py)
both move bytes according to it, one `Impairment` per direction.

Figures, all one way unless the name says rtt:

- **delay**: `delay_s` is the mean one-way delay. A profile's round trip is twice it.
- **jitter**: `jitter_s` is the standard deviation of the one-way delay. A round trip crosses
  two independent directions, so a profile built from a round-trip spread uses spread / sqrt(2)
  one way, and the measured round trip then spreads by the profile's figure.
  - order-preserving (`reorder=False`, wired paths, LTE's in-order delivery): the delay drifts
    smoothly between random targets drawn every `jitter_period_s` (linear in between, each step
    limited to 0.9 of the period, so the delay falls at most 0.9 s per second and a later packet
    never departs before an earlier one, at any packet rate). The targets spread by
    jitter * sqrt(3/2), so the delay over time spreads by `jitter_s`.
  - reordering (`reorder=True`, Wi-Fi paths): each packet draws its own delay, independently;
    packets closer together than the spread overtake each other.
  Delays are never negative (the normal tail below zero is cut at zero).
- **loss**: `loss` is each packet's independent chance to be lost. Gilbert-Elliott adds bursts:
  a good and a bad state, switched per packet with `ge_p_good_to_bad` / `ge_p_bad_to_good`; in
  the bad state a packet is lost with `ge_loss_bad`. Its mean loss is
  p_gb / (p_gb + p_bg) * loss_bad, a run of losses lasts about 1 / (1 - (1 - p_bg) * loss_bad).
- **rate**: `rate_bit_s` is a bottleneck ahead of the delay: a packet waits for the link to be
  free, takes size * 8 / rate to send, and a packet that would wait longer than the queue's
  limit is dropped (a tail-drop queue, as tbf's `latency`).
"""

from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass

# Per-packet delay drift: the targets of order-preserving jitter are this many spreads apart in
# time (at least MIN_JITTER_PERIOD_S), so a step beyond 0.9 of the period is a > 3-sigma event.
JITTER_PERIOD_SPREADS = 6.0
MIN_JITTER_PERIOD_S = 0.02
MAX_FALL_PER_S = 0.9  # how fast order-preserving delay may fall (s per s): < 1 keeps the order
DEFAULT_QUEUE_LIMIT_S = 0.1  # the rate's queue: a packet that would wait longer is dropped


@dataclass(frozen=True)
class Profile:
    """One direction's impairment (one way). `rtt_s` and the constructors speak round trips."""

    name: str
    delay_s: float = 0.0
    jitter_s: float = 0.0
    reorder: bool = False
    loss: float = 0.0
    ge_p_good_to_bad: float = 0.0
    ge_p_bad_to_good: float = 1.0
    ge_loss_bad: float = 0.0
    rate_bit_s: float | None = None

    def __post_init__(self) -> None:
        if self.delay_s < 0 or self.jitter_s < 0:
            raise ValueError(f"profile {self.name!r}: delay_s and jitter_s must be >= 0")
        for field in ("loss", "ge_p_good_to_bad", "ge_p_bad_to_good", "ge_loss_bad"):
            if not 0.0 <= getattr(self, field) <= 1.0:
                raise ValueError(f"profile {self.name!r}: {field} must be a probability in [0, 1]")
        if self.ge_p_good_to_bad > 0 and self.ge_p_bad_to_good == 0:
            raise ValueError(f"profile {self.name!r}: ge_p_bad_to_good is 0: once bad, the path never recovers")
        if self.rate_bit_s is not None and self.rate_bit_s <= 0:
            raise ValueError(f"profile {self.name!r}: rate_bit_s must be > 0 or None")

    @property
    def rtt_s(self) -> float:
        """The round trip's mean when both directions have this profile."""
        return 2.0 * self.delay_s

    @property
    def rtt_jitter_s(self) -> float:
        """The round trip's standard deviation when both directions have this profile."""
        return math.sqrt(2.0) * self.jitter_s

    @property
    def ge_bad_fraction(self) -> float:
        """The fraction of packets that meet the Gilbert-Elliott bad state (its stationary probability)."""
        if self.ge_p_good_to_bad == 0:
            return 0.0
        return self.ge_p_good_to_bad / (self.ge_p_good_to_bad + self.ge_p_bad_to_good)

    @property
    def mean_loss(self) -> float:
        """The long-run fraction of packets lost (random and bursty together; the rate's queue not counted)."""
        return 1.0 - (1.0 - self.loss) * (1.0 - self.ge_bad_fraction * self.ge_loss_bad)

    @property
    def jitter_period_s(self) -> float:
        return max(MIN_JITTER_PERIOD_S, JITTER_PERIOD_SPREADS * self.jitter_s)

    def without_rate(self) -> Profile:
        """The same path with no rate limit (where tbf, not the model, sets the rate)."""
        return dataclasses.replace(self, rate_bit_s=None)


def from_rtt(name: str, rtt_s: float, jitter: float = 0.0, loss: float = 0.0, *, reorder: bool = False,
             rate_bit_s: float | None = None) -> Profile:
    """A profile from round-trip figures: *jitter* is the round trip's spread as a fraction of
    *rtt_s* (0.2 for "±20 %"), *loss* each direction's independent loss.

    >>> from_rtt("wan-100", 0.100, jitter=0.2, loss=0.01).delay_s
    0.05
    """
    return Profile(name, delay_s=rtt_s / 2.0, jitter_s=jitter * rtt_s / math.sqrt(2.0), reorder=reorder,
                   loss=loss, rate_bit_s=rate_bit_s)


def gilbert_elliott(mean_loss: float, mean_burst: float, loss_bad: float = 1.0) -> dict[str, float]:
    """The Gilbert-Elliott transition probabilities for a mean loss and a mean run of losses
    (packets), as Profile keyword arguments."""
    if not 0 < mean_loss < loss_bad <= 1:
        raise ValueError("need 0 < mean_loss < loss_bad <= 1")
    # A run of losses goes on while the path stays bad and loses again: q = (1 - p_bg) * loss_bad.
    q = 1.0 - 1.0 / mean_burst
    if not 0 <= q < loss_bad:
        raise ValueError(f"a mean burst of {mean_burst} packets needs loss_bad > {q:.3f}")
    p_bg = 1.0 - q / loss_bad
    bad = mean_loss / loss_bad
    p_gb = bad * p_bg / (1.0 - bad)
    return {"ge_p_good_to_bad": p_gb, "ge_p_bad_to_good": p_bg, "ge_loss_bad": loss_bad}


MBIT = 1e6

PROFILES: dict[str, Profile] = {
    p.name: p for p in (
        from_rtt("lan", 0.0005),
        from_rtt("metro", 0.010, loss=0.001),
        from_rtt("continental", 0.080, jitter=0.010 / 0.080, loss=0.01, rate_bit_s=20 * MBIT),
        dataclasses.replace(from_rtt("poor", 0.150, jitter=0.030 / 0.150, rate_bit_s=2 * MBIT),
                            **gilbert_elliott(0.03, mean_burst=3.0)),
    )
}


def profile(name: str) -> Profile:
    """A named profile (lan, metro, continental, poor)."""
    try:
        return PROFILES[name]
    except KeyError:
        raise KeyError(f"no network profile {name!r}; known: {', '.join(PROFILES)}") from None


class Impairment:
    """One direction of a path: `schedule(now_s, size_bytes)` for each packet, in arrival order.

    Deterministic for a seed and a sequence of calls. Not thread-safe: one caller per instance.
    """

    def __init__(self, profile: Profile, seed: int | str = 0, queue_limit_s: float = DEFAULT_QUEUE_LIMIT_S) -> None:
        self.profile = profile
        self.queue_limit_s = queue_limit_s
        self._random = random.Random(seed)
        self._last_now_s = -math.inf
        self._last_departure_s = -math.inf
        self._link_free_s = -math.inf
        self._bad = False
        # order-preserving jitter: the delay runs linearly from (t0, d0) to (t1, d1)
        self._knot0: tuple[float, float] | None = None
        self._knot1 = (0.0, 0.0)

    def schedule(self, now_s: float, size_bytes: int) -> float | None:
        """The departure time (s, same clock as *now_s*) of a packet of *size_bytes* arriving
        at *now_s*, or None when the path loses it."""
        if now_s < self._last_now_s:
            raise ValueError(f"arrivals must come in time order: {now_s} after {self._last_now_s}")
        if size_bytes < 0:
            raise ValueError(f"size_bytes must be >= 0, not {size_bytes}")
        self._last_now_s = now_s
        p = self.profile
        sent_s = now_s
        if p.rate_bit_s is not None:
            start_s = max(now_s, self._link_free_s)
            if start_s - now_s > self.queue_limit_s:
                return None  # the bottleneck's queue is full: tail drop
            sent_s = start_s + size_bytes * 8.0 / p.rate_bit_s
            self._link_free_s = sent_s
        if self._lost():
            return None
        if p.jitter_s == 0:
            departure_s = sent_s + p.delay_s
        elif p.reorder:
            return sent_s + max(0.0, self._random.gauss(p.delay_s, p.jitter_s))
        else:
            departure_s = sent_s + self._drifting_delay(sent_s)
        # The drift keeps the order by construction; max() only guards against rounding.
        departure_s = max(departure_s, self._last_departure_s)
        self._last_departure_s = departure_s
        return departure_s

    def _lost(self) -> bool:
        p = self.profile
        if p.ge_p_good_to_bad > 0:
            self._bad = (self._random.random() >= p.ge_p_bad_to_good) if self._bad \
                else (self._random.random() < p.ge_p_good_to_bad)
        bursty = self._bad and self._random.random() < p.ge_loss_bad
        return bursty or (p.loss > 0 and self._random.random() < p.loss)

    def _target(self, previous_s: float) -> float:
        p = self.profile
        period_s = p.jitter_period_s
        d = self._random.gauss(p.delay_s, p.jitter_s * math.sqrt(1.5))
        fall_max = MAX_FALL_PER_S * period_s
        return max(0.0, min(max(d, previous_s - fall_max), previous_s + fall_max))

    def _drifting_delay(self, t_s: float) -> float:
        p = self.profile
        period_s = p.jitter_period_s
        if self._knot0 is None or t_s - self._knot1[0] > 4 * period_s:
            # the first packet, or one after a long quiet spell: start afresh from a free draw
            # (every earlier packet has long departed; departure order is still guarded above)
            d0 = max(0.0, self._random.gauss(p.delay_s, p.jitter_s * math.sqrt(1.5)))
            self._knot0 = (t_s, d0)
            self._knot1 = (t_s + period_s, self._target(d0))
        while t_s >= self._knot1[0]:
            self._knot0 = self._knot1
            self._knot1 = (self._knot1[0] + period_s, self._target(self._knot1[1]))
        (t0, d0), (t1, d1) = self._knot0, self._knot1
        return d0 + (d1 - d0) * (t_s - t0) / (t1 - t0)
