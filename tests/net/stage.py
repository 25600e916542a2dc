"""The impairment stage of the namespaced network: a process of its own in the middle namespace.

    ip netns exec glm1 python -m tests.net.stage '{"up": {...Profile}, "down": {...}, "seed": 0}'

It opens the router's two TUN devices (`tup`: operator → cell, `tdown`: cell → operator),
holds each packet for as long as that direction's `Impairment` says (or drops it) and writes
it back into the same device, from where the router forwards it on. Its own process, so the
tests' threads never hold it up (the GIL would add milliseconds). Commands on stdin, one a
line, each answered with one JSON line: `cut 1` / `cut 0` (drop everything / carry again),
`counts`, `stop`.
"""

from __future__ import annotations

import collections
import fcntl
import heapq
import json
import math
import os
import selectors
import struct
import sys
import time
from dataclasses import asdict, dataclass

from tests.net.impairment import Impairment, Profile

TUNSETIFF = 0x400454CA
IFF_TUN, IFF_NO_PI = 0x0001, 0x1000
MAX_PENDING = 50_000
HELD_SAMPLES = 20_000
DEVICES = {"up": "tup", "down": "tdown"}


@dataclass
class StageCounts:
    received: int = 0
    dropped: int = 0    # by the impairment (loss)
    cut: int = 0        # while the link was cut
    delivered: int = 0
    late_max_s: float = 0.0  # the most a packet left after its time
    held_ms_p50: float | None = None  # the path's own one-way delay (queue, delay, jitter) over the
    held_ms_p99: float | None = None  # last HELD_SAMPLES packets it carried: what a sender with no queue would see


def open_tun(name: str) -> int:
    fd = os.open("/dev/net/tun", os.O_RDWR)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    os.set_blocking(fd, False)
    return fd


class ImpairmentStage:
    def __init__(self, impairments: dict[str, Impairment]) -> None:
        self.devices = {direction: (open_tun(DEVICES[direction]), imp) for direction, imp in impairments.items()}
        self.counts = {direction: StageCounts() for direction in impairments}
        self.held_s = {direction: collections.deque(maxlen=HELD_SAMPLES) for direction in impairments}
        self.cut = False
        self.pending: list[tuple[float, int, int, bytes, str]] = []
        self.sequence = 0
        self.selector = selectors.DefaultSelector()
        for direction, (fd, _) in self.devices.items():
            self.selector.register(fd, selectors.EVENT_READ, direction)
        os.set_blocking(sys.stdin.fileno(), False)
        self.selector.register(sys.stdin.fileno(), selectors.EVENT_READ, None)
        self._commands = b""
        self.stopping = False

    def run(self) -> None:
        while not self.stopping:
            timeout_s = 0.2
            if self.pending:
                timeout_s = max(0.0, self.pending[0][0] - time.monotonic())
            # epoll waits in whole milliseconds (rounding up): wait to the last whole one, sleep the rest
            events = self.selector.select(math.floor(timeout_s * 1000) / 1000)
            if not events and self.pending:
                rest_s = self.pending[0][0] - time.monotonic()
                if 0 < rest_s < 0.001:
                    time.sleep(rest_s)
            for key, _ in events:
                if key.data is None:
                    self._command()
                else:
                    self._receive(key.data)
            now = time.monotonic()
            while self.pending and self.pending[0][0] <= now:
                due_s, _, fd, packet, direction = heapq.heappop(self.pending)
                try:
                    os.write(fd, packet)
                except OSError:
                    continue
                counts = self.counts[direction]
                counts.delivered += 1
                counts.late_max_s = max(counts.late_max_s, now - due_s)

    def _receive(self, direction: str) -> None:
        fd, impairment = self.devices[direction]
        counts = self.counts[direction]
        for _ in range(256):
            try:
                packet = os.read(fd, 65536)
            except BlockingIOError:
                return
            counts.received += 1
            if self.cut:
                counts.cut += 1
                continue
            now_s = time.monotonic()
            departure_s = impairment.schedule(now_s, len(packet))
            if departure_s is None or len(self.pending) >= MAX_PENDING:
                counts.dropped += 1
                continue
            self.sequence += 1
            self.held_s[direction].append(departure_s - now_s)
            heapq.heappush(self.pending, (departure_s, self.sequence, fd, packet, direction))

    def _command(self) -> None:
        data = os.read(sys.stdin.fileno(), 4096)
        if not data:
            self.stopping = True
            return
        self._commands += data
        while b"\n" in self._commands:
            line, self._commands = self._commands.split(b"\n", 1)
            word, *args = line.decode().split()
            if word == "cut":
                self.cut = args == ["1"]
            elif word == "stop":
                self.stopping = True
            for direction, held_s in self.held_s.items():
                if held_s:
                    ordered = sorted(held_s)
                    counts = self.counts[direction]
                    counts.held_ms_p50 = round(ordered[len(ordered) // 2] * 1e3, 1)
                    counts.held_ms_p99 = round(ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))] * 1e3, 1)
            answer = {direction: asdict(c) for direction, c in self.counts.items()}
            sys.stdout.write(json.dumps(answer) + "\n")
            sys.stdout.flush()


def main() -> None:
    spec = json.loads(sys.argv[1])
    seed = spec.get("seed", 0)
    stage = ImpairmentStage({direction: Impairment(Profile(**spec[direction]), seed=f"{seed}/{direction}")
                             for direction in DEVICES})
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    stage.run()


if __name__ == "__main__":
    main()
