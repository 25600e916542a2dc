"""Twin bytes per second against a running server: JSON and msgpack, with and without deltas.

    python tests/twin/measure_twin_bytes.py ws://127.0.0.1:8765/twin --seconds 8

One JSON client and one ``grasplook.msgpack`` client for the same seconds. From the JSON states it
also works out what each other combination would have cost (the same states through the same
codecs): JSON full, JSON with deltas (rounded, objects when they change), msgpack full (rounded,
no deltas), msgpack with deltas (what the compact client really received, also shown).
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time

from grasplook.twin import compact
from grasplook.twin.client import TwinClient
from grasplook.twin.deltas import DeltaEncoder, round_fields


async def measure(url: str, seconds: float) -> dict:
    async with TwinClient(url) as plain, TwinClient(url, encoding="msgpack") as packed:
        await plain.next_state()
        await packed.next_state()
        plain.drain_states()
        start_json, start_packed, t0 = plain.twin_bytes, packed.twin_bytes, time.monotonic()
        states = []
        while time.monotonic() - t0 < seconds:
            states.append(await plain.next_state())
        elapsed = time.monotonic() - t0
        wire_json, wire_packed = plain.twin_bytes - start_json, packed.twin_bytes - start_packed
    json_deltas = msgpack_full = msgpack_deltas = 0
    encoder_json, encoder_packed = DeltaEncoder(), DeltaEncoder()
    for state in states:
        json_deltas += sum(len(json.dumps(m, separators=(",", ":"))) for m in encoder_json.messages(state))
        rounded = {**round_fields(state), "objects": [round_fields(o) for o in state.get("objects") or []]}
        msgpack_full += len(compact.encode(rounded))
        msgpack_deltas += sum(len(compact.encode(m)) for m in encoder_packed.messages(state))
    n = len(states)
    objects = sum(len(s.get("objects") or []) for s in states) / max(1, n)
    return {"seconds": round(elapsed, 2), "states_per_s": round(n / elapsed, 1), "objects_mean": round(objects, 1),
            "bytes_per_s": {"json_wire": round(wire_json / elapsed), "json_deltas": round(json_deltas / elapsed),
                            "msgpack_full": round(msgpack_full / elapsed),
                            "msgpack_deltas": round(msgpack_deltas / elapsed),
                            "msgpack_wire": round(wire_packed / elapsed)},
            "engaged_fraction": round(sum(bool(s["teleop"].get("engaged")) for s in states) / max(1, n), 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url")
    parser.add_argument("--seconds", type=float, default=8.0)
    args = parser.parse_args()
    print(json.dumps(asyncio.run(measure(args.url, args.seconds))))


if __name__ == "__main__":
    main()
