"""A twin client that watches every camera, as the browser viewer's camera panel does: it opts
in to each camera of the hello (`camera` command), reads every message and throws it away.

    python bench/_camera_viewer.py ws://127.0.0.1:PORT/twin [--seconds 0]

bench_cycle.py starts it with `--watch-cameras`, so that the mock cameras render and the daemon
sends their frames whether or not it also records them: recording on and off then differ only
in the recording. Runs until --seconds (0: until SIGTERM / SIGINT or the server closes), then
prints one JSON line: binary frames received per camera index, states, and the replies' codes.
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import json
import signal
import sys
from pathlib import Path

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from grasplook.video.header import HEADER, HEADER_SIZE  # noqa: E402


async def watch(url: str, seconds: float) -> dict:
    frames: collections.Counter = collections.Counter()
    replies: collections.Counter = collections.Counter()
    states = 0
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(signum, stop.set)
    if seconds > 0:
        loop.call_later(seconds, stop.set)
    async with connect(url, max_size=None) as ws:
        hello = json.loads(await ws.recv())
        cameras = [c["id"] for c in hello.get("cameras", [])]
        for n, camera in enumerate(cameras):
            await ws.send(json.dumps({"type": "command", "id": f"cam{n}", "command": "camera",
                                      "camera": camera, "enabled": True}))

        async def read() -> None:
            nonlocal states
            async for message in ws:
                if isinstance(message, bytes):
                    # the header's camera index (docs/protocol.md, Video frames)
                    frames[HEADER.unpack_from(message)[1] if len(message) >= HEADER_SIZE else -1] += 1
                elif (m := json.loads(message))["type"] == "state":
                    states += 1
                else:
                    replies[m.get("code", m["type"])] += 1

        reader = asyncio.create_task(read())
        stopper = asyncio.create_task(stop.wait())
        await asyncio.wait({reader, stopper}, return_when=asyncio.FIRST_COMPLETED)
        reader.cancel()
        stopper.cancel()
    return {"cameras": cameras, "frames": {cameras[i] if 0 <= i < len(cameras) else str(i): n
                                           for i, n in sorted(frames.items())},
            "states": states, "replies": dict(replies)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("url")
    parser.add_argument("--seconds", type=float, default=0.0)
    args = parser.parse_args()
    try:
        result = asyncio.run(watch(args.url, args.seconds))
    except (ConnectionClosed, OSError) as exc:
        result = {"error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
