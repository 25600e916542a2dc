"""asyncio UDP and TCP endpoints for haptic packets: bytes in, `HapticTracker.offer` out.

`on_sample` runs for each accepted packet; when it returns a `ForceReply`, that reply goes
back to the packet's source — UDP: a datagram to the sender's address and port; TCP: on the
same connection, length-prefixed — so each accepted packet gets at most one reply and a
dropped packet none. Over UDP, `side_message` may add one more datagram after the reply (the
wall model for a sender that renders the walls itself, teleop/wall_model.py); TCP carries
replies only. A TCP sender that stops reading loses replies (counted in
`replies_dropped`) instead of growing our buffer.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Callable

from grasplook import aio
from grasplook.haptic import force_reply
from grasplook.haptic.force_reply import ForceReply
from grasplook.haptic.packet import PacketError, TcpDeframer, decode
from grasplook.haptic.tracker import HapticSample, HapticTracker

log = logging.getLogger("grasplook.haptic")

OnSample = Callable[[HapticSample], "ForceReply | None"]
SendReply = Callable[[ForceReply], None]
SideMessage = Callable[[HapticSample], "bytes | None"]
TCP_REPLY_BUFFER_BYTES = 64 * 1024  # beyond this much unsent data the peer is not reading


class _Gate:
    """Decode, check the sender, offer to the tracker, call on_sample: shared by UDP and TCP."""

    def __init__(self, tracker: HapticTracker, on_sample: OnSample | None, allowed_sources: tuple[str, ...],
                 side_message: SideMessage | None = None) -> None:
        self.tracker = tracker
        self.on_sample = on_sample
        self.side_message = side_message
        self.allowed = frozenset(allowed_sources)
        self.replies_sent = 0
        self.replies_dropped = 0

    def allowed_peer(self, host: str) -> bool:
        return not self.allowed or host in self.allowed

    def handle(self, payload: bytes, source: str, send_reply: SendReply,
               send_side: Callable[[bytes], None] | None = None) -> None:
        try:
            packet = decode(payload)
        except PacketError as exc:
            self.tracker.drop(exc.reason)
            return
        sample = self.tracker.offer(packet, source, time.monotonic())
        if sample is None or self.on_sample is None:
            return
        reply = self.on_sample(sample)
        if reply is not None:
            send_reply(reply)
        if send_side is not None and self.side_message is not None:
            extra = self.side_message(sample)
            if extra is not None:
                send_side(extra)


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, gate: _Gate) -> None:
        self.gate = gate
        self.transport: asyncio.DatagramTransport | None = None

    def datagram_received(self, data: bytes, addr) -> None:
        host, port = addr[0], addr[1]
        if not self.gate.allowed_peer(host):
            self.gate.tracker.drop("not_allowed_source")
            return
        self.gate.handle(data, f"udp:{host}:{port}", lambda reply: self._send_reply(reply, addr),
                         lambda extra: self._send_side(extra, addr))

    def connection_made(self, transport) -> None:
        self.transport = transport

    def _send_reply(self, reply: ForceReply, addr) -> None:
        if self.transport is None:  # not connected yet (cannot happen once datagrams arrive)
            return
        self.transport.sendto(force_reply.encode(reply), addr)
        self.gate.replies_sent += 1

    def _send_side(self, data: bytes, addr) -> None:
        if self.transport is not None:
            self.transport.sendto(data, addr)

    def error_received(self, exc: Exception) -> None:
        log.warning("haptic UDP socket error: %s", exc)


class HapticInput:
    """Owns the UDP and TCP listeners. `start()` binds; ports are readable afterwards."""

    def __init__(self, tracker: HapticTracker, *, udp_host: str, udp_port: int, tcp_host: str, tcp_port: int,
                 allowed_sources: tuple[str, ...] = (), on_sample: OnSample | None = None,
                 side_message: SideMessage | None = None) -> None:
        self.tracker = tracker
        self._gate = _Gate(tracker, on_sample, allowed_sources, side_message)
        self._udp_addr = (udp_host, udp_port)
        self._tcp_addr = (tcp_host, tcp_port)
        self._udp_transport: asyncio.DatagramTransport | None = None
        self._tcp_server: asyncio.Server | None = None
        self._tcp_writers: set[asyncio.StreamWriter] = set()
        self.udp_port = udp_port
        self.tcp_port = tcp_port

    @property
    def replies_sent(self) -> int:
        return self._gate.replies_sent

    @property
    def replies_dropped(self) -> int:
        return self._gate.replies_dropped

    async def start(self) -> None:
        await self.start_udp()
        await self.start_tcp()

    async def start_udp(self) -> None:
        """Bind the UDP listener (OSError when the address cannot be bound)."""
        loop = asyncio.get_running_loop()
        self._udp_transport, _ = await loop.create_datagram_endpoint(
            lambda: _UdpProtocol(self._gate), local_addr=self._udp_addr)
        self.udp_port = self._udp_transport.get_extra_info("sockname")[1]

    async def start_tcp(self) -> None:
        """Bind the TCP listener (OSError when the address cannot be bound)."""
        self._tcp_server = await asyncio.start_server(self._serve_tcp, *self._tcp_addr)
        self.tcp_port = self._tcp_server.sockets[0].getsockname()[1]
        log.info("haptic input on udp://%s:%d and tcp://%s:%d",
                 self._udp_addr[0], self.udp_port, self._tcp_addr[0], self.tcp_port)

    async def _serve_tcp(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        host, port = writer.get_extra_info("peername")[:2]
        source = f"tcp:{host}:{port}"
        if not self._gate.allowed_peer(host):
            self.tracker.drop("not_allowed_source")
            writer.close()
            return
        self._tcp_writers.add(writer)
        deframer = TcpDeframer()
        gate = self._gate

        def send_reply(reply: ForceReply) -> None:
            if writer.is_closing() or writer.transport.get_write_buffer_size() > TCP_REPLY_BUFFER_BYTES:
                gate.replies_dropped += 1
                return
            writer.write(force_reply.encode_tcp(reply))
            gate.replies_sent += 1
        log.info("haptic TCP sender connected: %s", source)
        try:
            while data := await reader.read(4096):
                try:
                    payloads = deframer.feed(data)
                except PacketError as exc:
                    self.tracker.drop(exc.reason)
                    log.warning("haptic TCP %s: %s; closing the connection", source, exc)
                    return
                for payload in payloads:
                    self._gate.handle(payload, source, send_reply)
        except (ConnectionError, OSError) as exc:
            log.info("haptic TCP sender %s lost: %s", source, exc)
        finally:
            self._tcp_writers.discard(writer)
            self.tracker.forget_source(source)
            writer.close()
            log.info("haptic TCP sender disconnected: %s", source)

    async def close(self) -> None:
        if self._udp_transport is not None:
            self._udp_transport.close()
        if self._tcp_server is not None:
            self._tcp_server.close()
            for writer in list(self._tcp_writers):
                writer.close()
            await aio.close_server(self._tcp_server)
