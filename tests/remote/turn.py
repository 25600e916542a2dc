"""coturn (Debian's `coturn` package, `turnserver`) started by a test: long-term credentials,
UDP only, on an address and a free port of the test's choosing; stopped by the test."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
from pathlib import Path

from grasplook.runner import stop_child

USER, PASSWORD, REALM = "operator", "turn-test-secret", "grasplook.test"


def available() -> str | None:
    found = shutil.which("turnserver")
    return None if found else "needs coturn's turnserver (apt-get install coturn; make system-deps)"


def free_udp_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class Coturn:
    def __init__(self, tmp_path: Path, host: str = "127.0.0.1", netns: str | None = None) -> None:
        self.host = host
        self.port = free_udp_port(host) if netns is None else 3478
        self.log = tmp_path / "turnserver.log"
        self.netns = netns
        self.process: subprocess.Popen | None = None

    @property
    def ice_server(self) -> dict:
        return {"urls": [f"turn:{self.host}:{self.port}?transport=udp"], "username": USER, "credential": PASSWORD}

    def start(self) -> Coturn:
        prefix = ["ip", "netns", "exec", self.netns] if self.netns else []
        command = [*prefix, "turnserver", "-n", f"--listening-ip={self.host}", f"--relay-ip={self.host}",
                   f"--listening-port={self.port}", "--lt-cred-mech", f"--user={USER}:{PASSWORD}",
                   f"--realm={REALM}", "--no-tls", "--no-dtls", "--no-tcp", "--no-cli", "--allow-loopback-peers",
                   "--no-software-attribute", f"--pidfile={self.log.with_suffix('.pid')}", "--log-file=stdout",
                   f"--userdb={self.log.with_suffix('.db')}",
                   "--simple-log", "--min-port=49152", "--max-port=65535"]
        with open(self.log, "wb") as out:
            self.process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 10
        while not self._answers_stun():
            if self.process.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"turnserver did not start:\n{self.log.read_text(errors='replace')[-3000:]}")
        return self

    def _answers_stun(self) -> bool:
        """One STUN Binding request (RFC 5389: type 0x0001, length 0, the magic cookie, an id)."""
        if self.netns is not None:
            return True  # probed by the ICE that follows
        request = b"\x00\x01\x00\x00\x21\x12\xa4\x42" + os.urandom(12)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(0.2)
            sock.sendto(request, (self.host, self.port))
            try:
                return sock.recv(512)[8:20] == request[8:20]
            except OSError:
                return False

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self) -> None:
        stop_child(self.process, 5.0)

    def __enter__(self) -> Coturn:
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()
