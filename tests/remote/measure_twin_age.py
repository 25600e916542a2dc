"""The twin's rate and age over WebRTC across one of the test network's profiles (root; Linux).

    .venv/bin/python -m tests.remote.measure_twin_age poor [--seconds 8] [--perception] [--compact] [--cameras]
        [--figure docs/twin-vs-video-poor.png]

`serve --mock` and the gateway in the cell's namespace (tests/remote/cell.py), the independent
aiortc client (tests/remote/client.py) in the operator's, the profile's router between them.
The client opens `haptic`, `twin`, `command` and `link`, sends a 200 Hz haptic stream (released,
so nothing moves) and reads the states on `twin` (unordered, no retransmissions: a lost state
is gone, the next one is not held behind it). Both ends read the same CLOCK_MONOTONIC, so a
state's age is its arrival minus its `t`. Prints one JSON line: states/s, age p50 / p99 (ms),
the profile's one-way delay and the path's own (p50 / p99 of the cell-to-operator packets' time
in the impairment stage, and of the gateway's pings as the client got them: the age a state
would have with no queue of its own), the video's fps and frame age (--cameras), the haptic
stream (packets sent, accepted by the cell, the uplink's measured loss, accepted / (sent ×
(1 − loss))), GLF1 replies per packet, and the link figures the gateway reported in the last state.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import re
import ssl
import tempfile
import time
import urllib.request
from pathlib import Path

from grasplook.twin.compact import SUBPROTOCOL
from tests.net import netns
from tests.net.impairment import profile
from tests.remote.cell import Cell, in_namespace
from tests.remote.client import RemoteOperator
from tests.remote.measure_gateway import CAMERAS
from tests.twin.measure_link import pct_ms
from tests.twin.measure_profile import haptic_accepted


def cell_counts(cell: Cell, namespace: str) -> tuple[int, float]:
    """The cell's haptic packets accepted so far, and the seconds its daemon spent in host stalls
    (its /metrics, asked from inside its namespace)."""
    context = ssl.create_default_context(cafile=cell.cafile)
    context.check_hostname = False
    url = cell.daemon.endpoints["health_url"].removesuffix("/health") + "/metrics"
    with netns.inside(namespace):
        text = urllib.request.urlopen(url, timeout=10, context=context).read().decode()
    stalled = re.search(r"^grasplook_host_stall_seconds_total (\S+)$", text, re.M)
    return haptic_accepted(text), float(stalled.group(1)) if stalled else 0.0


async def session(cell: Cell, net: netns.TwoPlaces, seconds: float, twin_protocol: str, cameras: bool,
                  series: dict | None = None) -> dict:
    """The figures; *series*, if given, gets each state's and frame's (arrival s, age s) for a plot."""
    namespace = net.operator
    op = RemoteOperator(cell.whip_url, cell.token, cell.cafile, namespace=namespace)
    labels = ("haptic", "twin", "command", "link") + (("camera",) if cameras else ())
    await op.connect(timeout_s=30.0, labels=labels, twin_protocol=twin_protocol)
    try:
        for camera in ("wrist", "isometric") if cameras else ():
            await op.command({"type": "command", "command": "camera", "camera": camera, "enabled": True}, 10.0)
        await asyncio.sleep(2.0)   # the link's first figures, SCTP's window opened
        # This client's own collector out of the figures: in a large heap (pytest's) a full
        # collection held the receiving thread for tens of ms, which read as the twin's age
        # (p99 110-140 ms in pytest against 58-63 ms with the heap frozen, as outside it).
        gc.freeze()
        first_state, first_frame, sent0, replies0 = len(op.states), len(op.frames), op.seq, len(op.replies)
        first_ping = len(op.pings)
        (accepted0, stalled0_s), up0 = await asyncio.to_thread(cell_counts, cell, net.cell), net.counts()["up"]
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            op.send_haptic(buttons=0)
            await asyncio.sleep(0.005)
        elapsed_s = time.monotonic() - t0
        await asyncio.sleep(p_one_way_s(net) * 2)   # the last packets' way across
        (accepted1, stalled1_s), counts = await asyncio.to_thread(cell_counts, cell, net.cell), net.counts()
        up1, down = counts["up"], counts["down"]
        sent = op.seq - sent0
        loss = (up1.dropped - up0.dropped) / max(1, up1.received - up0.received)
        window = op.states[first_state:]
        ages = [received_s - state["t"] for received_s, state in window if "t" in state]
        frame_ages = [received_s - capture_s for received_s, capture_s in op.frames[first_frame:]]
        if series is not None:
            series["twin"] = [(got_s - t0, got_s - state["t"]) for got_s, state in window if "t" in state]
            series["video"] = [(got_s - t0, got_s - capture_s) for got_s, capture_s in op.frames[first_frame:]]
        return {"states_per_s": round(len(window) / elapsed_s, 1), "age_ms_p50": pct_ms(ages, 50),
                "age_ms_p99": pct_ms(ages, 99), "age_ms_max": pct_ms(ages, 100),
                "path_one_way_ms_p50": down.held_ms_p50, "path_one_way_ms_p99": down.held_ms_p99,
                "ping_one_way_ms_p50": pct_ms([d for _, d in op.pings[first_ping:]], 50),
                "ping_one_way_ms_p99": pct_ms([d for _, d in op.pings[first_ping:]], 99),
                "video_fps": round(len(frame_ages) / elapsed_s, 1), "frame_age_ms_p50": pct_ms(frame_ages, 50),
                "frame_age_ms_p99": pct_ms(frame_ages, 99),
                "haptic_sent": sent, "haptic_accepted": accepted1 - accepted0, "uplink_loss": round(loss, 4),
                "accepted_over_sent_minus_loss": round((accepted1 - accepted0) / max(1.0, sent * (1.0 - loss)), 3),
                "replies_per_packet": round((len(op.replies) - replies0) / max(1, op.seq - sent0), 3),
                "host_stall_ms": round((stalled1_s - stalled0_s) * 1e3, 1),
                "link": op.state.get("link") if op.state else None}
    finally:
        gc.unfreeze()
        await op.close()


def p_one_way_s(net: netns.TwoPlaces) -> float:
    return net.upstream.delay_s + 4 * net.upstream.jitter_s


def plot(path: str, name: str, series: dict, figures: dict) -> None:
    """The twin's and the video's age at the operator over the run, the path's own one-way delay
    behind them (PNG, matplotlib headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 5), dpi=110)
    ax.axhspan(figures["path_one_way_ms_p50"], figures["path_one_way_ms_p99"], color="0.9",
               label="the path's own one-way delay, p50-p99")
    if series["video"]:
        t, age = zip(*series["video"])
        ax.plot(t, [a * 1e3 for a in age], "o", ms=4, color="tab:red",
                label=f"video frames ({figures['video_fps']} fps, p50 {figures['frame_age_ms_p50']} ms)")
    t, age = zip(*series["twin"])
    ax.plot(t, [a * 1e3 for a in age], ".", ms=2, color="tab:blue",
            label=f"twin states ({figures['states_per_s']}/s, p50 / p99 {figures['age_ms_p50']} / "
                  f"{figures['age_ms_p99']} ms)")
    ax.set_yscale("log")
    ax.set_xlabel("time in the run (s)")
    ax.set_ylabel("age at the operator (ms)")
    ax.set_title(f"The twin against the video over WebRTC, `{name}`, both cameras on")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize=8, frameon=False)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profile", help="lan, metro, continental or poor (tests/net/impairment.py)")
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--compact", action="store_true",
                        help="open `twin` with protocol grasplook.msgpack (each state one whole compact message)")
    parser.add_argument("--cameras", action="store_true",
                        help="the wrist and isometric mock cameras (640x360, 15 fps) opted in to on `camera`")
    parser.add_argument("--perception", action="store_true",
                        help="the mock camera and the detector on (their objects in every state)")
    parser.add_argument("--figure", metavar="PNG", help="also plot the twin's and the video's age over the run")
    args = parser.parse_args()
    problem = netns.available()
    if problem is not None:
        raise SystemExit(f"measure_twin_age: {problem}")
    p = profile(args.profile)
    extra = {"GRASPLOOK_MOCK__CAMERA": "true"} if args.perception else {}
    if args.cameras:
        extra["GRASPLOOK_VIDEO"] = CAMERAS
    with tempfile.TemporaryDirectory(prefix="gl-twin-age-") as scratch, \
            netns.TwoPlaces(p, tag=f"a{args.profile[:3]}", seed=7) as net, \
            Cell(Path(scratch), netns=net.cell, gateway_host=netns.CELL_IP, extra_env=extra) as cell:
        series: dict = {}
        figures = in_namespace(net.operator, lambda: session(cell, net, args.seconds, SUBPROTOCOL if args.compact
                                                                   else "", args.cameras, series))
    if args.figure:
        plot(args.figure, args.profile, series, figures)
    print(json.dumps({"profile": args.profile, "one_way_ms": round(p.delay_s * 1e3, 1),
                      "perception": args.perception, "compact": args.compact, "cameras": args.cameras,
                      **figures}))


if __name__ == "__main__":
    main()
