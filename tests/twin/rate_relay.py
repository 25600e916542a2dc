"""A loopback TCP relay whose server → client direction is rate-limited, for tests of a narrow link.

    with RateRelay(("127.0.0.1", server_port), rate_bytes_s=250_000) as relay:
        url = f"ws://127.0.0.1:{relay.port}/twin"

Each accepted connection gets two threads: client → server copied as it comes, server → client
paced to ``rate_bytes_s``. The relay's upstream socket has a small receive buffer so that what the
link has not carried yet stays unacknowledged at the server, as behind a real bottleneck's queue
(a big buffer here would hide the queue from the server's socket).
"""

from __future__ import annotations

import socket
import threading
import time

UPSTREAM_RCVBUF = 1024  # the kernel makes it its minimum, about 2 kB
READ_BYTES = 1448  # one Ethernet MSS at a time


class RateRelay:
    def __init__(self, upstream: tuple[str, int], rate_bytes_s: float) -> None:
        self.upstream = upstream
        self.rate_bytes_s = rate_bytes_s
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.2)
        self.port = self._listener.getsockname()[1]
        self._stop = threading.Event()
        self._sockets: list[socket.socket] = []
        self._threads = [threading.Thread(target=self._accept, name="rate-relay-accept", daemon=True)]

    def __enter__(self) -> RateRelay:
        self._threads[0].start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        for sock in self._sockets:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            sock.close()
        self._listener.close()
        for thread in self._threads:
            thread.join(timeout=2.0)

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                down, _ = self._listener.accept()
            except (TimeoutError, OSError):
                continue
            up = socket.socket()
            up.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UPSTREAM_RCVBUF)
            up.connect(self.upstream)
            for sock in (up, down):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._sockets += [up, down]
            for target, args in ((self._copy, (down, up)), (self._paced, (up, down))):
                thread = threading.Thread(target=target, args=args, daemon=True, name="rate-relay")
                thread.start()
                self._threads.append(thread)

    def _copy(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass

    def _paced(self, src: socket.socket, dst: socket.socket) -> None:
        next_s = time.monotonic()
        try:
            while data := src.recv(READ_BYTES):
                now = time.monotonic()
                next_s = max(next_s, now) + len(data) / self.rate_bytes_s
                if next_s > now:
                    time.sleep(next_s - now)
                dst.sendall(data)
        except OSError:
            pass
