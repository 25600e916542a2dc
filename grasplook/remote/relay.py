"""POST /webrtc and DELETE /webrtc/<id> on the twin's port, passed to the gateway over loopback.

Runs in the daemon's process (no aiortc, no DTLS or SCTP: one TLS request per offer to the
gateway, nothing per packet). The gateway decides everything (token, SDP, size: whip.py), so a
remote client gets the same answers on either port; anything but /webrtc is 404 here and never
leaves this process. The daemon's `GET /metrics` also asks the gateway for its own families
(`metrics()`: the peers' link figures, grasplook/remote/metrics.py).

The spine hands `relay_handler(settings)` to TwinServer(http_handler=...).
"""

from __future__ import annotations

import asyncio
import logging
import ssl
from http import HTTPStatus

from grasplook.config import Settings
from grasplook.remote.whip import WHIP_PATH
from grasplook.twin.http_front import HttpRequest, HttpResponse

log = logging.getLogger("grasplook.remote")

FORWARDED_HEADERS = ("content-type", "authorization")
ANSWER_TIMEOUT_S = 8.0  # the gateway gathers every ICE candidate before it answers (TURN: seconds)
MAX_ANSWER_BYTES = 65536
METRICS_TIMEOUT_S = 1.0  # a scrape waits no longer for the gateway's half


def parse_response(raw: bytes) -> HttpResponse | None:
    """The gateway's HTTP/1.1 answer (Content-Length framed), or None while incomplete."""
    end = raw.find(b"\r\n\r\n")
    if end < 0:
        return None
    status_line, *lines = raw[:end].decode("latin-1").split("\r\n")
    headers = {}
    for line in lines:
        name, _, value = line.partition(":")
        headers[name.strip().lower()] = value.strip()
    length = int(headers.get("content-length", "0"))
    body = raw[end + 4:end + 4 + length]
    if len(body) < length:
        return None
    kept = tuple((name.title(), value) for name, value in headers.items() if name in ("location", "www-authenticate"))
    return HttpResponse(int(status_line.split(" ")[1]), body, headers.get("content-type", "text/plain; charset=utf-8"),
                        kept)


class GatewayRelay:
    def __init__(self, host: str, port: int, ssl_context: ssl.SSLContext | None) -> None:
        self.host, self.port, self._ssl = host, port, ssl_context

    async def __call__(self, request: HttpRequest) -> HttpResponse:
        path = request.path.split("?", 1)[0]
        if path != WHIP_PATH and not path.startswith(WHIP_PATH + "/"):
            return HttpResponse.text(HTTPStatus.NOT_FOUND.value, f"{request.method} {path}: not served here")
        headers = [f"{name}: {request.headers[name]}" for name in FORWARDED_HEADERS if name in request.headers]
        try:
            return await self._exchange(request.method, path, headers, request.body)
        except (OSError, TimeoutError, ValueError, ssl.SSLError) as exc:
            log.warning("WebRTC gateway at %s:%d: %s", self.host, self.port, exc)
            return HttpResponse.text(HTTPStatus.BAD_GATEWAY.value, "the WebRTC gateway does not answer")

    async def metrics(self) -> bytes:
        """The gateway's /metrics (its peers' link figures) for the daemon's own, and whether it answered."""
        try:
            response = await self._exchange("GET", "/metrics", [], b"", timeout_s=METRICS_TIMEOUT_S)
            reachable = response.status == HTTPStatus.OK.value
        except (OSError, TimeoutError, ValueError, ssl.SSLError) as exc:
            log.debug("WebRTC gateway's /metrics: %s", exc)
            reachable = False
        head = (b"# HELP grasplook_remote_gateway_reachable 1 when the WebRTC gateway answered this scrape\n"
                b"# TYPE grasplook_remote_gateway_reachable gauge\n"
                b"grasplook_remote_gateway_reachable %d\n" % reachable)
        return head + (response.body if reachable else b"")

    async def _exchange(self, method: str, path: str, headers: list[str], body: bytes, *,
                        timeout_s: float = ANSWER_TIMEOUT_S) -> HttpResponse:
        head = [f"{method} {path} HTTP/1.1", f"Host: {self.host}:{self.port}", f"Content-Length: {len(body)}",
                "Connection: close", *headers]
        async with asyncio.timeout(timeout_s):
            reader, writer = await asyncio.open_connection(self.host, self.port, ssl=self._ssl)
            try:
                writer.write(("\r\n".join(head) + "\r\n\r\n").encode("latin-1") + body)
                raw = b""
                while (response := parse_response(raw)) is None:
                    data = await reader.read(65536)
                    if not data or len(raw) > MAX_ANSWER_BYTES:
                        raise ConnectionError("the gateway's answer ended early")
                    raw += data
            finally:
                writer.close()
        return response


def relay_handler(settings: Settings) -> GatewayRelay | None:
    """The twin server's handler for non-GET requests: the relay when [remote] is enabled, else None (405)."""
    remote = settings.remote
    if not remote.enabled:
        return None
    context = ssl.create_default_context(cafile=settings.twin.tls_cert)
    context.check_hostname = False  # our own gateway on loopback: pinned by the certificate file
    host = "127.0.0.1" if remote.host in ("0.0.0.0", "") else remote.host
    return GatewayRelay(host, remote.port, context)

