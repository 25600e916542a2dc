"""What the kernel says about one websocket's TCP connection: the bytes still ahead on it and
its smallest round trip (the video pacer's inputs, grasplook/twin/pacing.py). Linux; elsewhere the
transport's own buffer alone and no round trip."""

from __future__ import annotations

import socket
import struct
from typing import Any

try:
    import fcntl
    import termios
    _TIOCOUTQ: int | None = termios.TIOCOUTQ
except (ImportError, AttributeError):  # not Linux
    _TIOCOUTQ = None

_TCPI_MIN_RTT = 148   # offset of tcpi_min_rtt (uint32, microseconds) in Linux's struct tcp_info


def unsent_bytes(connection: Any) -> int:
    """Bytes still ahead on ``connection``: its transport's buffer plus, on Linux, what the kernel
    holds unsent or unacknowledged (TIOCOUTQ) — what a state written now waits behind."""
    transport = getattr(connection, "transport", None)
    if transport is None:
        return 0
    n = transport.get_write_buffer_size()
    sock = transport.get_extra_info("socket")
    if sock is not None and _TIOCOUTQ is not None:
        try:
            n += struct.unpack("i", fcntl.ioctl(sock.fileno(), _TIOCOUTQ, b"\0\0\0\0"))[0]
        except (OSError, ValueError):  # closed, or not a TCP socket
            pass
    return n


def min_rtt_s(connection: Any) -> float | None:
    """The TCP connection's smallest round trip so far (Linux TCP_INFO ``tcpi_min_rtt``), s; None
    where the kernel does not say."""
    transport = getattr(connection, "transport", None)
    sock = None if transport is None else transport.get_extra_info("socket")
    if sock is None or not hasattr(socket, "TCP_INFO"):
        return None
    try:
        info = sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, 232)
    except (OSError, ValueError):
        return None
    if len(info) < _TCPI_MIN_RTT + 4:
        return None
    return struct.unpack_from("I", info, _TCPI_MIN_RTT)[0] / 1e6
