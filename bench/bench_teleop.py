"""Haptic packet in → robot command out latency, and twin broadcast interval jitter.

    .venv/bin/python bench/bench_teleop.py [--seconds 10]

Runs the real daemon (`Application` with the mock robot and gripper, on uvloop) in this
process. A separate process (`grasplook mock haptic`) sends a circular motion at 500 Hz
over UDP. Latency is measured inside the daemon from the datagram's arrival
(`HapticSample.received_s`, taken in `datagram_received`) to the return of
`RobotDriver.servo_to` (the RTDE input package written to the socket): decode, sequence
check, mapping, IK with selection, RTDE encode and the write.

Then 1, 8 and 32 twin clients connect from another process; the broadcast interval is
measured at the server (tick to tick) and at client 0 (arrival to arrival).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from grasplook.config import load_settings  # noqa: E402
from grasplook.daemon.app import Application  # noqa: E402


def robot_lateness(offsets_s: list[float], period_s: float) -> str:
    """Handling lateness of each RTDE package against the controller clock.

    offset = local arrival − controller timestamp; the smallest offset is "on time", so
    lateness = offset − min(offset). A cycle is missed when it is handled more than one
    period late (the next package was already due).
    """
    if not offsets_s:
        return "no packages"
    base = min(offsets_s)
    late = [o - base for o in offsets_s]
    missed = sum(1 for v in late if v > period_s)
    return f"{percentiles(late)}; missed cycles (> {period_s * 1e3:.0f} ms late) {missed} of {len(late)}"


def percentiles(values_s: list[float]) -> str:
    v = sorted(values_s)
    if not v:
        return "no samples"
    def p(q):
        return v[min(len(v) - 1, int(q * len(v)))] * 1e3
    return (f"n={len(v)} p50={p(0.5):.3f} ms p99={p(0.99):.3f} ms p99.9={p(0.999):.3f} ms "
            f"max={v[-1] * 1e3:.3f} ms")


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


async def main(seconds: float, perception: str, record: bool, external_robot: bool) -> None:
    env = {"GRASPLOOK_TWIN__PORT": "0", "GRASPLOOK_HAPTIC__UDP_PORT": "0", "GRASPLOOK_HAPTIC__TCP_PORT": "0",
           "GRASPLOOK_ROBOT__RTDE_PORT": "0", "GRASPLOOK_ROBOT__SCRIPT_PORT": "0",
           "GRASPLOOK_ROBOT__DASHBOARD_PORT": "0", "GRASPLOOK_GRIPPER__PORT": "0",
           "GRASPLOOK_ROBOT__MODEL": os.environ.get("BENCH_MODEL", "ur3e"),
           "GRASPLOOK_RECORDING__ENABLED": "true" if record else "false",
           "GRASPLOOK_RECORDING__DIRECTORY": os.path.join(tempfile.mkdtemp(prefix="grasplook-bench-"), "sessions")}
    if perception == "off":
        env["GRASPLOOK_MOCK__CAMERA"] = "false"
    elif perception == "oracle":
        env["GRASPLOOK_PERCEPTION__DETECTOR"] = "oracle"
    else:  # a weights file: Mask R-CNN on the mock camera's frames
        env["GRASPLOOK_PERCEPTION__WEIGHTS"] = perception
    robot_process = None
    if external_robot:  # the mock robot in its own process, as a real controller is outside ours
        ports = {name: free_port() for name in ("rtde", "secondary", "dashboard")}
        robot_process = subprocess.Popen(
            [sys.executable, "-m", "grasplook", "mock", "robot", "--model", env["GRASPLOOK_ROBOT__MODEL"],
             "--rtde-port", str(ports["rtde"]), "--secondary-port", str(ports["secondary"]),
             "--dashboard-port", str(ports["dashboard"]),
             "--q", ",".join(str(v) for v in load_settings(None, environ={}).mock.robot_start_q_rad)], cwd=ROOT)
        env.update({"GRASPLOOK_ROBOT__RTDE_PORT": str(ports["rtde"]),
                    "GRASPLOOK_ROBOT__SCRIPT_PORT": str(ports["secondary"]),
                    "GRASPLOOK_ROBOT__DASHBOARD_PORT": str(ports["dashboard"]),
                    "GRASPLOOK_ROBOT__POWER_ON_AT_START": "true", "GRASPLOOK_GRIPPER__ENABLED": "false",
                    "GRASPLOOK_CAMERA__SOURCE": "none" if perception == "off" else "mock"})
        env.pop("GRASPLOOK_MOCK__CAMERA", None)
        await asyncio.sleep(2.0)
    env.update({k: v for k, v in os.environ.items() if k.startswith("GRASPLOOK_")})  # e.g. PERCEPTION__MAX_RATE_HZ
    settings = load_settings(None, environ=env)
    app = Application(settings, mock=not external_robot)
    endpoints = await app.start()
    while not (app.robot.state and app.robot.state.program_ready):
        await asyncio.sleep(0.05)

    latencies: list[float] = []
    offsets: list[float] = []
    handling: list[float] = []
    on_state = app.robot.on_state

    def counted_on_state(state):
        offsets.append(time.monotonic() - state.timestamp_s)
        on_state(state)
        handling.append(time.monotonic() - state.received_s)

    app.robot.on_state = counted_on_state
    gate = app.haptic._gate
    on_sample = gate.on_sample

    def timed_on_sample(sample):
        before = app.control.counters["commands"]
        on_sample(sample)
        if app.control.counters["commands"] != before:  # this packet produced a robot command
            latencies.append(time.monotonic() - sample.received_s)

    gate.on_sample = timed_on_sample
    udp_port = endpoints.haptic_udp.rsplit(":", 1)[1]
    sender = subprocess.Popen([sys.executable, "-m", "grasplook", "mock", "haptic", "--port", udp_port,
                               "--motion", "circle", "--rate", "500", "--loops", "0"], cwd=ROOT)
    await asyncio.sleep(seconds + 1.0)
    sender.terminate()
    sender.wait()
    # Only steps triggered by a packet count: robot-state steps re-use an older sample.
    print(f"model {app.model.name} at {app.control_rate_hz:g} Hz RTDE, haptic 500 Hz UDP, {seconds:g} s, "
          f"perception {perception}: {app.perception.status['state']}, {app.perception.status['frames']} frames, "
          f"recording {'on' if app.tap.recorder else 'off'}")
    period = 1.0 / app.control_rate_hz
    print(f"RTDE package in -> control step done: {percentiles(handling[500:])}; "
          f"over one cycle ({period * 1e3:.0f} ms): {sum(1 for v in handling[500:] if v > period)}")
    print(f"package lateness vs the controller clock ({'mock robot in its own process' if external_robot else 'includes the in-process mock robot timer'}): "
          f"{robot_lateness(offsets[500:], period)}")
    print(f"haptic in -> robot command out: {percentiles(latencies)}")
    accepted, dropped = app.tracker.accepted, dict(app.tracker.dropped)
    print(f"haptic packets accepted {accepted}, dropped {dropped}, control counters {app.control.counters}")

    for clients in (1, 8, 32):
        app.twin.tick_intervals_s.clear()
        app.twin.record_intervals = True
        proc = await asyncio.create_subprocess_exec(sys.executable, os.path.join(ROOT, "bench", "_twin_clients.py"),
                                                    endpoints.twin_url, str(clients), str(seconds),
                                                    stdout=subprocess.PIPE)
        out, _ = await proc.communicate()
        app.twin.record_intervals = False
        result = json.loads(out)
        server = app.twin.tick_intervals_s[5:]
        client = result["intervals_s"][5:]
        def jitter(v):
            dev = sorted(abs(x - 0.02) for x in v)
            return f"p99 |interval-20ms|={dev[int(0.99 * len(dev))] * 1e3:.3f} ms max={dev[-1] * 1e3:.3f} ms" if dev else "-"
        print(f"twin {clients:2d} clients: server ticks mean {statistics.mean(server) * 1e3:.3f} ms {jitter(server)}; "
              f"client 0 arrivals mean {statistics.mean(client) * 1e3:.3f} ms {jitter(client)}; "
              f"missed ticks {app.twin.missed_ticks}")
    app.request_stop()
    await app.shutdown()
    if robot_process is not None:
        robot_process.terminate()
        robot_process.wait()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--external-robot", action="store_true",
                        help="run the mock robot as its own process (as a real controller), not inside the daemon")
    parser.add_argument("--record", action="store_true", help="record the session (MCAP) as serve does by default")
    parser.add_argument("--switch-interval", type=float, default=None,
                        help="sys.setswitchinterval for this run (default: the daemon's own setting)")
    parser.add_argument("--perception", default="off",
                        help="off, oracle (mock camera rendering + centering), or a weights file (Mask R-CNN)")
    import uvloop

    args = parser.parse_args()
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)
    print(f"GIL switch interval {sys.getswitchinterval() * 1e3:g} ms")
    uvloop.run(main(args.seconds, args.perception, args.record, args.external_robot))
