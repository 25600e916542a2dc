"""POST /webrtc on the twin's port: the daemon's relay (grasplook/remote/relay.py) hands the offer
to a gateway over loopback TLS and its answer back; everything else stays 404/405 there."""

import asyncio
import ssl
import time

import pytest

from grasplook.config import SecuritySettings, TwinSettings
from grasplook.remote.gateway import Gateway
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
                      health=lambda: {"status": "ok"}, metrics=lambda: (b"", "text/plain"), http_handler=relay)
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


async def test_the_relay_says_when_no_gateway_answers():
    relay = GatewayRelay("127.0.0.1", 9, None)  # discard port: nothing listens
    answer = await relay(HttpRequest("POST", "/webrtc", {}, b"v=0"))
    assert answer.status == 502 and answer.body.count(b"\n") == 1
