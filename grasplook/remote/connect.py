"""The operator's end of the WebRTC link for a haptic device: a local UDP port ⇄ the `haptic` channel.

`grasplook remote connect WHIP_URL --token T` offers a peer connection to the cell's gateway
(WHIP, docs/remote.md), opens the `haptic` channel (unordered, no retransmissions) and the
`link` channel (its pings echoed, so the cell measures the round trip), and listens on a
loopback UDP port: every datagram that arrives there goes out on `haptic` as one message, and
every message from `haptic` (the GLF1 force replies, GLW1 wall models) goes back to the local
sender's address. So the Omega.7 bridge and `grasplook mock haptic` speak to it exactly as to
a daemon — `haptic-bridge --webrtc URL --token T` starts one for itself — and every safety rule
stays the cell's: when the link stalls, the cell's staleness stops the arm, and replies stop
arriving, so the bridge's own clock zeroes the force.

A process of its own (aiortc's DTLS and SCTP work stays out of the device's loop). It exits
non-zero when the link fails or closes, after a DELETE of its connection when it can.
"""

from __future__ import annotations

import asyncio
import http.client
import json
import logging
import os
import ssl
import subprocess
import sys
import tempfile
import time
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from grasplook.errors import GraspLookError, UsageError
from grasplook.remote.sctp_sender import EssentialRate, floor_bytes, tune

log = logging.getLogger("grasplook.remote")


class LinkError(GraspLookError):
    """The WebRTC link to the cell could not be made (refused, or ICE never connected)."""


def checked_link(whip_url: str, token: str | None, token_file: str | Path | None) -> tuple[str, str]:
    """(WHIP URL, control token) from the command line, or a UsageError saying what is wrong:
    the URL must be https:// (the token travels with the offer), the token given or read from
    *token_file*, and not empty."""
    if token_file is not None:
        try:
            token = Path(token_file).read_text().strip()
        except OSError as exc:
            raise UsageError(f"--token-file: {exc.strerror}: {token_file}") from None
    if not token:
        raise UsageError("--webrtc: needs --token or --token-file (the cell's control token), not empty")
    if not whip_url.startswith("https://"):
        raise UsageError(f"{whip_url} is not https:// (the token travels with the offer)")
    return whip_url, token

OPEN_TIMEOUT_S = 30.0     # ICE (through TURN: seconds) and the channels opening
MAX_DATAGRAM = 1024       # a haptic packet is 52 bytes: anything far larger is not one


@dataclass(frozen=True)
class Endpoint:
    whip_url: str
    token: str
    cafile: str | None = None            # the cell's certificate (self-signed: pin it by file)
    ice_servers: tuple[dict, ...] = ()   # [{"urls": [...], "username": ..., "credential": ...}]
    relay_only: bool = False


def _http(url: str, method: str, body: bytes, token: str, cafile: str | None) -> tuple[int, bytes, dict]:
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "https":
        raise ValueError(f"{url}: the WHIP URL must be https:// (the token travels in it)")
    context = ssl.create_default_context(cafile=cafile)
    if cafile is not None:
        context.check_hostname = False   # pinned by the file instead of the name
    if not parts.hostname:
        raise ValueError(f"{url}: no host in the WHIP URL")
    conn = http.client.HTTPSConnection(parts.hostname, parts.port, context=context, timeout=20.0)
    try:
        conn.request(method, parts.path or "/", body=body,
                     headers={"Content-Type": "application/sdp", "Authorization": f"Bearer {token}"})
        response = conn.getresponse()
        return response.status, response.read(), {k.lower(): v for k, v in response.getheaders()}
    finally:
        conn.close()


class _LocalPort(asyncio.DatagramProtocol):
    def __init__(self, forward) -> None:
        self.forward = forward
        self.transport: asyncio.DatagramTransport | None = None
        self.sender: tuple[str, int] | None = None   # the local device's address (the newest one)

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        if len(data) <= MAX_DATAGRAM:
            self.sender = addr
            self.forward(data)

    def reply(self, data: bytes) -> None:
        if self.transport is not None and self.sender is not None:
            self.transport.sendto(data, self.sender)


