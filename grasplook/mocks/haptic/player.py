"""The mock haptic device: plays a `Motion` as haptic packets over UDP or TCP.

The server's force replies (docs/protocol.md, "Force reply") arrive on the same socket and
are handed to `on_reply` with the handle position of the packet they answer; replies that
do not decode are counted and dropped, as the real bridge does.
"""

from __future__ import annotations

import asyncio
import logging
import math
import socket
import time
from collections import OrderedDict
from typing import Callable

from grasplook.haptic.force_reply import ForceReply, ReplyDeframer, ReplyError
from grasplook.haptic.force_reply import decode as decode_reply
from grasplook.haptic.packet import HapticPacket, encode, encode_tcp
from grasplook.mocks.haptic.motions import Motion
from grasplook.mocks.haptic.operator import OperatorHand

log = logging.getLogger("grasplook.mock.haptic")

OnReply = Callable[[ForceReply, HapticPacket | None, float], None]
MAX_BEHIND_PERIODS = 5  # further behind its schedule than this, the sender skips the slots it missed
_SENT_KEPT = 4096  # packets remembered for matching replies
RE_ENGAGE_NOTICE_S = 0.15  # `re_engage`: this long of "not engaged" replies to pressed packets, then press again


class _Replies:
    """Match replies to the packets they answer and pass them on; keep the server's engaged flag."""

    def __init__(self, on_reply: OnReply | None, keep_sent: bool = False, hand: OperatorHand | None = None) -> None:
        self.on_reply = on_reply
        self.hand = hand
        self.keep_sent = keep_sent or on_reply is not None
        self.sent: OrderedDict[int, HapticPacket] = OrderedDict()
        self.received = 0
        self.rejected = 0

    def remember(self, packet: HapticPacket) -> None:
        if self.hand is not None:
            self.hand.remember(packet.seq, packet.t_s, packet.position_m)
        if not self.keep_sent:
            return
        self.sent[packet.seq] = packet
        if len(self.sent) > _SENT_KEPT:
            self.sent.popitem(last=False)

    def payload(self, data: bytes) -> None:
        try:
            reply = decode_reply(data)
        except ReplyError as exc:
            self.rejected += 1
            if self.rejected == 1 or self.rejected % 1000 == 0:
                log.warning("%s (%d rejected so far)", exc, self.rejected)
            return
        self.received += 1
        now = time.monotonic()
        if self.hand is not None:
            self.hand.reply(reply.seq, reply.engaged)
        if self.on_reply is not None:
            self.on_reply(reply, self.sent.get(reply.seq), now)


def _drain_udp(udp: socket.socket, replies: _Replies) -> None:
    while True:
        try:
            replies.payload(udp.recv(256))
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # ICMP port unreachable while the server is away
            return


async def _read_tcp(reader: asyncio.StreamReader, replies: _Replies) -> None:
    deframer = ReplyDeframer()
    try:
        while data := await reader.read(4096):
            for payload in deframer.feed(data):
                replies.payload(payload)
    except ReplyError as exc:
        replies.rejected += 1
        log.warning("force replies: %s; ignoring the rest of this connection", exc)
    except (ConnectionError, OSError):
        pass


async def play(motion: Motion, host: str, port: int, *, transport: str = "udp", rate_hz: float = 500.0,
               loops: int | None = 1, start_seq: int = 0, on_reply: OnReply | None = None,
               linger_s: float = 0.05, re_engage: bool = False) -> int:
    """Send the motion at `rate_hz` on an absolute schedule; return the packets sent.

    After a pause longer than `MAX_BEHIND_PERIODS` periods the schedule skips the slots it
    missed (the motion goes on at the present time), as a device's sender does.

    `loops=None` repeats forever. TCP reconnects once per second while the server is away.
    Replies are read while playing and for `linger_s` after the last packet. `re_engage`:
    release and press again after the server disengaged while the motion holds the button, as
    an operator does (`OperatorHand`, mocks/haptic/operator.py: after 0.15 s of replies saying
    "not engaged" to pressed packets, whatever the reason)."""
    loop = asyncio.get_running_loop()
    period = 1.0 / rate_hz
    seq = start_seq
    sent = 0
    writer = None
    reader_task: asyncio.Task | None = None
    hand = OperatorHand(notice_s=RE_ENGAGE_NOTICE_S, require_followed=False, retry_s=0.0) if re_engage else None
    replies = _Replies(on_reply, hand=hand)
    udp = None
    if transport == "udp":
        udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        udp.setblocking(False)
        udp.connect((host, port))
    try:
        n = 0
        while loops is None or n < loops:
            start = loop.time()
            k = 0
            while True:
                t = k * period
                if t > motion.duration_s:
                    break
                delay = start + t - loop.time()
                if delay > 0:
                    await asyncio.sleep(delay)
                elif -delay > MAX_BEHIND_PERIODS * period:
                    # Paused (a host stall, a loaded machine): the hand moved on meanwhile. Go on
                    # from now, skipping the missed slots, not sending them in one burst.
                    k = math.ceil((loop.time() - start) / period)
                    continue
                position, gripper, buttons = motion.at(t)
                now_s = time.monotonic()  # the sample's time: the buttons decided and the packet stamped at once
                if hand is not None:
                    before = hand.re_engages
                    buttons = hand.buttons(buttons, now_s)
                    if hand.re_engages > before:
                        log.info("not engaged while pressing: releasing and pressing again (%d)", hand.re_engages)
                packet = HapticPacket(seq & 0xFFFFFFFF, now_s, position, gripper, buttons)
                seq += 1
                k += 1
                if udp is not None:
                    _drain_udp(udp, replies)
                    try:
                        udp.send(encode(packet))
                        replies.remember(packet)
                        sent += 1
                    except OSError:  # nobody listening yet (ECONNREFUSED on loopback)
                        pass
                    continue
                if writer is None or writer.is_closing():
                    try:
                        reader, writer = await asyncio.open_connection(host, port)
                    except OSError:
                        writer = None
                        await asyncio.sleep(1.0)
                        continue
                    if reader_task is not None:
                        reader_task.cancel()
                    reader_task = asyncio.create_task(_read_tcp(reader, replies))
                replies.remember(packet)
                writer.write(encode_tcp(packet))
                sent += 1
                if writer.transport.get_write_buffer_size() > 65536:
                    await writer.drain()
            n += 1
        await asyncio.sleep(linger_s)
        if udp is not None:
            _drain_udp(udp, replies)
    finally:
        if udp is not None:
            udp.close()
        if reader_task is not None:
            reader_task.cancel()
        if writer is not None:
            writer.close()
    if replies.rejected:
        log.warning("%d force replies rejected", replies.rejected)
    return sent
