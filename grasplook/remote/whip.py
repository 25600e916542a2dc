"""WHIP-style signalling (RFC 9725), sans-I/O: one HTTP request in, an offer to answer or a refusal out.

    POST /webrtc            Content-Type: application/sdp, Authorization: Bearer <control token>
                            → 201 Created, the answer (application/sdp), Location: /webrtc/<id>
    DELETE /webrtc/<id>     Authorization as above (or none, for a viewer's own connection) → 200

Refusals are one line of reason and create nothing: 401 no or wrong token, 400 an offer that is
not a WebRTC data-channel SDP, 413 an offer over ``[remote] max_offer_bytes`` (refused from its
Content-Length, before it is read: grasplook/twin/http_front.py), 415 not application/sdp,
404/405 anything else. Without the token a client may connect as a read-only *viewer* only
where ``[remote] allow_viewers`` says so; a viewer never gets the haptic channel.
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from http import HTTPStatus
from typing import Literal

from grasplook.twin.http_front import HttpRequest, HttpResponse

WHIP_PATH = "/webrtc"
SDP_CONTENT_TYPE = "application/sdp"
MAX_SDP_LINE = 4096
Role = Literal["operator", "viewer"]


@dataclass(frozen=True)
class Offer:
    sdp: str
    role: Role


@dataclass(frozen=True)
class Delete:
    peer_id: str
    role: Role


def _refuse(status: HTTPStatus, reason: str, *headers: tuple[str, str]) -> HttpResponse:
    return HttpResponse(status.value, (reason + "\n").encode(), headers=headers)


def role_of(request: HttpRequest, token: str, allow_viewers: bool) -> Role | HttpResponse:
    """Who is asking: the operator (the control token), a viewer (no Authorization, where allowed),
    or a refusal (401)."""
    header = request.headers.get("authorization")
    challenge = ("WWW-Authenticate", 'Bearer realm="grasplook"')
    if header is None:
        if allow_viewers:
            return "viewer"
        return _refuse(HTTPStatus.UNAUTHORIZED, "Authorization: Bearer <control token> required", challenge)
    scheme, _, given = header.partition(" ")
    if scheme.lower() != "bearer" or not token or not hmac.compare_digest(given.strip().encode(), token.encode()):
        return _refuse(HTTPStatus.UNAUTHORIZED, "wrong control token", challenge)
    return "operator"


def sdp_problem(sdp: str) -> str | None:
    """Why *sdp* is not an offer this gateway can answer (None: it looks like one)."""
    lines = sdp.replace("\r\n", "\n").rstrip("\n").split("\n")
    if not lines or lines[0] != "v=0":
        return "not an SDP offer: the first line must be v=0"
    if any(len(line) > MAX_SDP_LINE for line in lines):
        return f"an SDP line is longer than {MAX_SDP_LINE} characters"
    if any(len(line) < 2 or line[1] != "=" for line in lines):
        return "not an SDP offer: every line must be <letter>=<value>"
    media = [line for line in lines if line.startswith("m=")]
    if not any(line.startswith("m=application") and "webrtc-datachannel" in line for line in media):
        return "the offer has no data channels (m=application ... webrtc-datachannel): open the channels first"
    if not any(line.startswith("a=ice-ufrag:") for line in lines):
        return "the offer has no ICE credentials (a=ice-ufrag)"
    if not any(line.startswith("a=fingerprint:") for line in lines):
        return "the offer has no DTLS fingerprint (a=fingerprint)"
    return None


def check_offer(request: HttpRequest, *, token: str, allow_viewers: bool) -> Offer | HttpResponse:
    """A POST /webrtc request → the offer to answer, or its refusal."""
    path = request.path.split("?", 1)[0]
    if path != WHIP_PATH:
        return _refuse(HTTPStatus.NOT_FOUND, f"offers go to POST {WHIP_PATH}")
    role = role_of(request, token, allow_viewers)
    if isinstance(role, HttpResponse):
        return role
    content_type = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    if content_type != SDP_CONTENT_TYPE:
        return _refuse(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, f"the offer must be sent as {SDP_CONTENT_TYPE}")
    try:
        sdp = request.body.decode("utf-8")
    except UnicodeDecodeError:
        return _refuse(HTTPStatus.BAD_REQUEST, "the offer is not UTF-8 text")
    problem = sdp_problem(sdp)
    if problem is not None:
        return _refuse(HTTPStatus.BAD_REQUEST, problem)
    return Offer(sdp, role)


def check_delete(request: HttpRequest, *, token: str, allow_viewers: bool) -> Delete | HttpResponse:
    """A DELETE /webrtc/<id> request → the connection to end, or its refusal."""
    path = request.path.split("?", 1)[0]
    prefix = WHIP_PATH + "/"
    if not path.startswith(prefix) or not path[len(prefix):].isalnum():
        return _refuse(HTTPStatus.NOT_FOUND, f"end a connection with DELETE {WHIP_PATH}/<id> (its Location)")
    role = role_of(request, token, allow_viewers)
    if isinstance(role, HttpResponse):
        return role
    return Delete(path[len(prefix):], role)


def route(request: HttpRequest, *, token: str, allow_viewers: bool) -> Offer | Delete | HttpResponse:
    if request.method == "POST":
        return check_offer(request, token=token, allow_viewers=allow_viewers)
    if request.method == "DELETE":
        return check_delete(request, token=token, allow_viewers=allow_viewers)
    if request.method == "OPTIONS":
        return HttpResponse(HTTPStatus.NO_CONTENT.value, headers=(("Allow", "POST, DELETE, OPTIONS"),))
    return _refuse(HTTPStatus.METHOD_NOT_ALLOWED, f"{request.method} is not served here", ("Allow", "POST, DELETE"))


def answer(sdp: str, peer_id: str) -> HttpResponse:
    return HttpResponse(HTTPStatus.CREATED.value, sdp.encode(), content_type=SDP_CONTENT_TYPE,
                        headers=(("Location", f"{WHIP_PATH}/{peer_id}"),))
