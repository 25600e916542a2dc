"""An independent WebRTC operator for the remote tests: aiortc on its own, none of the gateway's code.

    operator = RemoteOperator(whip_url, token, cafile)
    await operator.connect()                  # POST /webrtc, the channels open
    operator.send_haptic(position, buttons)   # one GLH1 packet on `haptic`
    operator.replies[-1], operator.state      # the newest GLF1 reply and twin state
    await operator.command({...})             # on `command`, the daemon's reply
    await operator.close()                    # DELETE, then the peer connection

The dead-man is worked by an `OperatorHand` (grasplook/mocks/haptic/operator.py, where the rules
are stated), as the other tests' senders work it: it never lets go of a press by itself unless a
test says when it may (``operator.carry_on_after(log)``).

The channels are opened as docs/protocol.md says a client opens them: `haptic` and `twin`
unordered with no retransmissions, `command` reliable and ordered.
"""

from __future__ import annotations

import asyncio
import http.client
import itertools
import json
import ssl
import struct
import time
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass, field

from aiortc import RTCConfiguration, RTCIceServer, RTCPeerConnection, RTCSessionDescription
from aiortc.rtcconfiguration import RTCIceTransportPolicy

from grasplook.mocks.haptic.operator import OperatorHand
from grasplook.twin import compact
from grasplook.video.header import FrameAssembler
from tests.e2e.daemon import stopped_by
from tests.net import netns

GLH1 = struct.Struct("<4sIdddddI")
GLF1 = struct.Struct("<4sIddddI")
PING = struct.Struct("<4sId")  # the gateway's ping on `link` (docs/remote.md): GLP1, sequence, its time
ENGAGE = 1


@dataclass(frozen=True)
class HttpResult:
    status: int
    body: bytes
    headers: dict


