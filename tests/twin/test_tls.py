"""HTTPS / wss on the twin port with a certificate from `grasplook tls make-cert`."""

import json
import shutil
import ssl
import subprocess
import sys
import time

import pytest
from websockets.asyncio.client import connect

from grasplook.config import SecuritySettings, TwinSettings
from grasplook.errors import UsageError
from grasplook.twin.server import TwinServer
from grasplook.twin.tls import subject_alt_names

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
HOST = "teleop-cell.test"


@pytest.fixture(scope="module")
def cert_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("certs")
    result = subprocess.run([sys.executable, "-m", "grasplook", "tls", "make-cert", "--host", HOST,
                             "--host", "192.168.1.20", "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return out


def test_certificate_names_the_host_localhost_and_the_ip(cert_dir):
    text = subprocess.run(["openssl", "x509", "-in", str(cert_dir / "cert.pem"), "-noout", "-ext", "subjectAltName"],
                          capture_output=True, text=True, check=True).stdout
    for name in (f"DNS:{HOST}", "IP Address:192.168.1.20", "DNS:localhost", "IP Address:127.0.0.1"):
        assert name in text, text
    assert (cert_dir / "key.pem").stat().st_mode & 0o077 == 0


def test_bad_host_is_a_usage_error():
    with pytest.raises(UsageError, match="--host"):
        subject_alt_names(["not a host!"])
    assert subject_alt_names(["::1", "localhost"]) == ["IP:::1", "DNS:localhost", "IP:127.0.0.1"]


def test_cli_exit_status_2_on_a_bad_host(tmp_path):
    result = subprocess.run([sys.executable, "-m", "grasplook", "tls", "make-cert", "--host", "a b", "--out",
                             str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "--host" in result.stderr


def test_cert_and_key_go_together(cert_dir):
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="tls_cert and tls_key go together"):
        TwinSettings(tls_cert=str(cert_dir / "cert.pem"))
    with pytest.raises(ValidationError, match="no such file"):
        TwinSettings(tls_cert="/nonexistent/cert.pem", tls_key="/nonexistent/key.pem")


def _server(cert_dir, token=""):
    settings = TwinSettings(port=0, tls_cert=str(cert_dir / "cert.pem"), tls_key=str(cert_dir / "key.pem"))
    return TwinServer(settings, SecuritySettings(control_token=token),
                      hello=lambda authorized: {"type": "hello", "control": {"authorized": authorized}},
                      state=lambda: {"type": "state", "t": time.monotonic()}, on_command=lambda message: None,
                      health=lambda: {"status": "ok"}, metrics=lambda: (b"", "text/plain"))


def _client_context(cert_dir) -> ssl.SSLContext:
    context = ssl.create_default_context(cafile=str(cert_dir / "cert.pem"))
    context.check_hostname = False  # the name checked below is by SNI-free IP; the chain is what is verified
    return context


async def test_wss_hello_for_a_client_that_trusts_the_certificate(cert_dir):
    server = _server(cert_dir, token="s3cret")
    await server.start()
    try:
        assert server.scheme == "wss"
        trusted = ssl.create_default_context(cafile=str(cert_dir / "cert.pem"))  # hostname checked: localhost SAN
        async with connect(f"wss://localhost:{server.port}/twin", ssl=trusted,
                           origin=f"https://localhost:{server.port}") as ws:  # same-origin https page
            hello = json.loads(await ws.recv())
            assert hello["type"] == "hello" and hello["control"]["authorized"] is False
            await ws.send(json.dumps({"type": "auth", "id": 1, "token": "s3cret"}))
            assert json.loads(await ws.recv()) == {"type": "ack", "id": 1, "command": "auth"}
        # a client that does not trust it is refused by TLS itself
        with pytest.raises(ssl.SSLCertVerificationError):
            async with connect(f"wss://localhost:{server.port}/twin", ssl=ssl.create_default_context()):
                pass
        # plain ws:// on the TLS port gets nothing
        with pytest.raises(Exception):  # noqa: B017 — the handshake fails one way or another
            async with connect(f"ws://127.0.0.1:{server.port}/twin", open_timeout=3):
                pass
    finally:
        await server.close()


async def test_https_origin_allow_list(cert_dir):
    import dataclasses  # noqa: F401 — settings are frozen pydantic models; build a new one

    settings = TwinSettings(port=0, tls_cert=str(cert_dir / "cert.pem"), tls_key=str(cert_dir / "key.pem"),
                            allowed_origins=("https://192.168.1.20:8765",))
    server = TwinServer(settings, SecuritySettings(),
                        hello=lambda authorized: {"type": "hello"}, state=dict, on_command=lambda message: None,
                        health=dict, metrics=lambda: (b"", "text/plain"))
    await server.start()
    try:
        url = f"wss://127.0.0.1:{server.port}/twin"
        async with connect(url, ssl=_client_context(cert_dir), origin="https://192.168.1.20:8765") as ws:
            assert json.loads(await ws.recv())["type"] == "hello"
        with pytest.raises(Exception, match="403"):
            async with connect(url, ssl=_client_context(cert_dir), origin="https://evil.example:8765"):
                pass
    finally:
        await server.close()
