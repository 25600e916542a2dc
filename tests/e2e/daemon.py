"""Helpers for end-to-end tests: the real daemon as a subprocess, and outside observers.

The daemon runs `python -m grasplook serve --mock` on ephemeral ports (every port set to 0
through environment overrides) and writes its bound endpoints to a ready file.
The mock robot is watched with a standard RTDE client over loopback, as any outside tool
would watch a real controller.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from grasplook.haptic.force_reply import ReplyError
from grasplook.haptic.force_reply import decode as decode_reply
from grasplook.haptic.packet import BUTTON_ENGAGE, HapticPacket, encode
from grasplook.io.ur.rtde_client import RtdeClient
from grasplook.mocks.haptic.operator import OperatorHand

EPHEMERAL = {
    "GRASPLOOK_TWIN__PORT": "0", "GRASPLOOK_HAPTIC__UDP_PORT": "0", "GRASPLOOK_HAPTIC__TCP_PORT": "0",
    "GRASPLOOK_ROBOT__RTDE_PORT": "0", "GRASPLOOK_ROBOT__SCRIPT_PORT": "0", "GRASPLOOK_ROBOT__DASHBOARD_PORT": "0",
    "GRASPLOOK_GRIPPER__PORT": "0", "GRASPLOOK_LOGGING__LEVEL": os.environ.get("GRASPLOOK_LOGGING__LEVEL", "info"),
    # The mock camera and the detector would take a core for the whole test; tests that need
    # perception turn it on (GRASPLOOK_MOCK__CAMERA=true).
    "GRASPLOOK_MOCK__CAMERA": "false",
    # Likewise the video streams (their mock renderers); tests that need them configure them.
    "GRASPLOOK_VIDEO": "[]",
}


@dataclass
class Daemon:
    process: subprocess.Popen
    endpoints: dict
    log_path: Path

    @property
    def twin_url(self) -> str:
        return self.endpoints["twin_url"]

    @property
    def udp(self) -> tuple[str, int]:
        host, port = self.endpoints["haptic_udp"].rsplit(":", 1)
        return host, int(port)

    @property
    def rtde_port(self) -> int:
        return self.endpoints["mock_ports"]["rtde"]

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def health(self) -> dict:
        with urllib.request.urlopen(self.endpoints["health_url"], timeout=10) as response:
            return json.loads(response.read())

    def metrics(self) -> str:
        url = self.endpoints["health_url"].removesuffix("health") + "metrics"
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.read().decode()

    def host_stall_s(self) -> float:
        """Time the daemon has spent in host stalls so far (/health), s."""
        return self.health()["host_stalls"]["total_ms"] / 1000.0

    def disengages(self) -> list[str]:
        """Every disengage's reason, from the daemon's log ("disengaged: REASON")."""
        return disengages_in(self.log())

    def operator(self, carry_on_after: tuple[str, ...] = ("host_stall",), **kw) -> HapticSender:
        """A haptic sender that carries on (release, press) after a disengage named in
        *carry_on_after* (a host stall), and only then (``stopped_by``)."""
        return HapticSender(self.udp, carry_on=lambda: stopped_by(self.log(), carry_on_after), **kw)

    def terminate(self, timeout_s: float = 10.0) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        return self.process.wait(timeout_s)


def engage_events_in(log: str) -> list[str]:
    """Each engage ("engaged") and disengage (its reason) in the log, in order."""
    return [line.split("disengaged: ", 1)[1].split()[0] if "disengaged: " in line else "engaged"
            for line in log.splitlines() if "disengaged: " in line or "engaged (source " in line]


def disengages_in(log: str) -> list[str]:
    """Each disengage's reason in the log, in order."""
    return [event for event in engage_events_in(log) if event != "engaged"]


def stopped_by(log: str, reasons: tuple[str, ...]) -> bool:
    """Whether the newest engage or disengage in the log is a disengage named in *reasons*: the
    tests' operators carry on after one. A stale disengage whose verdict is pending (named
    within 0.3 s) is not in the log yet, and the disengage before it is not its name."""
    events = engage_events_in(log)
    return bool(events) and events[-1] in reasons


def spawn_daemon(tmp_path: Path, extra_env: dict | None = None, args: tuple = (),
                 mock: bool = True) -> tuple[subprocess.Popen, Path, Path]:
    """Start ``grasplook serve`` without waiting: (process, ready file, log file)."""
    ready = tmp_path / "ready.json"
    log_path = tmp_path / "serve.log"
    env = {**os.environ, **EPHEMERAL, "GRASPLOOK_RECORDING__DIRECTORY": str(tmp_path / "sessions"),
           **(extra_env or {})}
    with open(log_path, "wb") as log_file:
        process = subprocess.Popen([sys.executable, "-m", "grasplook", "serve", *(["--mock"] if mock else []),
                                    "--ready-file", str(ready), *args],
                                   env=env, stdout=log_file, stderr=subprocess.STDOUT)
    return process, ready, log_path


