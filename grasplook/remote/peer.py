"""One remote peer: its data channels moved to and from the daemon's loopback endpoints.

The gateway talks to the daemon exactly as a local client does, so every rule of the daemon
applies to a remote operator unchanged (the daemon's process sees no WebRTC):

| channel   | options (the client's)            | to / from the daemon                                   |
|-----------|-----------------------------------|--------------------------------------------------------|
| `haptic`  | unordered, maxRetransmits 0       | each message one GLH1 datagram to the haptic UDP input, |
|           |                                   | from this peer's own UDP socket (its own source); each  |
|           |                                   | GLF1 reply back as one message. Operators only.         |
| `twin`    | unordered, maxRetransmits 0       | the twin websocket's `state` messages, with `link`      |
|           |                                   | added (grasplook/remote/link.py); newest wins. Opened   |
|           |                                   | with protocol `grasplook.msgpack`: each state one whole |
|           |                                   | compact message (rounded, float32, objects inside)      |
| `command` | reliable, ordered                 | the websocket's JSON both ways, unchanged (hello, ack,  |
|           |                                   | error, pong, xr_feedback out; commands in)              |
| `camera`  | unordered, maxRetransmits 0       | the websocket's binary video frames (GLV1 header + JPEG)|
|           |                                   | of the cameras opted in to with the `camera` command,   |
|           |                                   | as GLVP parts, each only when the association has room  |
|           |                                   | (grasplook/remote/video.py)                             |
| `link`    | unordered, maxRetransmits 0       | none: the gateway's pings (GLP1, 16 bytes), which the   |
|           |                                   | client echoes unchanged: the link's round trip          |

An operator's websocket is authorised with the control token by the gateway (the offer carried
it); a viewer's is not, so the daemon itself refuses its commands that need control.
"""

from __future__ import annotations

import asyncio
import json
import logging
import ssl
import struct
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed

from grasplook.haptic.packet import MAGIC as HAPTIC_MAGIC
from grasplook.haptic.packet import PACKET_SIZE
from grasplook.remote.link import LinkMeter
from grasplook.remote.sctp_sender import EssentialRate, floor_bytes
from grasplook.remote.video import PeerVideo
from grasplook.remote.whip import Role
from grasplook.twin import compact
from grasplook.twin.deltas import whole_state

log = logging.getLogger("grasplook.remote")

HAPTIC, TWIN, COMMAND, CAMERA, LINK = "haptic", "twin", "command", "camera", "link"
CHANNELS = (HAPTIC, TWIN, COMMAND, CAMERA, LINK)
PING = struct.Struct("<4sId")  # b"GLP1", sequence, the gateway's send time (s, monotonic)
PING_MAGIC = b"GLP1"
PING_INTERVAL_S = 0.1
AUTH_ID = "gateway-auth"
PENDING_COMMAND_MESSAGES = 64  # replies waiting for the command channel to open
# Every channel shares one SCTP association, whose send queue is one FIFO behind one congestion
# window: a state waits behind at most this much data queued on the other channels or for the
# window, else it is skipped (newest wins), so states never pile up in front of haptic replies.
TWIN_MAX_BUFFERED_BYTES = 4096
VIDEO_POLL_S = 0.005  # a video part waiting for room: look again this soon
# A force reply that waits is a stale force: beyond this much queued on `haptic`, replies are dropped.
HAPTIC_MAX_BUFFERED_BYTES = 1024
_SEQ = struct.Struct("<I")


@dataclass(frozen=True)
class DaemonAddress:
    """Where the daemon listens, as a local client reaches it."""

    twin_url: str  # ws://127.0.0.1:8765/twin or wss://...
    haptic_udp: tuple[str, int]
    twin_ssl: ssl.SSLContext | None = None
    token: str = field(default="", repr=False)


@dataclass
class PeerCounters:
    haptic_in: int = 0
    haptic_dropped: int = 0   # not one GLH1 packet, or from a viewer
    replies_out: int = 0
    replies_dropped: int = 0  # queued too long on `haptic` (a stale force is worse than none)
    states_out: int = 0
    states_skipped: int = 0
    commands_in: int = 0


class _HapticSocket(asyncio.DatagramProtocol):
    def __init__(self, on_reply: Callable[[bytes], None]) -> None:
        self.on_reply = on_reply
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.on_reply(data)

    def error_received(self, exc: Exception) -> None:  # the daemon not listening (yet): ICMP refused
        log.debug("haptic UDP to the daemon: %s", exc)


