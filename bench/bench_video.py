"""Video streams: capture → client age and delivered rate, and what the streams cost the control loop.

    .venv/bin/python bench/bench_video.py [--seconds 10] [--source file|mock]

Runs the real daemon (`Application` with the mock robot and gripper, on uvloop) in this
process with two 1280×720 streams at 15 fps (`--source file`: two looped MJPG files, decoded
and re-encoded at 1280 px, the path a camera without MJPEG passthrough takes; `--source mock`:
the mock wrist and isometric views, drawn at most 640 px wide). A separate process sends
haptic packets at 500 Hz; the control-loop figures (RTDE package in → control step done,
haptic packet in → robot command out) are taken with no client watching (the streams
idle: nothing decoded or encoded) and then while 1 and 8 clients (another process,
bench/_video_clients.py) receive both streams. Age = arrival at the client − capture time
in the frame header (both CLOCK_MONOTONIC on this host).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from bench.bench_teleop import percentiles  # noqa: E402
from grasplook.config import load_settings  # noqa: E402
from grasplook.daemon.app import Application  # noqa: E402

WIDTH, HEIGHT, FPS = 1280, 720, 15.0


def make_clip(path: str, shade: int) -> str:
    """Two seconds of 1280×720 MJPG with a moving bar over a gradient (a camera-like JPEG size)."""
    import cv2
    import numpy as np

    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), FPS, (WIDTH, HEIGHT))
    base = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    base[:, :, 0] = np.linspace(40, 220, WIDTH, dtype=np.uint8)[None, :]
    base[:, :, 1] = np.linspace(30, 200, HEIGHT, dtype=np.uint8)[:, None]
    base[:, :, 2] = shade
    noise = np.random.default_rng(shade).integers(0, 40, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    for k in range(int(2 * FPS)):
        image = base + noise
        x = (k * 40) % (WIDTH - 120)
        image[200:520, x:x + 120] = 255
        writer.write(image)
    writer.release()
    return path


def video_config(source: str, tmp: str) -> str:
    common = f"width = {WIDTH}, height = {HEIGHT}, fps = {FPS}, max_width_px = {WIDTH}, jpeg_quality = 80"
    if source == "file":
        a, b = make_clip(os.path.join(tmp, "a.avi"), 60), make_clip(os.path.join(tmp, "b.avi"), 160)
        entries = [f'{{id = "wrist", source = "file:{a}", {common}}}',
                   f'{{id = "isometric", source = "file:{b}", {common}}}']
    else:
        entries = [f'{{id = "wrist", source = "mock:tool", {common}}}',
                   f'{{id = "isometric", source = "mock:isometric", {common}}}']
    return "[" + ", ".join(entries) + "]"


class ControlTimes:
    """Hooks the daemon's two control entry points and keeps their timings."""

    def __init__(self, app) -> None:
        import time

        self.handling: list[float] = []
        self.latency: list[float] = []
        on_state = app.robot.on_state

        def counted_on_state(state):
            on_state(state)
            self.handling.append(time.monotonic() - state.received_s)

        app.robot.on_state = counted_on_state
        gate = app.haptic._gate
        on_sample = gate.on_sample

        def timed_on_sample(sample):
            before = app.control.counters["commands"]
            on_sample(sample)
            if app.control.counters["commands"] != before:
                self.latency.append(time.monotonic() - sample.received_s)

        gate.on_sample = timed_on_sample

    def take(self) -> tuple[list[float], list[float]]:
        handling, latency = self.handling, self.latency
        self.handling, self.latency = [], []
        return handling, latency


def report_control(label: str, handling: list[float], latency: list[float], period_s: float) -> None:
    over = sum(1 for v in handling if v > period_s)
    print(f"  control, {label}: RTDE package in -> step done {percentiles(handling)}, over one cycle {over}; "
          f"haptic in -> robot command {percentiles(latency)}")


async def main(seconds: float, source: str) -> None:
    tmp = tempfile.mkdtemp(prefix="grasplook-bench-video-")
    env = {"GRASPLOOK_TWIN__PORT": "0", "GRASPLOOK_HAPTIC__UDP_PORT": "0", "GRASPLOOK_HAPTIC__TCP_PORT": "0",
           "GRASPLOOK_ROBOT__RTDE_PORT": "0", "GRASPLOOK_ROBOT__SCRIPT_PORT": "0",
           "GRASPLOOK_ROBOT__DASHBOARD_PORT": "0", "GRASPLOOK_GRIPPER__PORT": "0",
           "GRASPLOOK_ROBOT__MODEL": os.environ.get("BENCH_MODEL", "ur3e"), "GRASPLOOK_MOCK__CAMERA": "false",
           "GRASPLOOK_RECORDING__ENABLED": "false", "GRASPLOOK_VIDEO": video_config(source, tmp)}
    env.update({k: v for k, v in os.environ.items() if k.startswith("GRASPLOOK_")})
    app = Application(load_settings(None, environ=env), mock=True)
    endpoints = await app.start()
    while not (app.robot.state and app.robot.state.program_ready):
        await asyncio.sleep(0.05)
    times = ControlTimes(app)
    period_s = 1.0 / app.control_rate_hz
    udp_port = endpoints.haptic_udp.rsplit(":", 1)[1]
    sender = subprocess.Popen([sys.executable, "-m", "grasplook", "mock", "haptic", "--port", udp_port,
                               "--motion", "circle", "--rate", "500", "--loops", "0"], cwd=ROOT)
    print(f"model {app.model.name} at {app.control_rate_hz:g} Hz RTDE, haptic 500 Hz UDP; two {WIDTH}x{HEIGHT} "
          f"streams at {FPS:g} fps from {source} sources; {seconds:g} s per phase")
    try:
        await asyncio.sleep(2.0)
        times.take()
        await asyncio.sleep(seconds)
        report_control("streams idle (no client)", *times.take(), period_s)
        for clients in (1, 8):
            proc = await asyncio.create_subprocess_exec(
                sys.executable, os.path.join(ROOT, "bench", "_video_clients.py"), endpoints.twin_url, str(clients),
                str(seconds), stdout=subprocess.PIPE)
            await asyncio.sleep(1.0)  # the clients' warm-up second
            times.take()
            out, _ = await proc.communicate()
            handling, latency = times.take()
            result = json.loads(out)
            print(f"{clients} client{'s' if clients > 1 else ''}:")
            for index, camera in enumerate(app.video.cameras()):
                ages = [a for per_client in result["ages_s"] for a in per_client.get(str(index), [])]
                fps = [len(per_client.get(str(index), [])) / seconds for per_client in result["ages_s"]]
                status = app.video.status()[index]
                print(f"  {camera['id']:9s} {camera['width']}x{camera['height']}: capture -> client age "
                      f"{percentiles(ages)}; delivered fps per client min {min(fps):.1f} "
                      f"mean {sum(fps) / len(fps):.1f} "
                      f"(configured {FPS:g}); passthrough {status['passthrough']}")
            report_control(f"streaming to {clients} client{'s' if clients > 1 else ''}", handling, latency, period_s)
    finally:
        sender.terminate()
        sender.wait()
        app.request_stop()
        await app.shutdown()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--source", choices=("file", "mock"), default="file")
    import uvloop

    args = parser.parse_args()
    uvloop.run(main(args.seconds, args.source))