def wait_for_log(process: subprocess.Popen, log_path: Path, text: str, timeout_s: float = 30.0) -> None:
    """Until ``text`` appears in the daemon's log (bounded; fails with the log)."""
    deadline = time.monotonic() + timeout_s
    while text not in log_path.read_text(errors="replace"):
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            raise AssertionError(f"no {text!r} in the daemon's log:\n{log_path.read_text(errors='replace')}")
        time.sleep(0.02)


def start_daemon(tmp_path: Path, extra_env: dict | None = None, args: tuple = (), timeout_s: float = 60.0,
                 mock: bool = True) -> Daemon:
    process, ready, log_path = spawn_daemon(tmp_path, extra_env, args, mock)
    deadline = time.monotonic() + timeout_s
    while not ready.exists():
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            raise AssertionError(f"daemon did not become ready:\n{log_path.read_text(errors='replace')}")
        time.sleep(0.05)
    return Daemon(process, json.loads(ready.read_text()), log_path)


@dataclass
class JointWatcher:
    """A standard RTDE client on the mock robot, recording (timestamp, actual_q)."""

    port: int
    samples: list = field(default_factory=list)
    client: RtdeClient | None = None

    async def start(self) -> None:
        self.client = RtdeClient("127.0.0.1", self.port, on_data=lambda recipe, values: self.samples.append(values))
        await self.client.connect()
        await self.client.negotiate_protocol()
        await self.client.get_controller_version()
        await self.client.setup_outputs(["timestamp", "actual_q", "actual_qd"], 125.0)
        await self.client.start()

    @property
    def q(self) -> tuple:
        return tuple(self.samples[-1][1])

    async def wait_samples(self, n: int = 1, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while len(self.samples) < n:
            if time.monotonic() > deadline:
                raise AssertionError("no RTDE data from the mock robot")
            await asyncio.sleep(0.01)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()


class HapticSender:
    """Sends haptic packets over UDP like a haptic device would, and reads the force replies.

    The dead-man is worked by an `OperatorHand` (grasplook/mocks/haptic/operator.py, where the
    rules are stated): with ``carry_on`` (a callable: may the operator go on after this
    disengage?) a press the server stops honouring in the middle of :meth:`play` is let go and
    pressed again; in clutch mode (``clutch``) the travel lost meanwhile is made up, ramped in,
    so the arm still ends where the script sends it. Without ``carry_on`` the hand never lets
    go. ``hand.may_carry_on = False`` before a stop of the test's own."""

    def __init__(self, address: tuple[str, int], carry_on: Callable[[], bool] | None = None,
                 clutch: bool | Callable[[], bool] = True) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(address)
        self.sock.setblocking(False)
        self.seq = 0
        self.hand = OperatorHand(carry_on=carry_on or (lambda: False), clutch=clutch)
        self.hand.may_carry_on = carry_on is not None

    @property
    def engaged(self) -> bool:
        """The newest reply's engaged flag."""
        return self.hand.engaged

    @property
    def re_engages(self) -> int:
        return self.hand.re_engages

    def send(self, position_m=(0.0, 0.0, 0.0), buttons: int = BUTTON_ENGAGE, gripper: float = 0.0) -> None:
        self.seq += 1
        now = time.monotonic()
        raw = (float(position_m[0]), float(position_m[1]), float(position_m[2]))
        self.hand.remember(self.seq, now, raw)
        try:
            self.sock.send(encode(HapticPacket(self.seq, now, self.hand.position(raw, now), gripper, buttons)))
        except OSError:  # the server not yet listening (ECONNREFUSED on loopback)
            pass

    def read_replies(self) -> None:
        while True:
            try:
                reply = decode_reply(self.sock.recv(256))
            except (BlockingIOError, InterruptedError):
                return
            except (OSError, ReplyError):
                continue
            self.hand.reply(reply.seq, reply.engaged)

    async def play(self, path, duration_s: float, rate_hz: float = 500.0, buttons: int = BUTTON_ENGAGE,
                   gripper: float = 0.0) -> None:
        """Send path(u) for u in [0, 1] over duration_s at rate_hz (bounded count)."""
        n = max(1, int(duration_s * rate_hz))
        start = time.monotonic()
        for k in range(n + 1):
            self.read_replies()
            self.send(path(k / n), self.hand.buttons(buttons, time.monotonic()), gripper)
            delay = start + (k + 1) / rate_hz - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)

    async def release(self, position_m=(0.0, 0.0, 0.0), duration_s: float = 0.05) -> None:
        """The engage button released for ``duration_s``, as a hand would: the daemon needs to see
        a release before a press engages, and looks at the newest packet once per controller cycle."""
        await self.play(lambda u: position_m, duration_s, buttons=0)

    def close(self) -> None:
        self.sock.close()
