"""A loopback UDP relay with an impaired path: clients on one side, one server on the other.

    with UdpRelay(("127.0.0.1", daemon_port), profile("continental"), seed=1) as relay:
        client.sendto(packet, relay.address)        # reaches the server after the upstream impairment
        reply = client.recv(64)                     # the server's reply, after the downstream one
        relay.upstream.snapshot().delivered

Each client address gets its own socket towards the server (as a NAT would), so the server
sees one source per client and its replies find their way back. One thread moves every
datagram: it receives, asks the direction's `Impairment` (impairment.py) when the datagram
leaves, and sends it then (within ~0.1 ms: epoll to the last whole millisecond, then a
high-resolution sleep). Bounded: at most `max_clients` clients and `max_pending` datagrams
in flight; beyond either the datagram is dropped and counted (`overflow`).
"""

from __future__ import annotations

import heapq
import math
import selectors
import socket
import statistics
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from tests.net.impairment import Impairment, Profile

MAX_DATAGRAM = 65535
DELAYS_KEPT = 100_000  # per direction: the most recent applied delays, for measurement


@dataclass(frozen=True)
class DirectionStats:
    """One direction's counts at an instant. delays_s: the applied delays (departure - arrival,
    s) of the delivered datagrams, most recent DELAYS_KEPT."""

    received: int
    dropped: int  # lost by the impairment (loss, or the rate's queue)
    overflow: int  # dropped by the relay itself: too many clients or datagrams in flight
    delivered: int
    send_errors: int
    late_max_s: float  # the most a datagram left after its scheduled time
    delays_s: tuple[float, ...]

    @property
    def mean_delay_s(self) -> float:
        return statistics.fmean(self.delays_s) if self.delays_s else math.nan

    @property
    def jitter_s(self) -> float:
        return statistics.pstdev(self.delays_s) if len(self.delays_s) > 1 else math.nan


@dataclass
class _Direction:
    impairment: Impairment
    received: int = 0
    dropped: int = 0
    overflow: int = 0
    delivered: int = 0
    send_errors: int = 0
    late_max_s: float = 0.0
    delays_s: deque[float] = field(default_factory=lambda: deque(maxlen=DELAYS_KEPT))

    def snapshot(self) -> DirectionStats:
        return DirectionStats(self.received, self.dropped, self.overflow, self.delivered, self.send_errors,
                              self.late_max_s, tuple(self.delays_s))


class Direction:
    """Read-only view of one direction's counters (thread-safe snapshot)."""

    def __init__(self, state: _Direction, lock: threading.Lock) -> None:
        self._state, self._lock = state, lock

    def snapshot(self) -> DirectionStats:
        with self._lock:
            return self._state.snapshot()


