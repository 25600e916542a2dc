"""The twin's rate and age over WebRTC across one of the test network's profiles (root; Linux).

    .venv/bin/python -m tests.remote.measure_twin_age poor [--seconds 8] [--perception]

`serve --mock` and the gateway in the cell's namespace (tests/remote/cell.py), the independent
aiortc client (tests/remote/client.py) in the operator's, the profile's router between them.
The client opens `haptic`, `twin`, `command` and `link`, sends a 200 Hz haptic stream (released,
so nothing moves) and reads the states on `twin` (unordered, no retransmissions: a lost state
is gone, the next one is not held behind it). Both ends read the same CLOCK_MONOTONIC, so a
state's age is its arrival minus its `t`. Prints one JSON line: states/s, age p50 / p99 (ms),
the profile's one-way delay, GLF1 replies per haptic packet sent, and the link figures the
gateway reported in the last state.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
import time
from pathlib import Path

from tests.net import netns
from tests.net.impairment import profile
from tests.remote.cell import Cell
from tests.remote.client import RemoteOperator
from tests.remote.test_remote_wan import in_namespace


def _pct_ms(values: list[float], p: float) -> float | None:
    if not values:
        return None
    values = sorted(values)
    return round(1e3 * values[min(len(values) - 1, int(p / 100 * len(values)))], 1)


async def session(cell: Cell, namespace: str, seconds: float) -> dict:
    op = RemoteOperator(cell.whip_url, cell.token, cell.cafile, namespace=namespace)
    await op.connect(timeout_s=30.0)
    try:
        await asyncio.sleep(2.0)   # the link's first figures, SCTP's window opened
        first_state, sent0, replies0 = len(op.states), op.seq, len(op.replies)
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            op.send_haptic(buttons=0)
            await asyncio.sleep(0.005)
        elapsed_s = time.monotonic() - t0
        window = op.states[first_state:]
        ages = [received_s - state["t"] for received_s, state in window if "t" in state]
        return {"states_per_s": round(len(window) / elapsed_s, 1), "age_ms_p50": _pct_ms(ages, 50),
                "age_ms_p99": _pct_ms(ages, 99), "age_ms_max": _pct_ms(ages, 100),
                "replies_per_packet": round((len(op.replies) - replies0) / max(1, op.seq - sent0), 3),
                "link": op.state.get("link") if op.state else None}
    finally:
        await op.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profile", help="lan, metro, continental or poor (tests/net/impairment.py)")
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--perception", action="store_true",
                        help="the mock camera and the detector on (their objects in every state)")
    args = parser.parse_args()
    problem = netns.available()
    if problem is not None:
        raise SystemExit(f"measure_twin_age: {problem}")
    p = profile(args.profile)
    extra = {"GRASPLOOK_MOCK__CAMERA": "true"} if args.perception else {}
    with tempfile.TemporaryDirectory(prefix="gl-twin-age-") as scratch, \
            netns.TwoPlaces(p, tag=f"a{args.profile[:3]}", seed=7) as net, \
            Cell(Path(scratch), netns=net.cell, gateway_host=netns.CELL_IP, extra_env=extra) as cell:
        figures = in_namespace(net.operator, lambda: session(cell, net.operator, args.seconds))
    print(json.dumps({"profile": args.profile, "one_way_ms": round(p.delay_s * 1e3, 1),
                      "perception": args.perception, **figures}))


if __name__ == "__main__":
    main()