def post(url: str, body: bytes, headers: dict, cafile: str | None, method: str = "POST",
         timeout_s: float = 15.0) -> HttpResult:
    """One HTTP(S) request, blocking (tests call it in a thread): the certificate pinned by file."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme == "https":
        context = ssl.create_default_context(cafile=cafile)
        context.check_hostname = False
        conn: http.client.HTTPConnection = http.client.HTTPSConnection(parts.hostname, parts.port, context=context,
                                                                       timeout=timeout_s)
    else:
        conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=timeout_s)
    try:
        conn.request(method, parts.path, body=body, headers=headers)
        response = conn.getresponse()
        return HttpResult(response.status, response.read(), {k.lower(): v for k, v in response.getheaders()})
    finally:
        conn.close()


@dataclass
class Reply:
    seq: int
    force_n: tuple
    flags: int
    received_s: float


def _hand_that_holds() -> OperatorHand:
    """A hand that never carries on by itself (the scripts in tests/remote/scenario.py press again)."""
    hand = OperatorHand(carry_on=lambda: False)
    hand.may_carry_on = False
    return hand


@dataclass
class RemoteOperator:
    whip_url: str
    token: str | None
    cafile: str | None
    ice_servers: list = field(default_factory=list)  # [{"urls": [...], "username": ..., "credential": ...}]
    relay_only: bool = False
    namespace: str | None = None  # the operator's network namespace (its HTTP requests go from there too)
    pc: RTCPeerConnection | None = None
    channels: dict = field(default_factory=dict)
    replies: list = field(default_factory=list)
    states: list = field(default_factory=list)  # (received_s, state) of every state
    messages: list = field(default_factory=list)  # everything on `command`
    frames: list = field(default_factory=list)  # (received_s, capture_monotonic_s) of every frame on `camera`
    pings: list = field(default_factory=list)  # (received_s, one-way s) of the gateway's pings on `link`
    _assembler: FrameAssembler = field(default_factory=FrameAssembler)
    location: str | None = None
    seq: int = 0
    re_engages: int = 0  # presses again after a disengage on the way (tests/remote/scenario.py)
    hand: OperatorHand = field(default_factory=_hand_that_holds)
    hold_m: tuple = (0.0, 0.0, 0.0)  # where the script holds the handle
    sent: dict = field(default_factory=dict)  # seq -> monotonic send time
    _ids = itertools.count(1)

    def carry_on_after(self, log: Callable[[], str], reasons: tuple[str, ...] = ("host_stall",)) -> None:
        """Let go and press again after a disengage the daemon's *log* names in *reasons* (a host
        stall), and only then (``stopped_by``), as `Daemon.operator` (tests/e2e/daemon.py) does."""
        self.hand.carry_on = lambda: stopped_by(log(), reasons)
        self.hand.may_carry_on = True

    @property
    def state(self) -> dict | None:
        return self.states[-1][1] if self.states else None

    async def connect(self, timeout_s: float = 20.0, labels=("haptic", "twin", "command", "link"),
                      twin_protocol: str = "") -> None:
        servers = [RTCIceServer(**s) for s in self.ice_servers]
        policy = RTCIceTransportPolicy.RELAY if self.relay_only else RTCIceTransportPolicy.ALL
        self.pc = RTCPeerConnection(RTCConfiguration(iceServers=servers or None, iceTransportPolicy=policy))
        for label in labels:
            if label == "command":
                channel = self.pc.createDataChannel("command")
            elif label == "twin":  # protocol "grasplook.msgpack": each state one whole compact message
                channel = self.pc.createDataChannel("twin", ordered=False, maxRetransmits=0, protocol=twin_protocol)
            else:
                channel = self.pc.createDataChannel(label, ordered=False, maxRetransmits=0)
            channel.on("message", getattr(self, f"_on_{label}"))
            self.channels[label] = channel
        await self.pc.setLocalDescription(await self.pc.createOffer())
        headers = {"Content-Type": "application/sdp"}
        if self.token is not None:
            headers["Authorization"] = f"Bearer {self.token}"
        result = await self._http(self.whip_url, self.pc.localDescription.sdp.encode(), headers, "POST")
        if result.status != 201:
            raise AssertionError(f"offer refused: {result.status} {result.body!r}")
        self.location = result.headers["location"]
        await self.pc.setRemoteDescription(RTCSessionDescription(result.body.decode(), "answer"))
        deadline = time.monotonic() + timeout_s
        while any(c.readyState != "open" for c in self.channels.values()):
            if time.monotonic() > deadline:
                raise AssertionError(f"channels not open: { {k: c.readyState for k, c in self.channels.items()} }")
            await asyncio.sleep(0.02)

    async def _http(self, url: str, body: bytes, headers: dict, method: str) -> HttpResult:
        def request() -> HttpResult:
            if self.namespace is None:
                return post(url, body, headers, self.cafile, method)
            with netns.inside(self.namespace):  # a worker thread: into the operator's namespace first
                return post(url, body, headers, self.cafile, method)

        return await asyncio.to_thread(request)

    def selected_candidate_types(self) -> tuple[str, str]:
        """(local, remote) type of the ICE pair in use: host, srflx or relay."""
        assert self.pc is not None
        ice = self.pc.sctp.transport.transport  # RTCDtlsTransport -> RTCIceTransport
        pair = ice._connection._nominated.get(1)
        return pair.local_candidate.type, pair.remote_candidate.type

    # --- channels ----------------------------------------------------------------------
    def _on_haptic(self, message) -> None:
        magic, seq, fx, fy, fz, _grip, flags = GLF1.unpack(message)
        assert magic == b"GLF1"
        self.replies.append(Reply(seq, (fx, fy, fz), flags, time.monotonic()))
        self.hand.reply(seq, bool(flags & ENGAGE))

    def _on_twin(self, message) -> None:
        received_s = time.monotonic()
        state = compact.decode(message) if isinstance(message, bytes) else json.loads(message)
        self.states.append((received_s, state))

    def _on_command(self, message) -> None:
        self.messages.append(json.loads(message))

    def _on_link(self, message) -> None:
        # the gateway's ping, echoed unchanged — once our side is open (grasplook.remote.connect's
        # _echo says why: a send before would take the association down)
        if self.channels["link"].readyState == "open":
            self.channels["link"].send(message)
        if isinstance(message, bytes) and len(message) == PING.size:  # same host, same clock: its one-way time
            self.pings.append((time.monotonic(), time.monotonic() - PING.unpack(message)[2]))

    def _on_camera(self, message) -> None:
        frame = self._assembler.add(message)  # GLVP parts: the whole frame with its last part
        if frame is not None:
            self.messages.append({"type": "camera_frame", "bytes": len(frame.jpeg)})
            self.frames.append((time.monotonic(), frame.header.capture_monotonic_s))

    def send_haptic(self, position_m=(0.0, 0.0, 0.0), buttons: int = ENGAGE, gripper: float = 0.0) -> None:
        self.seq += 1
        now = time.monotonic()
        self.sent[self.seq] = now
        raw = (float(position_m[0]), float(position_m[1]), float(position_m[2]))
        self.hand.remember(self.seq, now, raw)
        x, y, z = self.hand.position(raw, now)
        self.channels["haptic"].send(GLH1.pack(b"GLH1", self.seq, now, x, y, z, gripper, buttons))

    async def play(self, path, duration_s: float, rate_hz: float = 200.0, buttons: int = ENGAGE) -> None:
        """path(u) for u in [0, 1] over duration_s (a bounded count of packets), the button as the
        hand works it for the script's *buttons*."""
        n = max(1, int(duration_s * rate_hz))
        start = time.monotonic()
        for k in range(n + 1):
            self.send_haptic(path(k / n), self.hand.buttons(buttons, time.monotonic()))
            delay = start + (k + 1) / rate_hz - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)

    async def command(self, message: dict, timeout_s: float = 5.0) -> dict:
        message = {**message, "id": f"t{next(self._ids)}"}
        self.channels["command"].send(json.dumps(message))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for reply in self.messages:
                if reply.get("id") == message["id"]:
                    return reply
            await asyncio.sleep(0.01)
        raise AssertionError(f"no reply to {message}")

    async def close(self) -> None:
        if self.location is not None:
            url = urllib.parse.urljoin(self.whip_url, self.location)
            headers = {} if self.token is None else {"Authorization": f"Bearer {self.token}"}
            await self._http(url, b"", headers, "DELETE")
            self.location = None
        if self.pc is not None:
            await self.pc.close()

