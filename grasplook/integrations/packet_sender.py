"""The haptic bridge's socket: packets out, force replies and wall models in (UDP or TCP).

UDP: one datagram a packet, to one address (the daemon, or a gateway beside it); the replies
and wall models come back on the same socket. TCP: a length-prefixed stream that reconnects
once a second when the server is away. Never blocks the device loop.
"""

from __future__ import annotations

import logging
import select
import socket
import time

from grasplook.haptic.force_reply import ForceReply, ReplyDeframer, ReplyError
from grasplook.haptic.force_reply import decode as decode_reply
from grasplook.haptic.packet import HapticPacket, encode, encode_tcp
from grasplook.teleop import wall_model
from grasplook.teleop.wall_model import WallModel, WallModelError

log = logging.getLogger("grasplook.haptic_bridge")


class PacketSender:
    """UDP datagrams, or a TCP stream with length prefixes that reconnects once a second.

    `receive()` returns the force replies that have arrived on the same socket, without
    blocking; a reply that does not decode is counted in `rejected` and never applied. Wall
    models (GLW1, UDP only) arriving on the socket are kept for `take_models()`."""

    def __init__(self, host: str, port: int, transport: str = "udp") -> None:
        if transport not in ("udp", "tcp"):
            raise ValueError(f"transport must be udp or tcp, got {transport!r}")
        self.address = (host, port)
        self.transport = transport
        self.sent = 0
        self.failed = 0
        self.received = 0
        self.rejected = 0
        self._sock: socket.socket | None = None
        self._retry_at = 0.0
        self._deframer = ReplyDeframer()
        self._models: list[WallModel] = []
        self.models_rejected = 0

    def send(self, packet: HapticPacket) -> bool:
        try:
            if self.transport == "udp":
                if self._sock is None:
                    self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    self._sock.connect(self.address)
                self._sock.send(encode(packet))
            else:
                if self._sock is None:
                    if time.monotonic() < self._retry_at:
                        self.failed += 1
                        return False
                    self._sock = socket.create_connection(self.address, timeout=1.0)
                    self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    self._deframer = ReplyDeframer()
                self._sock.sendall(encode_tcp(packet))
        except OSError as exc:  # server not up yet / restarted: keep reading the device, retry
            self.failed += 1
            if self.failed == 1 or self.failed % 1000 == 0:
                log.warning("haptic packets to %s:%d (%s): %s", *self.address, self.transport, exc)
            if self.transport == "tcp":
                self.close()
                self._retry_at = time.monotonic() + 1.0
            return False
        self.sent += 1
        return True

    def receive(self) -> list[ForceReply]:
        """The replies waiting on the socket, oldest first (never blocks)."""
        sock = self._sock
        if sock is None:
            return []
        payloads: list[bytes] = []
        try:
            while select.select([sock], [], [], 0.0)[0]:  # the TCP socket has a send timeout: poll first
                data = sock.recv(4096)
                if self.transport == "udp":
                    if wall_model.is_wall_model(data):
                        self._take_model(data)
                    else:
                        payloads.append(data)
                    continue
                if not data:  # the server closed the stream: reconnect on the next send
                    self.close()
                    break
                payloads += self._deframer.feed(data)
        except ReplyError as exc:  # TCP framing lost: start a new connection
            self.rejected += 1
            log.warning("force replies from %s:%d: %s; reconnecting", *self.address, exc)
            self.close()
        except OSError:  # UDP: ICMP port unreachable while the server is away; TCP: reset
            if self.transport == "tcp":
                self.close()
        replies = []
        for payload in payloads:
            try:
                replies.append(decode_reply(payload))
            except ReplyError as exc:
                self.rejected += 1
                if self.rejected == 1 or self.rejected % 1000 == 0:
                    log.warning("force reply from %s:%d rejected: %s", *self.address, exc)
        self.received += len(replies)
        return replies

    def _take_model(self, data: bytes) -> None:
        try:
            self._models.append(wall_model.decode(data))
        except WallModelError as exc:
            self.models_rejected += 1
            if self.models_rejected == 1 or self.models_rejected % 1000 == 0:
                log.warning("wall model from %s:%d rejected: %s", *self.address, exc)

    def take_models(self) -> list[WallModel]:
        """The wall models that arrived with the replies since the last call, oldest first."""
        models, self._models = self._models, []
        return models

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