class UdpRelay:
    """Relay between clients and *server* (host, port); `address` is where clients send.

    *upstream* impairs client -> server, *downstream* (default: the same profile) server -> client,
    each with its own random stream drawn from *seed*.
    """

    def __init__(self, server: tuple[str, int], upstream: Profile, downstream: Profile | None = None, *,
                 seed: int = 0, host: str = "127.0.0.1", max_clients: int = 64, max_pending: int = 20_000,
                 queue_limit_s: float = 0.1) -> None:
        self.server = server
        self.max_clients = max_clients
        self.max_pending = max_pending
        self._lock = threading.Lock()
        self._up = _Direction(Impairment(upstream, seed=f"{seed}/up", queue_limit_s=queue_limit_s))
        self._down = _Direction(Impairment(downstream or upstream, seed=f"{seed}/down", queue_limit_s=queue_limit_s))
        self.upstream = Direction(self._up, self._lock)
        self.downstream = Direction(self._down, self._lock)
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind((host, 0))
        self._front.setblocking(False)
        self.address: tuple[str, int] = self._front.getsockname()
        self._toward_server: dict[tuple[str, int], socket.socket] = {}  # client address -> its socket
        self._client_of: dict[socket.socket, tuple[str, int]] = {}
        self._pending: list[tuple[float, int, socket.socket, bytes, tuple[str, int], _Direction, float]] = []
        self._sequence = 0
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._front, selectors.EVENT_READ)
        self._selector.register(self._wake_r, selectors.EVENT_READ)
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=f"udp-relay-{self.address[1]}", daemon=True)
        self._error: BaseException | None = None

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._toward_server)

    def start(self) -> UdpRelay:
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread and close every socket; datagrams still in flight are discarded."""
        self._stopping = True
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        if self._thread.is_alive():
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise RuntimeError(f"udp relay {self.address} did not stop within {timeout_s} s")
        for s in (self._front, self._wake_r, self._wake_w, *self._client_of):
            s.close()
        self._selector.close()
        if self._error is not None:
            raise RuntimeError(f"udp relay {self.address} failed") from self._error

    def __enter__(self) -> UdpRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- the relay thread -----------------------------------------------------------------

    def _run(self) -> None:
        try:
            while not self._stopping:
                self._wait()
                self._send_due(time.monotonic())
        except BaseException as e:  # reported by stop(): a relay that died must not pass as a quiet link
            self._error = e

    def _wait(self) -> None:
        timeout_s = 0.2  # nothing pending: wake now and then anyway to see a stop
        if self._pending:
            timeout_s = max(0.0, self._pending[0][0] - time.monotonic())
        # epoll waits in whole milliseconds (rounding up): wait to the last whole one, sleep the rest
        events = self._selector.select(math.floor(timeout_s * 1000) / 1000)
        if not events and self._pending:
            rest_s = self._pending[0][0] - time.monotonic()
            if 0 < rest_s < 0.001:
                time.sleep(rest_s)
        for key, _ in events:
            sock = key.fileobj
            if sock is self._wake_r:
                self._wake_r.recv(64)
            elif sock is self._front:
                self._receive_from_clients()
            else:
                assert isinstance(sock, socket.socket)
                self._receive_from_server(sock)

    def _receive_from_clients(self) -> None:
        for _ in range(256):  # bounded per wake-up, so downstream datagrams are not starved
            try:
                data, client = self._front.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                return
            except OSError:
                continue  # e.g. an ICMP error queued on the socket: nothing to relay
            with self._lock:
                self._up.received += 1
                toward = self._toward_server.get(client)
                if toward is None:
                    if len(self._toward_server) >= self.max_clients:
                        self._up.overflow += 1
                        continue
                    toward = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    toward.bind((self.address[0], 0))
                    toward.setblocking(False)
                    self._toward_server[client] = toward
                    self._client_of[toward] = client
                    self._selector.register(toward, selectors.EVENT_READ)
            self._enqueue(self._up, data, toward, self.server)

    def _receive_from_server(self, toward: socket.socket) -> None:
        client = self._client_of[toward]
        for _ in range(256):
            try:
                data, source = toward.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                return
            except OSError:
                continue
            if source != self.server:
                continue  # not the server's: a relay forwards only the one conversation
            with self._lock:
                self._down.received += 1
            self._enqueue(self._down, data, self._front, client)

    def _enqueue(self, direction: _Direction, data: bytes, via: socket.socket, to: tuple[str, int]) -> None:
        now_s = time.monotonic()
        departure_s = direction.impairment.schedule(now_s, len(data))
        with self._lock:
            if departure_s is None:
                direction.dropped += 1
                return
            if len(self._pending) >= self.max_pending:
                direction.overflow += 1
                return
        self._sequence += 1
        heapq.heappush(self._pending, (departure_s, self._sequence, via, data, to, direction, now_s))

    def _send_due(self, now_s: float) -> None:
        while self._pending and self._pending[0][0] <= now_s:
            departure_s, _, via, data, to, direction, arrival_s = heapq.heappop(self._pending)
            try:
                via.sendto(data, to)
            except OSError:
                with self._lock:
                    direction.send_errors += 1
                continue
            with self._lock:
                direction.delivered += 1
                direction.delays_s.append(departure_s - arrival_s)
                direction.late_max_s = max(direction.late_max_s, now_s - departure_s)
