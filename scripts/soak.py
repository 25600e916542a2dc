#!/usr/bin/env python
"""Soak: the full mock system for a bounded time under operator-like load, measured.

    python scripts/soak.py [--minutes 10] [--sample-s 10] [--json FILE]

Runs `grasplook serve --mock` as a subprocess (ephemeral loopback ports, recording into a
temporary folder) and, from this process:

- sends haptic packets over UDP at 500 Hz, engaged, the handle moving on a slow circle (the
  operator clutches, release and re-press, every 20 s, as a real one does);
- connects 8 twin websocket clients: 7 read every state, 1 completes the handshake and then
  never reads (a tiny receive buffer, so the server's queue for it overflows at once);
- watches the mock robot with its own RTDE client (controller timestamps, as an outside tool
  would) and polls `/health`, `/metrics` and the daemon's RSS every `--sample-s` seconds.

Reports memory over time, missed control cycles (gaps in the controller's RTDE timestamps,
the mock's skipped cycles, watchdog stops), twin frames dropped per client (seq gaps for
readers; the server's count for the one that never reads), haptic packets dropped and lost,
and a verdict. docs/reliability.md records the results.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import math
import os
import re
import socket
import sys
import tempfile
import threading
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from websockets.asyncio.client import connect  # noqa: E402

from grasplook.haptic.packet import BUTTON_ENGAGE, HapticPacket, encode  # noqa: E402
from grasplook.kinematics import get_model  # noqa: E402
from tests.e2e.daemon import JointWatcher, start_daemon  # noqa: E402

HAPTIC_HZ = 500.0
READERS = 7


# --- load generators ------------------------------------------------------------------------------

class HapticLoad(threading.Thread):
    """500 Hz engaged packets on an absolute schedule, in a thread of its own."""

    def __init__(self, address: tuple[str, int], radius_m: float = 0.015, period_s: float = 8.0) -> None:
        super().__init__(name="haptic-load", daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(address)
        self.radius_m, self.period_s = radius_m, period_s
        self.stopping = threading.Event()
        self.sent = 0
        self.late = 0          # sends more than 2 ms behind schedule (this process's own lateness)
        self.seq = 0

    def _send(self, position, buttons: int) -> None:
        self.seq += 1
        self.sock.send(encode(HapticPacket(self.seq & 0xFFFFFFFF, time.monotonic(), position, 0.0, buttons)))
        self.sent += 1

    def run(self) -> None:
        period = 1.0 / HAPTIC_HZ
        start = time.monotonic()
        k = 0
        while not self.stopping.is_set():
            t = k * period
            phase = 2 * math.pi * t / self.period_s
            position = (self.radius_m * (math.cos(phase) - 1.0), self.radius_m * math.sin(phase), 0.0)
            clutch = (t % 20.0) < 0.05          # release for 50 ms every 20 s, then press again
            self._send(position, 0 if clutch else BUTTON_ENGAGE)
            k += 1
            delay = start + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.002:
                self.late += 1
        self.sock.close()


@dataclass
class ReaderStats:
    name: str
    states: int = 0
    dropped: int = 0       # seq gaps: frames the server dropped for this client
    other: int = 0
    max_gap_s: float = 0.0
    last_seq: int | None = None
    last_t: float | None = None
    closed: str | None = None


async def reader(url: str, stats: ReaderStats, stop: asyncio.Event) -> None:
    try:
        async with connect(url, max_size=None) as ws:
            while not stop.is_set():
                try:
                    raw = await asyncio.wait_for(ws.recv(), 1.0)
                except asyncio.TimeoutError:
                    continue
                now = time.monotonic()
                message = json.loads(raw)
                if message.get("type") != "state":
                    stats.other += 1
                    continue
                stats.states += 1
                seq = message["seq"]
                if stats.last_seq is not None and seq > stats.last_seq + 1:
                    stats.dropped += seq - stats.last_seq - 1
                if stats.last_t is not None:
                    stats.max_gap_s = max(stats.max_gap_s, now - stats.last_t)
                stats.last_seq, stats.last_t = seq, now
    except Exception as exc:  # reported, not raised: the verdict counts it
        stats.closed = f"{type(exc).__name__}: {exc}"


def never_reading_client(host: str, port: int) -> socket.socket:
    """A websocket client that completes the opening handshake and then never reads again."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((host, port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET /twin HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    assert b" 101 " in head.split(b"\r\n", 1)[0], head
    return sock


# --- observers ----------------------------------------------------------------------------------

def http_get(url: str, timeout_s: float = 5.0) -> bytes:
    with urllib.request.urlopen(url, timeout=timeout_s) as response:
        return response.read()


def metric(text: str, name: str, labels: str = "") -> float | None:
    match = re.search(rf"^{re.escape(name)}{re.escape(labels)} (\S+)$", text, re.M)
    return float(match.group(1)) if match else None


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def mock_status(port: int) -> dict:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        sock.sendall(b"status\n")
        data = b""
        while not data.endswith(b"\n"):
            data += sock.recv(65536)
    return json.loads(data)


