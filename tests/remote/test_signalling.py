"""Signalling on literal bytes: the HTTP request reader (grasplook/twin/http_front.py) and the
WHIP decisions (grasplook/remote/whip.py), with no sockets."""

import pytest

from grasplook.remote.whip import Delete, Offer, check_offer, route, sdp_problem
from grasplook.twin.http_front import HttpRequest, HttpResponse, RequestReader, first_bytes_verdict

TOKEN = "s3cret-token"
SDP = ("v=0\r\no=- 1 1 IN IP4 0.0.0.0\r\ns=-\r\nt=0 0\r\nm=application 9 UDP/DTLS/SCTP webrtc-datachannel\r\n"
       "a=ice-ufrag:abcd\r\na=ice-pwd:0123456789abcdefghijkl\r\na=fingerprint:sha-256 AB:CD\r\n")


def request(method="POST", path="/webrtc", body=None, **headers):
    body = SDP.encode() if body is None else body
    base = {"content-type": "application/sdp", "authorization": f"Bearer {TOKEN}"}
    base.update({k.replace("_", "-"): v for k, v in headers.items() if v is not None})
    for k in [k for k, v in headers.items() if v is None]:
        base.pop(k.replace("_", "-"), None)
    return HttpRequest(method, path, base, body)


def test_reader_collects_a_request_across_segments():
    reader = RequestReader(max_body_bytes=100)
    raw = b"POST /webrtc HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\nContent-Type: application/sdp\r\n\r\nv=0\r\n"
    assert reader.feed(raw[:10]) is None and reader.feed(raw[10:70]) is None
    got = reader.feed(raw[70:])
    assert got == HttpRequest("POST", "/webrtc", {"host": "x", "content-length": "5",
                                                  "content-type": "application/sdp"}, b"v=0\r\n")


@pytest.mark.parametrize("raw, status", [
    (b"POST /webrtc HTTP/1.1\r\nContent-Length: 101\r\n\r\n", 413),  # refused from its length, unread
    (b"POST /webrtc HTTP/1.1\r\n\r\n", 411),
    (b"POST webrtc HTTP/1.1\r\nContent-Length: 0\r\n\r\n", 400),
    (b"POST /webrtc HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n", 400),
    (b"POST /webrtc HTTP/1.1\r\n" + b"X: y\r\n" * 2000, 431),
])
def test_reader_refuses_with_one_line(raw, status):
    got = RequestReader(max_body_bytes=100).feed(raw)
    assert isinstance(got, HttpResponse) and got.status == status
    assert got.body.endswith(b"\n") and got.body.count(b"\n") == 1


def test_response_serializes_as_http_1_1():
    raw = HttpResponse(201, b"v=0\r\n", "application/sdp", (("Location", "/webrtc/ab"),)).serialize()
    head, body = raw.split(b"\r\n\r\n", 1)
    assert head.split(b"\r\n")[0] == b"HTTP/1.1 201 Created" and b"Location: /webrtc/ab" in head
    assert b"Content-Length: 5" in head and body == b"v=0\r\n"


def test_only_non_get_methods_are_diverted():
    assert first_bytes_verdict(b"POST /webrtc") is True and first_bytes_verdict(b"DELETE /") is True
    assert first_bytes_verdict(b"GET /twin HTTP/1.1") is False
    assert first_bytes_verdict(b"POS") is None


def test_an_offer_with_the_token_is_the_operator_s():
    assert check_offer(request(), token=TOKEN, allow_viewers=False) == Offer(SDP, "operator")


@pytest.mark.parametrize("headers, viewers, status", [
    ({"authorization": None}, False, 401),
    ({"authorization": "Bearer wrong"}, True, 401),  # a wrong token is never a viewer
    ({"authorization": "Basic czNjcmV0"}, False, 401),
    ({"content_type": "text/plain"}, False, 415),
])
def test_offers_refused(headers, viewers, status):
    got = check_offer(request(**headers), token=TOKEN, allow_viewers=viewers)
    assert isinstance(got, HttpResponse) and got.status == status


def test_without_a_token_only_where_viewers_are_allowed():
    assert check_offer(request(authorization=None), token=TOKEN, allow_viewers=True) == Offer(SDP, "viewer")


def test_no_control_token_configured_means_no_operator():
    got = check_offer(request(), token="", allow_viewers=False)
    assert isinstance(got, HttpResponse) and got.status == 401


@pytest.mark.parametrize("sdp, problem", [
    ("v=1\r\n", "first line"),
    ("v=0\r\nnot a line\r\n", "<letter>=<value>"),
    (SDP.replace("m=application 9 UDP/DTLS/SCTP webrtc-datachannel", "m=audio 9 RTP/AVP 0"), "data channels"),
    (SDP.replace("a=ice-ufrag:abcd\r\n", ""), "ice-ufrag"),
    (SDP.replace("a=fingerprint:sha-256 AB:CD\r\n", ""), "fingerprint"),
])
def test_sdp_problems_are_named(sdp, problem):
    assert problem in sdp_problem(sdp)
    assert check_offer(request(body=sdp.encode()), token=TOKEN, allow_viewers=False).status == 400


def test_delete_and_other_methods():
    assert route(request("DELETE", "/webrtc/abc123", b""), token=TOKEN, allow_viewers=False) == \
        Delete("abc123", "operator")
    assert route(request("DELETE", "/webrtc/../x", b""), token=TOKEN, allow_viewers=False).status == 404
    assert route(request("PUT"), token=TOKEN, allow_viewers=False).status == 405
    assert route(request(path="/other"), token=TOKEN, allow_viewers=False).status == 404
