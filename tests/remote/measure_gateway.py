"""What the gateway costs: CPU of `grasplook remote gateway`, the daemon and the operator's
aiortc client while one operator drives at RATE Hz on `haptic` and reads the twin (and, with
--cameras, the wrist and isometric mock cameras at 640x360, 15 fps on `camera`). Not a test:

    .venv/bin/python -m tests.remote.measure_gateway [--seconds 20] [--rate 500] [--cameras]

Prints one JSON line: CPU % of one core for each process over the window, what crossed.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import tempfile
import time
from pathlib import Path

from tests.remote.cell import Cell
from tests.remote.client import RemoteOperator

CAMERAS = ('[{id = "wrist", source = "mock:tool", width = 640, height = 360, fps = 15.0}, '
           '{id = "isometric", source = "mock:isometric", width = 640, height = 360, fps = 15.0}]')
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


async def measure(seconds: float, rate_hz: float, cameras: bool) -> dict:
    env = {"GRASPLOOK_VIDEO": CAMERAS} if cameras else {}
    with Cell(Path(tempfile.mkdtemp()), extra_env=env) as cell:
        labels = ("haptic", "twin", "command", "link") + (("camera",) if cameras else ())
        op = RemoteOperator(cell.whip_url, cell.token, cell.cafile)
        await op.connect(labels=labels)

        def frames() -> int:
            return sum(1 for m in op.messages if m.get("type") == "camera_frame")

        if cameras:
            for camera in ("wrist", "isometric"):
                await op.command({"type": "command", "command": "camera", "camera": camera, "enabled": True})
        await op.play(lambda u: (0.0, 0.0, 0.0), 0.5, rate_hz, buttons=0)
        await op.play(lambda u: (0.0, 0.0, 0.0), 2.0, rate_hz)  # engaged, warmed up
        pids = {"gateway": cell.gateway.pid, "daemon": cell.daemon.process.pid, "client": os.getpid()}
        before = {name: cpu_s(pid) for name, pid in pids.items()}
        replies0, states0, frames0, start = len(op.replies), len(op.states), frames(), time.monotonic()
        await op.play(lambda u: (0.01 * u, 0.0, 0.0), seconds, rate_hz)
        elapsed = time.monotonic() - start
        used = {name: round(100 * (cpu_s(pid) - before[name]) / elapsed, 1) for name, pid in pids.items()}
        rtts = sorted(r.received_s - op.sent[r.seq] for r in op.replies[replies0:] if r.seq in op.sent)
        result = {"seconds": round(elapsed, 1), "rate_hz": rate_hz, "cameras": cameras, "cpu_percent": used,
                  "replies_per_s": round((len(op.replies) - replies0) / elapsed, 1),
                  "states_per_s": round((len(op.states) - states0) / elapsed, 1),
                  "frames_per_s": round((frames() - frames0) / elapsed, 1),
                  "reply_rtt_ms": {"p50": round(rtts[len(rtts) // 2] * 1e3, 2),
                                   "p99": round(rtts[int(len(rtts) * 0.99)] * 1e3, 2)} if rtts else None,
                  "link": op.state["link"]}
        await op.close()
        return result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rate", type=float, default=500.0)
    parser.add_argument("--cameras", action="store_true")
    args = parser.parse_args()
    print(json.dumps(asyncio.run(measure(args.seconds, args.rate, args.cameras))))


if __name__ == "__main__":
    main()
