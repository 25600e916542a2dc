"""The WebRTC gateway: a process of its own beside the daemon (`grasplook remote gateway`).

It takes WHIP offers (grasplook/remote/whip.py) over HTTPS, answers each with an aiortc peer
connection, and moves that peer's data channels to the daemon's loopback endpoints
(grasplook/remote/peer.py). The daemon's process never imports aiortc or any DTLS/SCTP code:
per-packet crypto and SCTP work stay here, off the control path.

A peer ends on DELETE, when its ICE connection fails or stays disconnected for
``[remote] disconnected_close_s``, when the daemon's twin websocket closes, or at shutdown.
Its haptic packets stop reaching the daemon the moment the link stalls, so the daemon's own
staleness rule (``[haptic] stale_s``, its own clock) stops the arm, and nothing moves again
before a release and a press.
"""

from __future__ import annotations

import asyncio
import ipaddress
import itertools
import logging
import secrets
import ssl
from http import HTTPStatus
from importlib import resources
from typing import Any

from aiortc import RTCConfiguration, RTCIceServer, RTCPeerConnection, RTCSessionDescription
from websockets.exceptions import InvalidHandshake

from grasplook.remote import metrics
from grasplook.remote.link import LinkMeter
from grasplook.remote.peer import DaemonAddress, Peer
from grasplook.remote.sctp_sender import tune
from grasplook.remote.settings import RemoteSettings
from grasplook.remote.whip import Delete, Offer, answer, route
from grasplook.twin.http_front import REQUEST_TIMEOUT_S, HttpRequest, HttpResponse, RequestReader

log = logging.getLogger("grasplook.remote")

METRICS_PATH = "/metrics"


def ice_configuration(settings: RemoteSettings) -> RTCConfiguration:
    servers = [RTCIceServer(urls=list(s.urls), username=s.username or None, credential=s.credential or None)
               for s in settings.ice_servers]
    return RTCConfiguration(iceServers=servers or None)


def sctp_rtt_s(pc: RTCPeerConnection) -> float | None:
    """The association's smoothed round trip (aiortc keeps it as RTCSctpTransport._srtt)."""
    return getattr(pc.sctp, "_srtt", None)


def viewer_file(path: str) -> HttpResponse:
    """The browser viewer's files (grasplook/web, its allow-list) and its WebRTC transport."""
    from grasplook.web import resolve

    if path.split("?", 1)[0] == "/webrtc.js":
        body = resources.files("grasplook.web").joinpath("webrtc.js").read_bytes()
        return HttpResponse(HTTPStatus.OK.value, body, "text/javascript; charset=utf-8")
    found = resolve(path)
    if found is None:
        return HttpResponse.text(HTTPStatus.NOT_FOUND.value, "not found")
    return HttpResponse(HTTPStatus.OK.value, found[0], found[1])


def from_this_host(peername: Any, sockname: Any) -> bool:
    """Whether a TCP peer (asyncio's peername) is on this host: a loopback address, or the
    address it reached us at (the daemon's relay to a gateway bound to one interface)."""
    try:
        peer = ipaddress.ip_address(peername[0])
        return peer.is_loopback or peer == ipaddress.ip_address(sockname[0])
    except (TypeError, IndexError, ValueError):
        return False


def sctp_backlog(pc: RTCPeerConnection) -> tuple[int, int]:
    """User-data bytes the association holds back for its congestion window, and those in flight
    (aiortc's _outbound_queue and _flight_size)."""
    queued = sum(len(chunk.user_data) for chunk in getattr(pc.sctp, "_outbound_queue", ()))
    return queued, getattr(pc.sctp, "_flight_size", 0)


