"""`serve` with `[remote] enabled`: the WebRTC gateway starts as a child process of its own, the
twin's port relays `POST /webrtc` to it, and it stops with the daemon (docs/remote.md)."""

from __future__ import annotations

import os
import re
import ssl
import urllib.error
import urllib.request

import pytest

from grasplook.twin.tls import make_cert
from tests.e2e.daemon import start_daemon, wait_for_log
from tests.remote.cell import TOKEN

pytestmark = pytest.mark.slow


def post(url: str, body: bytes, context, token: str | None = None) -> tuple[int, str]:
    headers = {"Content-Type": "application/sdp", **({"Authorization": f"Bearer {token}"} if token else {})}
    request = urllib.request.Request(url, data=body, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=15, context=context) as response:
            return response.status, response.read().decode()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read().decode()


def test_serve_starts_the_gateway_relays_offers_and_stops_it(tmp_path):
    cert, key = make_cert(["127.0.0.1", "localhost"], tmp_path / "tls")
    daemon = start_daemon(tmp_path, extra_env={
        "GRASPLOOK_SECURITY__CONTROL_TOKEN": TOKEN, "GRASPLOOK_TWIN__TLS_CERT": str(cert),
        "GRASPLOOK_TWIN__TLS_KEY": str(key), "GRASPLOOK_REMOTE__ENABLED": "true", "GRASPLOOK_REMOTE__PORT": "0",
        "GRASPLOOK_PERCEPTION__ENABLED": "false"})
    try:
        wait_for_log(daemon.process, daemon.log_path, "WebRTC gateway (pid", timeout_s=40)
        gateway_pid = int(re.search(r"WebRTC gateway \(pid (\d+)\)", daemon.log()).group(1))
        context = ssl.create_default_context(cafile=str(cert))
        context.check_hostname = False
        url = daemon.endpoints["twin_url"].replace("wss://", "https://").removesuffix("/twin") + "/webrtc"
        status, text = post(url, b"v=0\r\n", context)
        assert status == 401, (status, text)                     # the gateway's answer, through the twin's port
        status, text = post(url, b"not an offer", context, token=TOKEN)
        assert status == 400 and "\n" not in text.strip(), (status, text)
        metrics_url = url.removesuffix("/webrtc") + "/metrics"
        with urllib.request.urlopen(metrics_url, timeout=15, context=context) as response:
            scraped = response.read().decode()
        assert "grasplook_remote_gateway_reachable 1" in scraped           # the gateway's half of the scrape
        assert 'grasplook_remote_requests_refused_total{status="401"} 1.0' in scraped
        assert "grasplook_haptic_accepted_total" in scraped                # and the daemon's own
        os.kill(gateway_pid, 0)                                   # alive, a process of its own
        assert gateway_pid != daemon.process.pid
    finally:
        assert daemon.terminate() == 0
    with pytest.raises(ProcessLookupError):
        os.kill(gateway_pid, 0)
