"""POST /webrtc on the twin's port: the daemon's relay (grasplook/remote/relay.py) hands the offer
to a gateway over loopback TLS and its answer back; everything else stays 404/405 there."""

import asyncio
import re
import ssl
import time

import pytest

from grasplook.config import SecuritySettings, TwinSettings
from grasplook.remote.gateway import Gateway, from_this_host
from grasplook.remote.peer import DaemonAddress
from grasplook.remote.relay import GatewayRelay
from grasplook.remote.settings import RemoteSettings
from grasplook.twin.http_front import HttpRequest
from grasplook.twin.server import TwinServer
from grasplook.twin.tls import make_cert
from tests.remote.client import RemoteOperator, post

TOKEN = "relay-test-token"


@pytest.fixture
async def twin_and_gateway(tmp_path):
    cert, key = make_cert(["127.0.0.1"], tmp_path)
    server_ssl = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    server_ssl.load_cert_chain(cert, key)
    client_ssl = ssl.create_default_context(cafile=str(cert))
    client_ssl.check_hostname = False
    relay = GatewayRelay("127.0.0.1", 0, client_ssl)
    twin = TwinServer(TwinSettings(port=0, tls_cert=str(cert), tls_key=str(key)), SecuritySettings(control_token=TOKEN),
                      hello=lambda authorized: {"type": "hello", "control": {"authorized": authorized}},
                      state=lambda: {"type": "state", "t": time.monotonic()}, on_command=lambda message: None,
                      health=lambda: {"status": "ok"}, metrics=lambda: (b"", "text/plain"), http_handler=relay,
                      more_metrics=relay.metrics)
    await twin.start()
    gateway = Gateway(RemoteSettings(port=0), DaemonAddress(f"wss://127.0.0.1:{twin.port}/twin", ("127.0.0.1", 9),
                                                            client_ssl, TOKEN), token=TOKEN, ssl_context=server_ssl)
    await gateway.start()
    relay.port = gateway.port
    broadcast = asyncio.create_task(twin.run_broadcast())
    yield twin, gateway, str(cert)
    broadcast.cancel()
    await gateway.close()
    await twin.close()


async def test_an_offer_on_the_twin_port_reaches_the_gateway(twin_and_gateway):
    twin, gateway, cafile = twin_and_gateway
    url = f"https://127.0.0.1:{twin.port}/webrtc"
    refused = await asyncio.to_thread(post, url, b"v=0\r\n", {"Content-Type": "application/sdp"}, cafile)
    assert refused.status == 401 and refused.headers["www-authenticate"].startswith("Bearer")
    other = await asyncio.to_thread(post, f"https://127.0.0.1:{twin.port}/health", b"", {}, cafile)
    assert other.status == 404 and not gateway.refused.get(404)  # answered by the relay, never forwarded
    op = RemoteOperator(url, TOKEN, cafile, ice_servers=[])
    await op.connect(labels=("twin", "command"))
    try:
        assert op.location.startswith("/webrtc/") and len(gateway.peers) == 1
        deadline = time.monotonic() + 5
        while len(op.states) < 5 and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert len(op.states) >= 5 and "link" in op.state
    finally:
        await op.close()  # DELETE through the twin port too
    assert not gateway.peers


async def test_a_twin_channel_opened_as_grasplook_msgpack_gets_whole_compact_states(twin_and_gateway):
    twin, gateway, cafile = twin_and_gateway
    op = RemoteOperator(f"https://127.0.0.1:{twin.port}/webrtc", TOKEN, cafile, ice_servers=[])
    await op.connect(labels=("twin", "command", "link"), twin_protocol="grasplook.msgpack")
    try:
        deadline = time.monotonic() + 5
        while len(op.states) < 5 and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert len(op.states) >= 5
        state = op.state                    # decoded from one binary message, alone
        assert state["type"] == "state" and state["full"] is True and "link" in state and "objects" in state
        assert [s["seq"] for _, s in op.states] == sorted(s["seq"] for _, s in op.states)
    finally:
        await op.close()


async def test_the_relay_says_when_no_gateway_answers():
    relay = GatewayRelay("127.0.0.1", 9, None)  # discard port: nothing listens
    answer = await relay(HttpRequest("POST", "/webrtc", {}, b"v=0"))
    assert answer.status == 502 and answer.body.count(b"\n") == 1
    assert (await relay.metrics()).endswith(b"grasplook_remote_gateway_reachable 0\n")


def sample(text: str, name: str, **labels: str) -> float | None:
    """One sample's value from Prometheus text (labels in any order), or None."""
    for line in text.splitlines():
        match = re.fullmatch(rf"{name}(?:{{(.*)}})? (\S+)", line)
        if match and dict(re.findall(r'(\w+)="([^"]*)"', match.group(1) or "")) == labels:
            return float(match.group(2))
    return None


async def test_the_daemon_s_metrics_carry_the_gateway_s_peers_and_their_links(twin_and_gateway):
    twin, gateway, cafile = twin_and_gateway
    base = f"https://127.0.0.1:{twin.port}"

    async def scrape() -> str:
        return (await asyncio.to_thread(post, base + "/metrics", b"", {}, cafile, method="GET")).body.decode()

    idle = await scrape()
    assert sample(idle, "grasplook_remote_gateway_reachable") == 1.0
    assert sample(idle, "grasplook_remote_peers", role="operator") == 0.0
    op = RemoteOperator(base + "/webrtc", TOKEN, cafile, ice_servers=[])
    await op.connect()
    try:
        deadline = time.monotonic() + 10
        while True:   # until the link's round trip is measured and the gateway has counted haptic packets
            op.send_haptic()
            busy = await scrape()
            rtt_s = sample(busy, "grasplook_remote_link_rtt_seconds", peer="1", role="operator")
            haptic_in = sample(busy, "grasplook_remote_peer_haptic_in_total", peer="1", role="operator")
            if (rtt_s is not None and haptic_in) or time.monotonic() > deadline:
                break
            await asyncio.sleep(0.05)
        assert sample(busy, "grasplook_remote_peers", role="operator") == 1.0
        assert rtt_s is not None and 0.0 < rtt_s < 0.05, busy                # the link's own figure, in seconds
        assert haptic_in, busy                                               # the peer's counters
        assert op.location.split("/")[-1] not in busy                        # the connection id is not published
    finally:
        await op.close()
    assert sample(await scrape(), "grasplook_remote_link_rtt_seconds", peer="1", role="operator") is None
    # the gateway's own port faces the operator's network: its /metrics only for this host
    assert (await gateway.handle(HttpRequest("GET", "/metrics", {}, b""), local=False)).status == 404
    assert (await gateway.handle(HttpRequest("GET", "/metrics", {}, b""), local=True)).status == 200


def test_metrics_only_for_this_host():
    assert from_this_host(("127.0.0.1", 40000), ("127.0.0.1", 8766))
    assert from_this_host(("::1", 40000, 0, 0), ("::1", 8766, 0, 0))
    assert from_this_host(("10.77.0.1", 40000), ("10.77.0.1", 8766))       # the relay, to the gateway's interface
    assert not from_this_host(("10.77.0.2", 40000), ("10.77.0.1", 8766))   # the operator's network
    assert not from_this_host(None, ("10.77.0.1", 8766))
