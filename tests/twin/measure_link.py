"""The twin's rate and age across a rate-limited link, with and without video (root; Linux).

Two network namespaces joined by a veth pair; the cell -> operator direction limited by tbf (no
added delay). The daemon runs in the cell, the client in the operator's namespace; both read the
same CLOCK_MONOTONIC, so a state's age is the client's clock minus its ``t``, a frame's age the
client's clock minus its capture time.

    python tests/twin/measure_link.py setup                    # namespaces gl39c, gl39o
    ip netns exec gl39c env GRASPLOOK_TWIN__HOST=10.139.0.1 GRASPLOOK_SECURITY__CONTROL_TOKEN=t \\
        .venv/bin/python -m grasplook serve --mock &           # the cell
    python tests/twin/measure_link.py rate 2mbit
    ip netns exec gl39o .venv/bin/python tests/twin/measure_link.py client ws://10.139.0.1:8765/twin \\
        --encoding msgpack --cameras wrist,isometric --seconds 6
    python tests/twin/measure_link.py teardown

``client`` prints one JSON line: states/s, state age p50/p99 (ms), twin bytes/s, video frames/s,
frame age p50/p99 (ms); ``--trace FILE`` keeps every age, and ``figure OUT.png LABEL=FILE...``
draws them (twin age against video age).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import time

from grasplook.twin.client import TwinClient

CELL, OPERATOR = "gl39c", "gl39o"
CELL_IP, OPERATOR_IP = "10.139.0.1", "10.139.0.2"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True)


def setup() -> None:
    for ns in (CELL, OPERATOR):
        _ip("netns", "add", ns)
        _ip("-n", ns, "link", "set", "lo", "up")
    _ip("link", "add", "gl39c0", "netns", CELL, "type", "veth", "peer", "name", "gl39o0", "netns", OPERATOR)
    _ip("-n", CELL, "addr", "add", f"{CELL_IP}/24", "dev", "gl39c0")
    _ip("-n", OPERATOR, "addr", "add", f"{OPERATOR_IP}/24", "dev", "gl39o0")
    _ip("-n", CELL, "link", "set", "gl39c0", "up")
    _ip("-n", OPERATOR, "link", "set", "gl39o0", "up")


def rate(limit: str) -> None:
    """tbf on the cell's side (cell -> operator); "none" removes it."""
    subprocess.run(["ip", "netns", "exec", CELL, "tc", "qdisc", "del", "dev", "gl39c0", "root"],
                   capture_output=True, check=False)
    if limit != "none":
        subprocess.run(["ip", "netns", "exec", CELL, "tc", "qdisc", "add", "dev", "gl39c0", "root", "tbf",
                        "rate", limit, "burst", "16kb", "latency", "100ms"], check=True)


def teardown() -> None:
    for ns in (CELL, OPERATOR):
        subprocess.run(["ip", "netns", "del", ns], capture_output=True, check=False)


def pct_ms(values: list[float], p: float) -> float | None:
    """The *p*th percentile of *values* (s), in ms to 0.1; None when there are none."""
    if not values:
        return None
    values = sorted(values)
    return round(1e3 * values[min(len(values) - 1, int(p / 100 * len(values)))], 1)


async def client(url: str, encoding: str, cameras: list[str], seconds: float, trace: str | None = None) -> dict:
    async with TwinClient(url, encoding=encoding, frame_backlog=256) as twin:
        for camera in cameras:
            await twin.camera(True, camera=camera)
        await asyncio.sleep(1.0)
        twin.drain_states()
        while twin._frames:
            twin._frames.popleft()
        start_bytes, dropped, t0 = twin.twin_bytes, twin.dropped_states, time.monotonic()
        ages, frame_ages, frames = [], [], 0
        samples: list[tuple[str, float, float]] = []  # (kind, client time since start, age), for --trace
        while time.monotonic() - t0 < seconds:
            try:
                state = await twin.next_state(timeout_s=max(0.01, seconds - (time.monotonic() - t0)))
            except TimeoutError:
                break
            now = time.monotonic()
            ages.append(now - state["t"])
            samples.append(("state", now - t0, now - state["t"]))
            while twin._frames:
                frame = twin._frames.popleft()
                frames += 1
                frame_ages.append(now - frame.header.capture_monotonic_s)
                samples.append(("frame", now - t0, now - frame.header.capture_monotonic_s))
        elapsed = time.monotonic() - t0
        if trace:
            with open(trace, "w") as out:
                json.dump(samples, out)
        return {"encoding": twin.encoding_used, "cameras": cameras, "states_per_s": round(len(ages) / elapsed, 1),
                "age_ms_p50": pct_ms(ages, 50), "age_ms_p99": pct_ms(ages, 99),
                "twin_bytes_per_s": round((twin.twin_bytes - start_bytes) / elapsed),
                "dropped_states": twin.dropped_states - dropped,
                "video_fps": round(frames / elapsed, 1),
                "frame_age_ms_p50": pct_ms(frame_ages, 50), "frame_age_ms_p99": pct_ms(frame_ages, 99)}


def figure(out: str, traces: list[list[str]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(traces), 1, figsize=(8, 2.6 * len(traces)), sharex=True, squeeze=False)
    for ax, (label, path) in zip(axes[:, 0], traces):
        with open(path) as f:
            samples = json.load(f)
        for kind, colour in (("frame", "tab:orange"), ("state", "tab:blue")):
            xs = [s[1] for s in samples if s[0] == kind]
            ys = [1e3 * s[2] for s in samples if s[0] == kind]
            ax.plot(xs, ys, ".", ms=2, color=colour, label="video frame age" if kind == "frame" else "twin state age")
        ax.set_title(label, fontsize=9)
        ax.set_ylabel("age at the client, ms")
        ax.set_yscale("log")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("s")
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("setup")
    sub.add_parser("teardown")
    r = sub.add_parser("rate")
    r.add_argument("limit", help="a tc rate (2mbit) or none")
    c = sub.add_parser("client")
    c.add_argument("url")
    c.add_argument("--encoding", default="json", choices=("json", "msgpack"))
    c.add_argument("--cameras", default="", help="camera ids, comma-separated")
    c.add_argument("--seconds", type=float, default=6.0)
    c.add_argument("--trace", default=None, metavar="FILE", help="write every state's and frame's age here (JSON)")
    f = sub.add_parser("figure", help="a PNG of twin age against video age from --trace files")
    f.add_argument("out")
    f.add_argument("traces", nargs="+", metavar="LABEL=FILE")
    args = parser.parse_args()
    if args.what == "setup":
        setup()
    elif args.what == "teardown":
        teardown()
    elif args.what == "rate":
        rate(args.limit)
    elif args.what == "figure":
        figure(args.out, [t.split("=", 1) for t in args.traces])
    else:
        cameras = [c for c in args.cameras.split(",") if c]
        print(json.dumps(asyncio.run(client(args.url, args.encoding, cameras, args.seconds, args.trace))))


if __name__ == "__main__":
    main()
