"""Engaged `serve --mock` teleop beside CPU hogs: gaps in the recorded robot stream, halts and
disengages, each set against the host stalls the daemon counted.

    .venv/bin/python bench/bench_mock_stream.py [--seconds 60] [--hogs 2] [--model ur3] [--video-clients 1]

Runs `grasplook serve --mock` (perception on with the shipped detector, the mock cameras
streaming to `--video-clients` websocket clients that want every camera), a 500 Hz engaged
haptic circle from another process under SCHED_FIFO `--haptic-priority` that releases and
presses again after a disengage, and `--hogs` CPU-bound programs at normal priority.
Afterwards it reads the session recording: gaps between consecutive robot states (arrival
time and the controller's own timestamp), the number over 20 ms, servo-program halts
(program_ready falling), disengages by reason, and the host stalls (`host_stall` events);
each gap and halt is counted inside a stall (a stall's window plus 20 ms after) or outside.
The daemon's own figures are the ones outside. Each process's CPU use comes from /health.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.bench_cycle import HOG, cpu_times, load_average, steal_percent, wait_for  # noqa: E402
from grasplook.trials.reader import read_recording  # noqa: E402


class StealSampler(threading.Thread):
    """The host's steal time (/proc/stat, all CPUs, clock ticks) every 5 ms from a SCHED_FIFO
    thread of this process: which stretches of the run the host took a virtual CPU from us,
    whole or in part (a stall of one vCPU leaves the daemon's other threads running, so the
    daemon's own monitor, which looks for the whole process stopped, does not count it)."""

    def __init__(self) -> None:
        super().__init__(daemon=True, name="steal-sampler")
        self.samples: list[tuple[float, int]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        except OSError:
            pass
        while not self.stop.wait(0.005):
            steal = cpu_times()[7]
            if not self.samples or steal != self.samples[-1][1]:
                self.samples.append((time.monotonic(), steal))

    def steal_ms(self, t0: float, t1: float) -> float:
        """Steal that accrued from just before t0 to just after t1 (10 ms ticks: ±10 ms), ms per CPU."""
        before = [v for t, v in self.samples if t <= t0 - 0.010]
        after = [v for t, v in self.samples if t <= t1 + 0.015]
        if not before or not after:
            return 0.0
        return (after[-1] - before[-1]) * 1000.0 / os.sysconf("SC_CLK_TCK") / (os.cpu_count() or 1)


def health(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=5) as response:
        return json.loads(response.read())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--hogs", type=int, default=2)
    parser.add_argument("--haptic-priority", type=int, default=30,
                        help="SCHED_FIFO priority of the mock operator's sender (0 = normal; see bench_cycle.py)")
    parser.add_argument("--model", default="ur3", help="UR model (ur3: CB3 125 Hz, the shipped default)")
    parser.add_argument("--video-clients", type=int, default=1, help="websocket clients that want every camera")
    parser.add_argument("--no-camera", action="store_true", help="mock camera (and perception) off")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="grasplook-bench-stream-"))
    ready = tmp / "ready.json"
    env = {**os.environ, "GRASPLOOK_TWIN__PORT": "0", "GRASPLOOK_HAPTIC__UDP_PORT": "0",
           "GRASPLOOK_HAPTIC__TCP_PORT": "0", "GRASPLOOK_ROBOT__RTDE_PORT": "0", "GRASPLOOK_ROBOT__SCRIPT_PORT": "0",
           "GRASPLOOK_ROBOT__DASHBOARD_PORT": "0", "GRASPLOOK_GRIPPER__PORT": "0",
           "GRASPLOOK_ROBOT__MODEL": args.model, "GRASPLOOK_RECORDING__DIRECTORY": str(tmp / "sessions"),
           **({"GRASPLOOK_MOCK__CAMERA": "false"} if args.no_camera else {})}
    log = open(tmp / "serve.log", "wb")
    daemon = subprocess.Popen([sys.executable, "-m", "grasplook", "serve", "--mock", "--ready-file", str(ready)],
                              env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    hogs: list[subprocess.Popen] = []
    haptic = viewers = None
    try:
        wait_for(lambda: ready.exists() or daemon.poll() is not None, 120, "the daemon")
        endpoints = json.loads(ready.read_text())
        url = endpoints["health_url"]
        udp_port = endpoints["haptic_udp"].rsplit(":", 1)[1]
        haptic = subprocess.Popen([sys.executable, "-m", "grasplook", "mock", "haptic", "--port", udp_port,
                                   "--motion", "circle", "--rate", "500", "--loops", "0", "--re-engage",
                                   "--realtime-priority", str(args.haptic_priority)], cwd=ROOT)
        wait_for(lambda: health(url)["teleop"]["engaged"], 30, "engaged teleop")
        if args.video_clients:
            viewers = subprocess.Popen([sys.executable, str(ROOT / "bench" / "_video_clients.py"),
                                        endpoints["twin_url"], str(args.video_clients), str(args.seconds + 5)],
                                       stdout=subprocess.DEVNULL, cwd=ROOT)
        hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(args.hogs)]
        steal = StealSampler()
        steal.start()
        before = health(url)
        stat0, load0 = cpu_times(), load_average()
        started = time.monotonic()
        time.sleep(args.seconds)
        stat1, load1 = cpu_times(), load_average()
        steal.stop.set()
        after = health(url)
    finally:
        helpers = hogs + [p for p in (haptic, viewers) if p is not None]
        for process in helpers:
            process.terminate()
        daemon.send_signal(signal.SIGINT)
        daemon.wait(30)
        for process in helpers:
            process.wait(5)
    recording = read_recording(tmp / "sessions" / after["session_id"])
    robot = recording.channel("robot")
    arrivals = [t for t, _ in robot]
    stamps = [m["timestamp_s"] for _, m in robot]
    # Only the engaged, measured stretch: states between the health snapshots.
    lo, hi = started, started + args.seconds
    pairs = [(a, s) for a, s in zip(arrivals, stamps) if lo <= a <= hi]
    gaps_arrival = [b[0] - a[0] for a, b in zip(pairs, pairs[1:])]
    gaps_stamp = [b[1] - a[1] for a, b in zip(pairs, pairs[1:])]
    events = collections.Counter(m.get("event") for t, m in recording.channel("events") if lo <= t <= hi)
    reasons = collections.Counter(m.get("reason") for t, m in recording.channel("events")
                                  if lo <= t <= hi and m.get("event") == "disengage")
    frames = after["perception"]["frames"] - before["perception"]["frames"]
    stalls = [(m["start_s"], m["start_s"] + m["duration_s"]) for _, m in recording.channel("events")
              if m.get("event") == "host_stall" and lo - 1.0 <= m["start_s"] <= hi]

    def in_stall(t0: float, t1: float) -> bool:
        return any(t1 > a and t0 <= b + 0.020 for a, b in stalls)

    arrival_pairs = list(zip(pairs, pairs[1:]))
    outside = [b[0] - a[0] for a, b in arrival_pairs if not in_stall(a[0], b[0])]
    ready = [(t, m["program_ready"]) for t, m in robot if lo <= t <= hi]
    halts = [t for (_, was), (t, now) in zip(ready, ready[1:]) if was and not now]
    halts_outside = [t for t in halts if not in_stall(t - 0.5, t)]
    print(json.dumps({
        "seconds": args.seconds, "hogs": args.hogs, "haptic_priority": args.haptic_priority, "model": args.model, "states": len(pairs),
        "max_gap_arrival_ms": round(max(gaps_arrival) * 1e3, 2) if gaps_arrival else None,
        "gaps_over_20ms": sum(1 for g in gaps_arrival if g > 0.020),
        "max_gap_controller_ms": round(max(gaps_stamp) * 1e3, 2) if gaps_stamp else None,
        "host_stalls": len(stalls), "host_stall_ms": round(sum(b - a for a, b in stalls) * 1e3, 1),
        "max_gap_outside_stalls_ms": round(max(outside) * 1e3, 2) if outside else None,
        "gaps_over_20ms_outside_stalls": sum(1 for g in outside if g > 0.020),
        # each: (s into the run, gap ms, host steal over it ms per CPU)
        "gaps_over_20ms_outside_stalls_at": [(round(a[0] - lo, 2), round((b[0] - a[0]) * 1e3, 1),
                                              round(steal.steal_ms(a[0], b[0]), 1))
                                             for a, b in arrival_pairs
                                             if b[0] - a[0] > 0.020 and not in_stall(a[0], b[0])],
        "halts": len(halts), "halts_outside_stalls": len(halts_outside),
        "processes": after.get("processes"),
        "events": dict(events), "disengage_reasons": dict(reasons), "perception_frames": frames,
        "scheduling": (after.get("realtime") or {}).get("scheduling"),
        "gc": (after.get("realtime") or {}).get("gc"),
        "steal_percent": round(steal_percent(stat0, stat1), 2), "load_average": f"{load0} -> {load1}",
        "recording_problems": recording.problems}))


if __name__ == "__main__":
    main()
