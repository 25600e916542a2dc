"""The whole mock daemon in a background thread, and probes that fuzz it over real sockets.

`LiveDaemon` runs `Application(mock=True)` on its own event loop in a thread, on ephemeral
loopback ports, so a synchronous hypothesis test (or scripts/fuzz.py) can drive it with
blocking sockets and still read the parts' own counters and the mock robot's own record
(read on the daemon's loop, never across threads).

Properties a live example asserts (`LiveDaemon.send_haptic`, `TwinProbe.send`):

- every datagram is accounted for: the tracker's accepted + dropped grows by exactly one,
  and a drop carries a documented reason;
- every twin frame gets its reply, every error reply is counted under its code in
  `TwinServer.counters`, and the server still answers `ping` afterwards (a frame over
  `twin.max_message_bytes` closes that connection with 1009; the probe reconnects);
- at the end (`assert_robot_still`): the mock robot's q never changed and no servo target
  was ever sent, because no input was a valid engaged packet stream.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import socket
import threading
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from grasplook.config import Settings, load_settings
from grasplook.daemon.app import Application
from grasplook.haptic.packet import BUTTON_ENGAGE, PacketError, decode

EPHEMERAL = {
    "GRASPLOOK_TWIN__PORT": "0", "GRASPLOOK_HAPTIC__UDP_PORT": "0", "GRASPLOOK_HAPTIC__TCP_PORT": "0",
    "GRASPLOOK_ROBOT__RTDE_PORT": "0", "GRASPLOOK_ROBOT__SCRIPT_PORT": "0", "GRASPLOOK_ROBOT__DASHBOARD_PORT": "0",
    "GRASPLOOK_GRIPPER__PORT": "0", "GRASPLOOK_LOGGING__LEVEL": "warning",
    # The probe sends two frames per example, faster than an operator would: lift the command rate
    # limit to its maximum so most frames reach the parser (rate_limited replies are still checked).
    "GRASPLOOK_TWIN__COMMAND_RATE_HZ": "1000", "GRASPLOOK_MOCK__CAMERA": "false",
    "GRASPLOOK_MOCK__DEVICES_PROCESS": "false",  # the probe reads the mock robot's history
}
if "recording" in Settings.model_fields:
    EPHEMERAL["GRASPLOOK_RECORDING__ENABLED"] = "false"

HAPTIC_REASONS = frozenset({"bad_length", "bad_magic", "non_finite", "gripper_range", "position_range",
                            "duplicate", "reordered", "stale", "source_change", "not_allowed_source",
                            "tcp_bad_length"})


def disarm(data: bytes) -> bytes:
    """The same bytes, unless they decode as a valid engaged packet: then with engage cleared.

    A valid engaged stream is *supposed* to move the arm; the live property is that nothing
    else does.
    """
    try:
        packet = decode(data)
    except PacketError:
        return data
    if not packet.engaged:
        return data
    buttons = int.from_bytes(data[48:52], "little") & ~BUTTON_ENGAGE
    return data[:48] + buttons.to_bytes(4, "little")


class LiveDaemon:
    def __init__(self, environ: dict | None = None) -> None:
        self.environ = {**EPHEMERAL, **(environ or {})}
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name="live-daemon", daemon=True)
        self.app: Application | None = None
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.datagrams = 0
        self.frames = 0

    # --- lifecycle -------------------------------------------------------------------------
    def start(self, timeout_s: float = 20.0) -> "LiveDaemon":
        self.thread.start()
        self.call_async(self._start(), timeout_s)
        host, port = self.endpoints.haptic_udp.rsplit(":", 1)
        self.udp.connect((host, int(port)))
        self.q0 = self.q()
        return self

    async def _start(self) -> None:
        self.app = Application(load_settings(None, environ=self.environ), mock=True)
        self.endpoints = await self.app.start()
        deadline = time.monotonic() + 15.0
        while not (self.app.robot.state is not None and self.app.robot.state.program_ready):
            if time.monotonic() > deadline:
                raise AssertionError("mock robot never became ready")
            await asyncio.sleep(0.02)

    def stop(self) -> None:
        self.udp.close()
        try:
            self.call_async(self.app.shutdown(), 10.0)
        finally:
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(5.0)

    def __enter__(self) -> "LiveDaemon":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- reading the daemon (on its loop) ----------------------------------------------------
    def call_async(self, coroutine, timeout_s: float = 5.0):
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(timeout_s)

    def call(self, fn, timeout_s: float = 5.0):
        async def run():
            return fn()
        return self.call_async(run(), timeout_s)

    def q(self) -> tuple:
        return self.call(lambda: self.app.mocks[0].history()[-1].q_rad)

    def haptic_counts(self) -> tuple[int, dict]:
        return self.call(lambda: (self.app.tracker.accepted, dict(self.app.tracker.dropped)))

    def twin_counters(self) -> dict:
        return self.call(lambda: dict(self.app.twin.counters))

    def twin_dropped(self) -> int:
        return self.call(lambda: sum(c.stats.dropped for c in self.app.twin.clients))

    def robot_record(self) -> dict:
        def read():
            history = self.app.mocks[0].history()
            qs = [s.q_rad for s in history]
            moved = max((abs(a - b) for q in qs for a, b in zip(q, self.q0)), default=0.0)
            return {"moved_rad": moved, "servo_commands": self.app.control.counters["commands"],
                    "engaged": self.app.control.engaged, "samples": len(history)}
        return self.call(read)

    # --- haptic ---------------------------------------------------------------------------
    def send_haptic(self, data: bytes, timeout_s: float = 2.0) -> str:
        """Send one datagram; return how it was accounted ("accepted" or the drop reason)."""
        before_accepted, before_dropped = self.haptic_counts()
        self.udp.send(data)
        self.datagrams += 1
        deadline = time.monotonic() + timeout_s
        while True:
            accepted, dropped = self.haptic_counts()
            grew = accepted - before_accepted + sum(dropped.values()) - sum(before_dropped.values())
            if grew:
                break
            if time.monotonic() > deadline:
                raise AssertionError(f"datagram of {len(data)} bytes was neither accepted nor counted as dropped")
            time.sleep(0.0005)
        assert grew == 1, f"one datagram changed the haptic counters by {grew}"
        if accepted > before_accepted:
            return "accepted"
        (reason,) = [r for r in dropped if dropped[r] != before_dropped.get(r, 0)]
        assert reason in HAPTIC_REASONS, reason
        return reason

    def assert_robot_still(self) -> dict:
        record = self.robot_record()
        assert record["moved_rad"] < 1e-9, f"the robot moved: {record}"
        assert record["servo_commands"] == 0, f"servo targets were sent: {record}"
        return record


class TwinProbe:
    """One twin websocket client that sends a frame and then pings until it gets its pong."""

    def __init__(self, daemon: LiveDaemon) -> None:
        self.daemon = daemon
        self.url = daemon.endpoints.twin_url
        self.ids = itertools.count(1)
        self.closes: dict[int, int] = {}  # close code → times the server closed the probe
        self.missing_replies = 0          # rejections counted whose error reply was dropped
        self.pings_resent = 0
        self.ws = None
        self._stack = contextlib.ExitStack()
        self._connect()

    def _connect(self) -> None:
        self.ws = self._stack.enter_context(connect(self.url, max_size=None, open_timeout=5, close_timeout=1))
        hello = json.loads(self.ws.recv(timeout=5))
        assert hello["type"] == "hello"

    def close(self) -> None:
        self._stack.close()

    def send(self, frame: str | bytes) -> list[dict]:
        """Send `frame`; return the non-state replies up to and including the pong."""
        before, dropped_before = self.daemon.twin_counters(), self.daemon.twin_dropped()
        closed_before = self.closes.get(1009, 0)
        self.daemon.frames += 1
        replies: list[dict] = []
        try:
            self.ws.send(frame)
            replies = self._ping()
        except ConnectionClosed as exc:
            code = exc.rcvd.code if exc.rcvd is not None else -1
            self.closes[code] = self.closes.get(code, 0) + 1
            assert code == 1009 and len(frame) > self.daemon.app.settings.twin.max_message_bytes, (
                f"the server closed the probe (code {code}) after a frame of {len(frame)} bytes")
            self._connect()
            dropped_before = -10**9  # the old connection's drop count left with it: no bound below
            replies = self._ping()  # the server is still up for everyone else
        errors = [r["code"] for r in replies if r["type"] == "error"]
        if self.closes.get(1009, 0) > closed_before:  # the server closed us for an oversized frame
            errors.append("too_large")
            self._wait_counted(before, len(errors))
        after, dropped = self.daemon.twin_counters(), self.daemon.twin_dropped() - dropped_before
        grew = {k: after[k] - before.get(k, 0) for k in after if after[k] != before.get(k, 0)}
        missing = sum(grew.values()) - len(errors)
        # Replies have their own outbox (twin/server.py): one is lost only when more than 64 are
        # pending, which then counts as a drop for this client. Anything else is a finding.
        assert 0 <= missing <= dropped, (f"error replies {errors} but counters grew by {grew} (dropped {dropped}) "
                                         f"after a frame of {len(frame)} bytes: {frame[:60]!r}")
        self.missing_replies += missing
        for code in set(errors):
            assert grew.get(code, 0) >= errors.count(code), (code, grew, errors)
        return replies

    def _wait_counted(self, before: dict, n: int, timeout_s: float = 2.0) -> None:
        """The old connection's handler counts its close as it ends: let it finish."""
        deadline = time.monotonic() + timeout_s
        while sum(self.daemon.twin_counters().values()) - sum(before.values()) < n and time.monotonic() < deadline:
            time.sleep(0.002)

    def _ping(self, timeout_s: float = 5.0) -> list[dict]:
        """Ping until a pong comes back (a pong, like any reply, can be dropped from a full queue)."""
        round_id = f"probe-{next(self.ids)}-"
        replies: list[dict] = []
        deadline = time.monotonic() + timeout_s
        for attempt in itertools.count():
            if time.monotonic() > deadline:
                raise AssertionError(f"the server stopped answering ping; last replies {replies[-5:]}")
            self.ws.send(json.dumps({"type": "ping", "id": f"{round_id}{attempt}", "client_t": 1.0}))
            resend = time.monotonic() + 0.25
            while time.monotonic() < resend:
                try:
                    message = json.loads(self.ws.recv(timeout=0.05))
                except TimeoutError:
                    continue
                if message["type"] == "state":
                    continue
                replies.append(message)
                if message["type"] == "pong" and str(message["id"]).startswith(round_id):
                    return replies
            self.pings_resent += 1