class Connector:
    """One peer connection to the cell and the local port in front of it."""

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.location: str | None = None
        self.sent = self.received = self.dropped = 0
        self.closed = asyncio.Event()
        self._pc: Any = None        # aiortc's RTCPeerConnection, imported only when connecting
        self._haptic: Any = None    # its `haptic` RTCDataChannel
        self._local: _LocalPort | None = None
        self._rate = EssentialRate()  # what goes to the cell (haptic, echoes): SCTP's window floor

    async def start(self, host: str = "127.0.0.1", port: int = 0) -> int:
        """Connect, open the channels and the local port; return the port."""
        from aiortc import RTCConfiguration, RTCIceServer, RTCPeerConnection, RTCSessionDescription
        from aiortc.rtcconfiguration import RTCIceTransportPolicy

        e = self.endpoint
        policy = RTCIceTransportPolicy.RELAY if e.relay_only else RTCIceTransportPolicy.ALL
        pc = RTCPeerConnection(RTCConfiguration(iceServers=[RTCIceServer(**s) for s in e.ice_servers] or None,
                                                iceTransportPolicy=policy))
        self._pc = pc
        haptic = pc.createDataChannel("haptic", ordered=False, maxRetransmits=0)
        link = pc.createDataChannel("link", ordered=False, maxRetransmits=0)
        self._haptic = haptic
        haptic.on("message", self._from_cell)
        link.on("message", lambda message: self._echo(link, message))   # the gateway's ping, echoed
        pc.on("connectionstatechange", self._state_changed)
        await pc.setLocalDescription(await pc.createOffer())
        try:
            status, body, headers = await asyncio.to_thread(_http, e.whip_url, "POST",
                                                            pc.localDescription.sdp.encode(), e.token, e.cafile)
        except (OSError, ValueError) as exc:   # refused, unreachable, a certificate that does not match
            await pc.close()
            raise LinkError(f"{e.whip_url}: {exc}") from None
        if status != 201:
            await pc.close()
            raise LinkError(f"{e.whip_url}: offer refused: {status} {body.decode(errors='replace').strip()}")
        self.location = urllib.parse.urljoin(e.whip_url, headers.get("location", ""))
        await pc.setRemoteDescription(RTCSessionDescription(body.decode(), "answer"))
        if pc.sctp is not None:  # as the gateway's: the window floor, FORWARD TSNs paced
            tune(pc.sctp, lambda srtt_s: floor_bytes(self._rate.bytes_per_s(time.monotonic()), srtt_s))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + OPEN_TIMEOUT_S
        while haptic.readyState != "open" or link.readyState != "open":
            if loop.time() > deadline or pc.connectionState in ("failed", "closed"):
                await self.close()
                raise LinkError(f"{e.whip_url}: the channels did not open (ICE {pc.iceConnectionState})")
            await asyncio.sleep(0.02)
        transport, protocol = await loop.create_datagram_endpoint(lambda: _LocalPort(self._to_cell),
                                                                  local_addr=(host, port))
        self._local = protocol
        return transport.get_extra_info("sockname")[1]

    def _echo(self, link: Any, message: bytes | str) -> None:
        # The gateway's side of `link` opens when our DCEP OPEN arrives, ours only when its ACK
        # does: on a lossy path its first pings come before that. aiortc refuses a send on a
        # channel not yet open with InvalidStateError, raised inside its SCTP receive loop, and
        # that takes the whole association (every channel) down. Such a ping goes unanswered:
        # the gateway counts it lost.
        if link.readyState != "open":
            return
        link.send(message)
        self._rate.add(time.monotonic(), len(message))

    def _to_cell(self, data: bytes) -> None:
        if self._haptic is not None and self._haptic.readyState == "open":
            self._haptic.send(data)
            self._rate.add(time.monotonic(), len(data))
            self.sent += 1
        else:
            self.dropped += 1

    def _from_cell(self, message) -> None:
        if isinstance(message, bytes) and self._local is not None:
            self.received += 1
            self._local.reply(message)

    async def _state_changed(self) -> None:
        if self._pc is not None and self._pc.connectionState in ("failed", "closed"):
            log.error("the WebRTC link to %s is %s", self.endpoint.whip_url, self._pc.connectionState)
            self.closed.set()

    async def close(self) -> None:
        if self._local is not None and self._local.transport is not None:
            self._local.transport.close()
        if self.location:
            try:
                await asyncio.to_thread(_http, self.location, "DELETE", b"", self.endpoint.token, self.endpoint.cafile)
            except (OSError, ValueError) as exc:
                log.warning("ending the connection at %s: %s", self.location, exc)
            self.location = None
        if self._pc is not None:
            await self._pc.close()
        self.closed.set()