class Gateway:
    def __init__(self, settings: RemoteSettings, daemon: DaemonAddress, *, token: str,
                 ssl_context: ssl.SSLContext | None) -> None:
        self.settings = settings
        self.daemon = daemon
        self._token = token
        self._ssl = ssl_context
        self.peers: dict[str, tuple[Peer, RTCPeerConnection]] = {}
        self._server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task] = set()
        self.port = settings.port
        self.refused: dict[int, int] = {}  # HTTP status -> count
        self.numbers: dict[str, int] = {}  # peer id -> the order it connected in (its /metrics label)
        self._next_number = itertools.count(1)
        self._registry = metrics.make_registry(self)

    @property
    def whip_url(self) -> str:
        scheme = "https" if self._ssl is not None else "http"
        return f"{scheme}://{self.settings.host}:{self.port}/webrtc"

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._connection, self.settings.host, self.settings.port,
                                                  ssl=self._ssl, ssl_handshake_timeout=5.0)
        self.port = self._server.sockets[0].getsockname()[1]
        log.info("WebRTC gateway: offers at %s, daemon at %s and udp %s:%d", self.whip_url, self.daemon.twin_url,
                 *self.daemon.haptic_udp)

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
        for peer_id in list(self.peers):
            await self.end(peer_id, "gateway stopping")
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    # --- HTTP --------------------------------------------------------------------------
    async def _connection(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        request_reader = RequestReader(self.settings.max_offer_bytes)
        response: HttpResponse | None = None
        local = from_this_host(writer.get_extra_info("peername"), writer.get_extra_info("sockname"))
        try:
            async with asyncio.timeout(REQUEST_TIMEOUT_S):
                while response is None:
                    data = await reader.read(65536)
                    if not data:
                        return
                    outcome = request_reader.feed(data)
                    if isinstance(outcome, HttpResponse):
                        response = outcome
                    elif isinstance(outcome, HttpRequest):
                        response = await self.handle(outcome, local=local)
        except TimeoutError:
            response = HttpResponse.text(HTTPStatus.REQUEST_TIMEOUT.value, "request not complete in time")
        except (ConnectionError, ssl.SSLError):
            return
        finally:
            if response is not None:
                if response.status >= 400:
                    self.refused[response.status] = self.refused.get(response.status, 0) + 1
                writer.write(response.serialize())
                try:
                    await writer.drain()
                except (ConnectionError, ssl.SSLError):
                    pass
            writer.close()

    async def handle(self, request: HttpRequest, *, local: bool = False) -> HttpResponse:
        """One signalling request (also the daemon's relay for POST /webrtc on the twin's port),
        GET of a viewer file (the viewer at https://GATEWAY/?remote=1 needs no other port), or
        GET /metrics from this host (*local*: the daemon folds them into its own)."""
        if request.method == "GET":
            if local and request.path.split("?", 1)[0] == METRICS_PATH:
                return HttpResponse(HTTPStatus.OK.value, metrics.render(self._registry), metrics.CONTENT_TYPE)
            return viewer_file(request.path)
        routed = route(request, token=self._token, allow_viewers=self.settings.allow_viewers)
        if isinstance(routed, Offer):
            return await self._offer(routed)
        if isinstance(routed, Delete):
            entry = self.peers.get(routed.peer_id)
            if entry is None or (routed.role == "viewer" and entry[0].role != "viewer"):
                return HttpResponse.text(HTTPStatus.NOT_FOUND.value, "no such connection")
            await self.end(routed.peer_id, "DELETE")
            return HttpResponse(HTTPStatus.OK.value)
        return routed

    async def _offer(self, offer: Offer) -> HttpResponse:
        if len(self.peers) >= self.settings.max_peers:
            return HttpResponse.text(HTTPStatus.SERVICE_UNAVAILABLE.value,
                                     f"{self.settings.max_peers} peers connected already ([remote] max_peers)")
        peer_id = secrets.token_hex(16)
        pc = RTCPeerConnection(ice_configuration(self.settings))
        meter = LinkMeter(self.settings.degraded_rtt_ms, self.settings.degraded_loss, self.settings.report_interval_s)
        peer = Peer(peer_id, offer.role, self.daemon, meter,
                    camera_max_frame_bytes=self.settings.camera_max_frame_bytes, rtt_s=lambda: sctp_rtt_s(pc),
                    sctp_backlog=lambda: sctp_backlog(pc))
        try:
            await pc.setRemoteDescription(RTCSessionDescription(offer.sdp, "offer"))
        except (ValueError, KeyError, IndexError) as exc:  # aiortc's parser on an SDP our checks let by
            await pc.close()
            return HttpResponse.text(HTTPStatus.BAD_REQUEST.value, f"the offer cannot be used: {exc}")
        if pc.sctp is not None:
            tune(pc.sctp, peer.window_floor)
        try:
            await peer.start()
        except (OSError, TimeoutError, InvalidHandshake) as exc:
            await peer.close()
            await pc.close()
            log.error("peer refused: the daemon's endpoints cannot be reached: %s", exc)
            return HttpResponse.text(HTTPStatus.BAD_GATEWAY.value, "the daemon cannot be reached")
        pc.on("datachannel", peer.add_channel)
        pc.on("connectionstatechange", lambda: self._state_changed(peer_id, pc))
        self.peers[peer_id] = (peer, pc)
        self.numbers[peer_id] = next(self._next_number)
        self._spawn(self._watch(peer), f"remote-watch-{peer_id[:8]}")
        await pc.setLocalDescription(await pc.createAnswer())  # gathers every candidate: no trickle
        log.info("peer %s connected as %s", peer_id[:8], offer.role)
        return answer(pc.localDescription.sdp, peer_id)

    def _spawn(self, coroutine: Any, name: str) -> None:
        task = asyncio.create_task(coroutine, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def _state_changed(self, peer_id: str, pc: RTCPeerConnection) -> None:
        log.info("peer %s: connection %s", peer_id[:8], pc.connectionState)
        if pc.connectionState in ("failed", "closed"):
            self._spawn(self.end(peer_id, f"connection {pc.connectionState}"), f"remote-end-{peer_id[:8]}")

    async def _watch(self, peer: Peer) -> None:
        """End a peer whose daemon side closed, or whose link stays down past disconnected_close_s."""
        down_s = 0.0
        step_s = 0.25
        while peer.peer_id in self.peers:
            try:
                async with asyncio.timeout(step_s):
                    await peer.closed.wait()
            except TimeoutError:
                pass
            else:
                await self.end(peer.peer_id, "the daemon's twin websocket closed")
                return
            pc = self.peers[peer.peer_id][1] if peer.peer_id in self.peers else None
            down_s = down_s + step_s if pc is not None and pc.connectionState == "disconnected" else 0.0
            if down_s >= self.settings.disconnected_close_s:
                await self.end(peer.peer_id, f"disconnected for {down_s:.1f} s")
                return

    async def end(self, peer_id: str, why: str) -> None:
        entry = self.peers.pop(peer_id, None)
        self.numbers.pop(peer_id, None)
        if entry is None:
            return
        peer, pc = entry
        log.info("peer %s ended: %s (haptic in %d, replies out %d, states out %d)", peer_id[:8], why,
                 peer.counters.haptic_in, peer.counters.replies_out, peer.counters.states_out)
        await peer.close()
        await pc.close()
