"""The cell for the remote tests: `serve --mock` and `grasplook remote gateway` as subprocesses,
with a control token and a self-signed certificate, optionally inside a network namespace.

    with Cell(tmp_path) as cell:                       # both on loopback
        cell.whip_url, cell.token, cell.cafile
    with Cell(tmp_path, netns="glc", gateway_host="10.77.0.1") as cell: ...
"""

from __future__ import annotations

import asyncio
import json
import os
import ssl
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

from grasplook.runner import stop_child
from grasplook.twin.tls import make_cert
from tests.e2e.daemon import EPHEMERAL, Daemon
from tests.net import netns

TOKEN = "remote-test-token-0123456789"


def _wait_file(path: Path, process: subprocess.Popen, log: Path, timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            raise AssertionError(f"{path.name} never written:\n{log.read_text(errors='replace')[-4000:]}")
        time.sleep(0.05)
    return json.loads(path.read_text())


class Cell:
    def __init__(self, tmp_path: Path, *, netns: str | None = None, gateway_host: str = "127.0.0.1",
                 extra_env: dict | None = None, ice_servers: list | None = None) -> None:
        self.tmp = tmp_path
        self.netns = netns
        self.token = TOKEN
        cert, key = make_cert([gateway_host, "127.0.0.1", "localhost"], tmp_path / "tls")
        self.cafile = str(cert)
        self.env = {**os.environ, **EPHEMERAL, "GRASPLOOK_RECORDING__DIRECTORY": str(tmp_path / "sessions"),
                    "GRASPLOOK_SECURITY__CONTROL_TOKEN": TOKEN, "GRASPLOOK_TWIN__TLS_CERT": str(cert),
                    "GRASPLOOK_TWIN__TLS_KEY": str(key), "GRASPLOOK_REMOTE__HOST": gateway_host,
                    "GRASPLOOK_REMOTE__PORT": "0", **(extra_env or {})}
        if ice_servers:
            self.env["GRASPLOOK_REMOTE__ICE_SERVERS"] = json.dumps(ice_servers)
        self.daemon: Daemon | None = None
        self.gateway: subprocess.Popen | None = None
        self.gateway_log = tmp_path / "gateway.log"

    def _command(self, *args: str) -> list[str]:
        prefix = ["ip", "netns", "exec", self.netns] if self.netns else []
        return [*prefix, sys.executable, "-m", "grasplook", *args]

    def start(self) -> Cell:
        ready, log = self.tmp / "ready.json", self.tmp / "serve.log"
        with open(log, "wb") as out:
            process = subprocess.Popen(self._command("serve", "--mock", "--ready-file", str(ready)), env=self.env,
                                       stdout=out, stderr=subprocess.STDOUT)
        self.daemon = Daemon(process, _wait_file(ready, process, log, 60.0), log)
        gateway_ready = self.tmp / "gateway.json"
        with open(self.gateway_log, "wb") as out:
            self.gateway = subprocess.Popen(self._command("remote", "gateway", "--daemon-ready-file", str(ready),
                                                          "--ready-file", str(gateway_ready)),
                                            env=self.env, stdout=out, stderr=subprocess.STDOUT)
        self.whip_url = _wait_file(gateway_ready, self.gateway, self.gateway_log, 30.0)["whip_url"]
        return self

    def health(self) -> dict:
        """The daemon's /health, over its TLS (the certificate pinned by file)."""
        context = ssl.create_default_context(cafile=self.cafile)
        context.check_hostname = False
        with urllib.request.urlopen(self.daemon.endpoints["health_url"], timeout=10, context=context) as response:
            return json.loads(response.read())

    def host_stall_ms(self) -> float:
        """Time the daemon has spent in host stalls so far (/health), ms."""
        return self.health()["host_stalls"]["total_ms"]

    def gateway_text(self) -> str:
        return self.gateway_log.read_text(errors="replace")

    def stop(self) -> None:
        for process in (self.gateway, self.daemon.process if self.daemon else None):
            stop_child(process)

    def __enter__(self) -> Cell:
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()


def in_namespace(namespace, coroutine_function):
    """Run an asyncio session in a thread of its own inside *namespace*; its result or its exception."""
    outcome = {}

    def run():
        try:
            with netns.inside(namespace):
                outcome["result"] = asyncio.run(coroutine_function())
        except BaseException as exc:  # re-raised in the test
            outcome["error"] = exc

    thread = threading.Thread(target=run, name=f"operator-{namespace}")
    thread.start()
    thread.join(150)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["result"]
