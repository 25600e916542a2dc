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
from grasplook.haptic.packet import BUTTON_ENGAGE, HapticPacket, encode, encode_tcp
from grasplook.mocks.haptic.motions import Motion

log = logging.getLogger("grasplook.mock.haptic")

OnReply = Callable[[ForceReply, HapticPacket | None, float], None]
MAX_BEHIND_PERIODS = 5  # further behind its schedule than this, the sender skips the slots it missed
_SENT_KEPT = 4096  # packets remembered for matching replies


class _Replies:
    """Match replies to the packets they answer and pass them on; keep the server's engaged flag."""

    def __init__(self, on_reply: OnReply | None, keep_sent: bool = False) -> None:
        self.on_reply = on_reply
        self.keep_sent = keep_sent or on_reply is not None
        self.sent: OrderedDict[int, HapticPacket] = OrderedDict()
        self.sent_s: OrderedDict[int, float] = OrderedDict()  # seq -> when it was sent (t_s)
        self.received = 0
        self.rejected = 0
        # Replies in a row saying "not engaged": when the first and the newest of the packets
        # they answer were sent (the sender's clock, so a pause between sending and the reply
        # arriving changes nothing).
        self.not_engaged_sent_s: tuple[float, float] | None = None

    def remember(self, packet: HapticPacket) -> None:
        self.sent_s[packet.seq] = packet.t_s
        if len(self.sent_s) > _SENT_KEPT:
            self.sent_s.popitem(last=False)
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
        sent_s = self.sent_s.get(reply.seq)
        if reply.engaged:
            self.not_engaged_sent_s = None
        elif sent_s is not None:
            first_s = sent_s if self.not_engaged_sent_s is None else self.not_engaged_sent_s[0]
            self.not_engaged_sent_s = (first_s, sent_s)
        if self.on_reply is not None:
            self.on_reply(reply, self.sent.get(reply.seq), now)


class _ReEngage:
    """The operator's hand after a disengage: when the motion holds the engage button but the
    server's replies to ``after_s`` of pressed packets have said "not engaged" (a stale input, a
    host stall, a robot fault), let go of the button for ``release_s`` and press again — what the
    daemon asks of an operator after any disengage (docs/safety.md). Time is counted on the
    packets' send times: replies held up by a pause (a host stall) to packets sent before the
    press do not count against it. Nothing here resumes motion by itself: the server engages
    only on the press it sees after the release."""

    def __init__(self, replies: _Replies, after_s: float = 0.15, release_s: float = 0.05) -> None:
        self.replies = replies
        self.after_s = after_s
        self.release_s = release_s
        self.releasing_until_s = 0.0
        self.pressed_since_s: float | None = None
        self.count = 0

    def buttons(self, wanted: int, now_s: float) -> int:
        if not wanted & BUTTON_ENGAGE:
            self.pressed_since_s = None
            return wanted
        if now_s < self.releasing_until_s:
            return wanted & ~BUTTON_ENGAGE
        if self.pressed_since_s is None:
            self.pressed_since_s = now_s
        run = self.replies.not_engaged_sent_s
        if run is not None and run[1] - max(run[0], self.pressed_since_s) >= self.after_s:
            self.releasing_until_s = now_s + self.release_s
            self.pressed_since_s = None
            self.replies.not_engaged_sent_s = None
            self.count += 1
            log.info("not engaged for %.0f ms while pressing: releasing and pressing again (%d)",
                     (run[1] - run[0]) * 1e3, self.count)
            return wanted & ~BUTTON_ENGAGE
        return wanted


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
    release and press again after the server disengaged while the motion holds the button
    (`_ReEngage`), as an operator does."""
    loop = asyncio.get_running_loop()
    period = 1.0 / rate_hz
    seq = start_seq
    sent = 0
    writer = None
    reader_task: asyncio.Task | None = None
    replies = _Replies(on_reply)
    hand = _ReEngage(replies) if re_engage else None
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
                    buttons = hand.buttons(buttons, now_s)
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