def missed_cycles(samples: list, period_s: float) -> tuple[int, float]:
    """Cycles missing between consecutive controller timestamps, and the largest gap."""
    missed, largest = 0, 0.0
    for (t0, *_), (t1, *_) in zip(samples, samples[1:]):
        gap = t1 - t0
        largest = max(largest, gap)
        missed += max(0, round(gap / period_s) - 1)
    return missed, largest


# --- the run ------------------------------------------------------------------------------------

@dataclass
class Soak:
    minutes: float
    sample_s: float
    rows: list = field(default_factory=list)


async def soak(args) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="grasplook-soak-"))
    env = {"GRASPLOOK_RECORDING__DIRECTORY": str(tmp / "sessions"), "GRASPLOOK_MOCK__CAMERA": "true"}
    for item in args.env:  # e.g. GRASPLOOK_PERCEPTION__WEIGHTS=runs/cpu/model.pt turns perception on
        key, _, value = item.partition("=")
        env[key] = value
    daemon = start_daemon(tmp, extra_env=env)
    pid = daemon.process.pid
    twin_host, twin_port = daemon.twin_url.removeprefix("ws://").split("/")[0].rsplit(":", 1)
    base = f"http://{twin_host}:{twin_port}"
    control_port = daemon.endpoints["mock_ports"]["robot_control"]
    print(f"soak: daemon pid {pid}, twin {daemon.twin_url}, {args.minutes:g} min, sample every {args.sample_s:g} s",
          flush=True)
    health = json.loads(http_get(base + "/health"))
    perception = health.get("perception", {})
    print(f"soak: perception {perception}", flush=True)

    watcher = JointWatcher(daemon.rtde_port)
    await watcher.start()
    await watcher.wait_samples(10)
    status = mock_status(control_port)
    period_s = 1.0 / get_model(status["model"]).rtde_rate_hz
    skipped0 = status["skipped_cycles"]

    stop = asyncio.Event()
    stats = [ReaderStats(f"reader-{i + 1}") for i in range(READERS)]
    tasks = [asyncio.create_task(reader(daemon.twin_url, s, stop)) for s in stats]
    slow = never_reading_client(twin_host, int(twin_port))
    haptic = HapticLoad(daemon.udp)
    haptic.start()

    t0 = time.monotonic()
    end = t0 + args.minutes * 60.0
    rows = []
    next_sample = t0
    rss0 = rss_mib(pid)
    while True:
        now = time.monotonic()
        if now >= next_sample:
            text = http_get(base + "/metrics").decode()
            h = json.loads(http_get(base + "/health"))
            missed, largest = missed_cycles(list(watcher.samples), period_s)
            row = {"t_s": round(now - t0, 1), "rss_mib": round(rss_mib(pid), 1),
                   "haptic_sent": haptic.sent, "haptic_accepted": h["haptic"]["accepted"],
                   "haptic_dropped": sum(h["haptic"]["dropped"].values()),
                   "servo_commands": metric(text, "grasplook_control_events_total", '{kind="commands"}'),
                   "engaged": h["teleop"]["engaged"], "rtde_samples": len(watcher.samples),
                   "missed_cycles": missed, "largest_gap_ms": round(largest * 1000, 1),
                   "reader_drops": sum(s.dropped for s in stats),
                   "server_dropped_frames": metric(text, "grasplook_twin_dropped_frames"),
                   "twin_missed_ticks": metric(text, "grasplook_twin_missed_ticks"),
                   "twin_clients": h["twin_clients"],
                   "perception_frames": (h.get("perception") or {}).get("frames")}
            rows.append(row)
            print("soak: " + "  ".join(f"{k}={v}" for k, v in row.items()), flush=True)
            next_sample += args.sample_s
        if now >= end or daemon.process.poll() is not None:
            break
        await asyncio.sleep(min(0.5, max(0.0, min(next_sample, end) - now)))

    haptic.stopping.set()
    haptic.join(5)
    await asyncio.sleep(0.5)
    h = json.loads(http_get(base + "/health"))
    text = http_get(base + "/metrics").decode()
    status = mock_status(control_port)
    clients_at_end = h["twin_clients"]
    stop.set()
    await asyncio.gather(*tasks)
    slow.close()
    watcher.close()
    exit_code = daemon.terminate(15.0)
    log = daemon.log()
    samples = list(watcher.samples)
    missed, largest = missed_cycles(samples, period_s)
    readers_dropped = sum(s.dropped for s in stats)
    accounted = h["haptic"]["accepted"] + sum(h["haptic"]["dropped"].values())
    steady = [r["rss_mib"] for r in rows if r["t_s"] >= min(60.0, rows[-1]["t_s"] / 2)]
    growth = (steady[-1] - steady[0]) if len(steady) > 1 else 0.0
    span_min = max(1e-9, (rows[-1]["t_s"] - next(r["t_s"] for r in rows if r["rss_mib"] == steady[0])) / 60.0) \
        if len(steady) > 1 else 1.0
    recorded = sum(p.stat().st_size for p in (tmp / "sessions").rglob("*") if p.is_file()) \
        if (tmp / "sessions").exists() else 0
    result = {
        "minutes": round((rows[-1]["t_s"]) / 60.0, 2), "perception": perception,
        "perception_at_end": h.get("perception"),
        "rss_mib": {"start": round(rss0, 1), "end": rows[-1]["rss_mib"], "max": max(r["rss_mib"] for r in rows),
                    "steady_growth_mib": round(growth, 1), "steady_growth_mib_per_min": round(growth / span_min, 2)},
        "control": {"rtde_period_ms": period_s * 1000, "rtde_samples": len(samples), "missed_cycles": missed,
                    "largest_gap_ms": round(largest * 1000, 1),
                    "mock_skipped_cycles": status["skipped_cycles"] - skipped0,
                    "watchdog_stops": log.count("mock robot log: grasplook: heartbeat lost"),  # the program's textmsg
                    "heartbeat_halts": log.count("servo program halted"),
                    # the driver logs "robot HOST: disconnected"; one is the shutdown's own
                    "robot_link_changes": max(0, len(re.findall(r"robot \S+: (disconnected|lost|failed)", log)) - 1),
                    "servo_commands": metric(text, "grasplook_control_events_total", '{kind="commands"}'),
                    "ik_rejections": {k: metric(text, "grasplook_control_events_total", f'{{kind="{k}"}}')
                                      for k in ("ik_unreachable", "ik_joint_limit", "ik_velocity")},
                    "engaged_at_end": h["teleop"]["engaged"], "hold_reason_at_end": h["teleop"].get("hold_reason")},
        "twin": {"readers": [{"name": s.name, "states": s.states, "dropped": s.dropped,
                              "max_gap_ms": round(s.max_gap_s * 1000, 1), "error": s.closed} for s in stats],
                 "never_reading_client_dropped_max": max((r["server_dropped_frames"] or 0.0) for r in rows),
                 "never_reading_client_closed_by_server_at_s": next(
                     (r["t_s"] for r in rows if r["t_s"] > 5 and r["twin_clients"] < READERS + 1), None),
                 "clients_at_end": clients_at_end,
                 "missed_ticks": metric(text, "grasplook_twin_missed_ticks"),
                 "state_seq": metric(text, "grasplook_twin_state_seq")},
        "haptic": {"sent": haptic.sent, "accepted": h["haptic"]["accepted"], "dropped": h["haptic"]["dropped"],
                   "lost_before_the_server": haptic.sent - accounted, "sender_late": haptic.late},
        "recording_bytes": recorded,
        "daemon": {"exit_code": exit_code, "log_errors": len(re.findall(r"\b(ERROR|CRITICAL)\b|Traceback", log))},
        "memory_over_time": [(r["t_s"], r["rss_mib"]) for r in rows],
        "rows": rows,
    }
    cycles = max(1, len(samples))
    problems = []
    if exit_code != 0:
        problems.append(f"daemon exit code {exit_code}")
    if result["rss_mib"]["steady_growth_mib_per_min"] > 1.0 and growth > 5.0:
        problems.append(f"memory grows {result['rss_mib']['steady_growth_mib_per_min']} MiB/min")
    if missed / cycles > 0.001:
        problems.append(f"{missed} missed control cycles ({100 * missed / cycles:.2f} %)")
    if result["control"]["watchdog_stops"] or result["control"]["robot_link_changes"]:
        problems.append("the robot link or its watchdog tripped")
    if readers_dropped > 0.01 * sum(s.states for s in stats):
        problems.append(f"reading clients lost {readers_dropped} frames")
    if any(s.closed for s in stats):
        problems.append("a reading client was disconnected")
    if sum(h["haptic"]["dropped"].values()) > 0.001 * haptic.sent:
        problems.append(f"haptic drops {h['haptic']['dropped']}")
    if perception.get("enabled") and not (h.get("perception") or {}).get("frames"):
        problems.append("perception is configured but processed no frames (the detector never ran)")
    if result["daemon"]["log_errors"]:
        problems.append(f"{result['daemon']['log_errors']} error lines in the daemon log")
    result["verdict"] = "PASS" if not problems else "FAIL: " + "; ".join(problems)
    if problems:
        (tmp / "serve.log").replace(tmp / "serve-kept.log")
        result["daemon"]["log"] = str(tmp / "serve-kept.log")
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="how long to run (default 10)")
    parser.add_argument("--sample-s", type=float, default=10.0, help="seconds between samples (default 10)")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="a GRASPLOOK_* override for the daemon (repeatable), e.g. perception weights")
    args = parser.parse_args(argv)
    result = asyncio.run(soak(args))
    print("\nsoak: memory over time (s, RSS MiB): " + ", ".join(f"{t:g}:{m}" for t, m in result["memory_over_time"]))
    summary = {k: v for k, v in result.items() if k not in ("rows", "memory_over_time")}
    print(json.dumps(summary, indent=2))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    print(f"\nsoak verdict: {result['verdict']}")
    return 0 if result["verdict"] == "PASS" else 1


if __name__ == "__main__":
    raise SystemExit(main())