def run_connect(endpoint: Endpoint, *, host: str, port: int, ready_file=None, log_level: str = "info") -> int:
    """`grasplook remote connect`: connect, serve the local port until a signal or the link ends."""
    from grasplook.remote.service import write_ready_file
    from grasplook.runner import run_service

    async def main(stop: asyncio.Event) -> int:
        connector = Connector(endpoint)
        local_port = await connector.start(host, port)
        print(f"haptic over WebRTC to {endpoint.whip_url}: send to udp {host}:{local_port} (Ctrl-C stops)",
              flush=True)
        if ready_file is not None:
            write_ready_file(ready_file, {"udp": f"{host}:{local_port}"})
        stopping = asyncio.create_task(stop.wait())
        ended = asyncio.create_task(connector.closed.wait())
        await asyncio.wait({stopping, ended}, return_when=asyncio.FIRST_COMPLETED)
        link_failed = ended.done() and not stopping.done()
        for task in (stopping, ended):
            task.cancel()
        await connector.close()
        print(f"{connector.sent} packets sent, {connector.received} replies received, "
              f"{connector.dropped} dropped before the channel opened", flush=True)
        return 1 if link_failed else 0

    return run_service(main, log_level=log_level)


class ConnectorProcess:
    """`grasplook remote connect` as a child of the device's process (the bridge, the mock player):
    `start()` returns the local UDP address to send the haptic packets to."""

    READY_S = 45.0

    def __init__(self, whip_url: str, token: str, cafile: str | None = None) -> None:
        self.whip_url, self.token, self.cafile = whip_url, token, cafile
        self.process: subprocess.Popen[bytes] | None = None
        self._scratch: tempfile.TemporaryDirectory[str] | None = None

    def start(self) -> tuple[str, int]:
        self._scratch = tempfile.TemporaryDirectory(prefix="grasplook-connect-")
        scratch = Path(self._scratch.name)
        token_file = scratch / "token"
        token_file.write_text(self.token)   # not on the command line, where `ps` shows it
        os.chmod(token_file, 0o600)
        ready = scratch / "ready.json"
        args = [sys.executable, "-m", "grasplook", "remote", "connect", self.whip_url, "--token-file", str(token_file),
                "--listen", "127.0.0.1:0", "--ready-file", str(ready)]
        if self.cafile:
            args += ["--cafile", self.cafile]
        self.process = subprocess.Popen(args)
        deadline = time.monotonic() + self.READY_S
        while not ready.exists():
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise LinkError(f"no WebRTC link to {self.whip_url} (see the messages above)")
            time.sleep(0.05)
        host, port = json.loads(ready.read_text())["udp"].rsplit(":", 1)
        return host, int(port)

    def stop(self) -> None:
        from grasplook.runner import stop_child

        stop_child(self.process)
        if self._scratch is not None:
            self._scratch.cleanup()
            self._scratch = None
