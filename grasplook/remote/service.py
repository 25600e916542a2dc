"""Running the gateway: the daemon's addresses from the settings, TLS contexts, the service loop."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import ssl
from pathlib import Path

from grasplook.config import Settings
from grasplook.remote.peer import DaemonAddress
from grasplook.runner import listen, run_service

log = logging.getLogger("grasplook.remote")


def _loopback(host: str) -> str:
    return "127.0.0.1" if host in ("0.0.0.0", "", "::") else host


def daemon_address(settings: Settings, ready: dict | None = None) -> DaemonAddress:
    """The daemon's twin URL and haptic UDP address, from its ready file (ephemeral ports) or the settings."""
    twin = settings.twin
    scheme = "wss" if twin.tls else "ws"
    if ready is not None:
        twin_url = ready["twin_url"]
        host, port = ready["haptic_udp"].rsplit(":", 1)
        haptic = (_loopback(host), int(port))
    else:
        twin_url = f"{scheme}://{_loopback(twin.host)}:{twin.port}/twin"
        haptic = (_loopback(settings.haptic.udp_host), settings.haptic.udp_port)
    twin_ssl = None
    if twin_url.startswith("wss:"):
        # our own daemon on this machine: trust exactly its certificate, whatever name it carries
        twin_ssl = ssl.create_default_context(cafile=twin.tls_cert)
        twin_ssl.check_hostname = False
    return DaemonAddress(twin_url, haptic, twin_ssl, settings.security.control_token)


def server_ssl(settings: Settings) -> ssl.SSLContext:
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    context.minimum_version = ssl.TLSVersion.TLSv1_2
    context.load_cert_chain(settings.twin.tls_cert, settings.twin.tls_key)
    return context


def run_gateway(settings: Settings, daemon: DaemonAddress, *, ready_file: Path | None = None) -> int:
    from grasplook.remote.gateway import Gateway  # aiortc: only in this process

    async def main(stop: asyncio.Event) -> int:
        gateway = Gateway(settings.remote, daemon, token=settings.security.control_token,
                          ssl_context=server_ssl(settings))
        await listen(gateway.start(), "remote.port", settings.remote.host, settings.remote.port)
        print(f"WebRTC gateway: offers at {gateway.whip_url} (Ctrl-C stops)", flush=True)
        if ready_file is not None:
            write_ready_file(ready_file, {"whip_url": gateway.whip_url, "port": gateway.port})
        try:
            await stop.wait()
        finally:
            await gateway.close()
        return 0

    return run_service(main, log_level=settings.logging.level)


def write_ready_file(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)