class Peer:
    """One peer connection's plumbing (the RTCPeerConnection itself is the gateway's)."""

    def __init__(self, peer_id: str, role: Role, daemon: DaemonAddress, meter: LinkMeter, *,
                 camera_max_frame_bytes: int, rtt_s: Callable[[], float | None],
                 sctp_backlog: Callable[[], tuple[int, int]] = lambda: (0, 0)) -> None:
        self.peer_id = peer_id
        self.role = role
        self.daemon = daemon
        self.meter = meter
        self.counters = PeerCounters()
        self.video = PeerVideo(camera_max_frame_bytes)
        self._essential = EssentialRate()  # what goes on every channel but `camera`
        self._rtt_s = rtt_s
        self._sctp_backlog = sctp_backlog  # bytes the association holds back (its window is full), in flight
        self._video_poll: asyncio.TimerHandle | None = None
        self.channels: dict[str, Any] = {}
        self._pending_command: deque[str] = deque(maxlen=PENDING_COMMAND_MESSAGES)
        self._haptic: _HapticSocket | None = None
        self._ws: ClientConnection | None = None
        self._task: asyncio.Task | None = None
        self._pinger: asyncio.Task | None = None
        self._ping_seq = 0
        self.closed = asyncio.Event()

    # --- start and stop ----------------------------------------------------------------
    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        if self.role == "operator":
            # its own socket: the daemon sees one source per remote operator (source_change rules)
            haptic = self._haptic = _HapticSocket(self._haptic_reply)
            await loop.create_datagram_endpoint(lambda: haptic, remote_addr=self.daemon.haptic_udp)
        self._ws = await connect(self.daemon.twin_url, ssl=self.daemon.twin_ssl, compression=None,
                                 max_size=2 ** 24, open_timeout=5, close_timeout=1)
        if self.role == "operator":
            await self._ws.send(json.dumps({"type": "auth", "id": AUTH_ID, "token": self.daemon.token}))
        self._task = asyncio.create_task(self._from_twin(), name=f"remote-twin-{self.peer_id[:8]}")

    async def close(self) -> None:
        if self._video_poll is not None:
            self._video_poll.cancel()
        if self._haptic is not None and self._haptic.transport is not None:
            self._haptic.transport.close()
        for task in (self._task, self._pinger):
            if task is not None:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
        if self._ws is not None:
            await self._ws.close()
        self.closed.set()

    # --- from the peer -----------------------------------------------------------------
    def add_channel(self, channel: Any) -> None:
        """A data channel the peer opened; recognised by its label, others are closed."""
        label = channel.label
        if label not in CHANNELS or label in self.channels or (label == HAPTIC and self.role != "operator"):
            log.info("peer %s: data channel %r refused (%s)", self.peer_id[:8], label,
                     "viewers have no haptic channel" if label == HAPTIC else "unknown or repeated label")
            channel.close()
            return
        self.channels[label] = channel
        if label == HAPTIC:
            channel.on("message", self._haptic_message)
        elif label == COMMAND:
            channel.on("message", self._command_message)
            while self._pending_command:
                self._send(COMMAND, self._pending_command.popleft())
        elif label == LINK:
            channel.on("message", self._pong)
            self._pinger = asyncio.create_task(self._ping(), name=f"remote-ping-{self.peer_id[:8]}")

    async def _ping(self) -> None:
        while True:
            self._ping_seq += 1
            self._send(LINK, PING.pack(PING_MAGIC, self._ping_seq, time.monotonic()))
            await asyncio.sleep(PING_INTERVAL_S)

    def _pong(self, message: bytes | str) -> None:
        if isinstance(message, bytes) and len(message) == PING.size and message[:4] == PING_MAGIC:
            _, _, sent_s = PING.unpack(message)
            rtt_s = time.monotonic() - sent_s
            if 0 <= rtt_s < 60:
                self.meter.rtt_sample(rtt_s)
                self.video.budget.rtt_sample(time.monotonic(), rtt_s)

    def _haptic_message(self, message: bytes | str) -> None:
        self.meter.received(len(message))
        if not isinstance(message, bytes) or len(message) != PACKET_SIZE or message[:4] != HAPTIC_MAGIC:
            self.counters.haptic_dropped += 1
            return
        self.counters.haptic_in += 1
        self.meter.haptic_seq(_SEQ.unpack_from(message, 4)[0])
        if self._haptic is not None and self._haptic.transport is not None:
            self._haptic.transport.sendto(message)

    def _command_message(self, message: bytes | str) -> None:
        self.meter.received(len(message))
        if isinstance(message, str) and self._ws is not None:
            self.counters.commands_in += 1
            task = asyncio.create_task(self._ws_send(message))
            task.add_done_callback(lambda t: t.cancelled() or t.exception())

    async def _ws_send(self, text: str) -> None:
        assert self._ws is not None
        try:
            await self._ws.send(text)
        except ConnectionClosed:
            pass

    # --- to the peer -------------------------------------------------------------------
    def _haptic_reply(self, data: bytes) -> None:
        channel = self.channels.get(HAPTIC)
        if channel is not None and channel.bufferedAmount > HAPTIC_MAX_BUFFERED_BYTES:
            self.counters.replies_dropped += 1
            return
        if self._send(HAPTIC, data):
            self.counters.replies_out += 1

    def _send(self, label: str, message: bytes | str) -> bool:
        channel = self.channels.get(label)
        if channel is None or channel.readyState != "open":
            return False
        channel.send(message)
        self.meter.sent(len(message))
        if label != CAMERA:
            self._essential.add(time.monotonic(), len(message))
        return True

    def counter_values(self) -> dict[str, int]:
        return {**vars(self.counters), **vars(self.video.counters)}

    def window_floor(self, srtt_s: float | None) -> int:
        """SCTP's window (grasplook/remote/sctp_sender.py): room for what this peer sends besides
        video, twice over, and for the video's own budget while a camera is on."""
        video = int(self.video.budget.budget_bytes) if CAMERA in self.channels else 0
        return self._essential_window(srtt_s) + video

    def _essential_window(self, srtt_s: float | None = None) -> int:
        """From the pings' round trip (SCTP's own estimate runs seconds high once chunks are abandoned)."""
        rtt_s = self.meter.rtt_s if self.meter.rtt_s is not None else srtt_s
        return floor_bytes(self._essential.bytes_per_s(time.monotonic()), rtt_s)

    async def _from_twin(self) -> None:
        assert self._ws is not None
        try:
            async for message in self._ws:
                if isinstance(message, bytes):
                    self._camera_frame(message)
                elif message.startswith('{"type":"state"'):
                    self._state(message)
                else:
                    self._reply(message)
        except ConnectionClosed:
            log.warning("peer %s: the daemon's twin websocket closed", self.peer_id[:8])
        finally:
            self.closed.set()

    def link(self) -> dict:
        if LINK not in self.channels:  # a client that does not echo: SCTP's own estimate (coarser)
            self.meter.rtt_s = self._rtt_s()
        return self.meter.figures(time.monotonic())

    def backlog_bytes(self, but: str | None = None) -> int:
        """What waits to be sent on this peer's channels together (one association's queue), all
        of them or all *but* one."""
        return sum(channel.bufferedAmount for label, channel in self.channels.items() if label != but)

    def _room_for(self, max_backlog_bytes: int) -> bool:
        """Whether a state may go now without piling up in front of haptic replies: what waits
        for SCTP's window, and on the other channels. Video parts handed over are not counted:
        they go onto an idle association and fit the window (grasplook/remote/video.py)."""
        return self.backlog_bytes(but=CAMERA) + self._sctp_backlog()[0] <= max_backlog_bytes

    def _state(self, text: str) -> None:
        channel = self.channels.get(TWIN)
        if channel is None or channel.readyState != "open":
            return
        if not self._room_for(TWIN_MAX_BUFFERED_BYTES):
            self.counters.states_skipped += 1
            return
        state = json.loads(text)
        state["link"] = self.link()
        if channel.protocol == compact.SUBPROTOCOL:  # no deltas: a lost message takes nothing with it
            self._send(TWIN, compact.encode(whole_state(state)))
        else:
            self._send(TWIN, json.dumps(state, separators=(",", ":")))
        self.counters.states_out += 1

    def _reply(self, text: str) -> None:
        if AUTH_ID in text:
            reply = json.loads(text)
            if reply.get("id") == AUTH_ID:
                if reply.get("type") != "ack":
                    log.error("peer %s: the daemon refused the gateway's auth: %s", self.peer_id[:8], reply)
                return
        if not self._send(COMMAND, text):
            self._pending_command.append(text)

    def _camera_frame(self, frame: bytes) -> None:
        self.video.offer(frame)
        self._pump_video()

    def _pump_video(self) -> None:
        """Let video parts out while the association has room (grasplook/remote/video.py); while
        one waits, look again every VIDEO_POLL_S."""
        if self._video_poll is not None:
            self._video_poll.cancel()
            self._video_poll = None
        channel = self.channels.get(CAMERA)
        if channel is None or channel.readyState != "open":
            return
        while True:
            queued_bytes, flight_bytes = self._sctp_backlog()
            buffered = self.backlog_bytes()
            part = self.video.next_part(idle=buffered == 0 and queued_bytes == 0,
                                        unsent_bytes=buffered + queued_bytes + flight_bytes,
                                        allowance_bytes=self._essential_window() // 2)
            if part is None:
                break
            self._send(CAMERA, part)
        if self.video.pending:
            self._video_poll = asyncio.get_running_loop().call_later(VIDEO_POLL_S, self._pump_video)
