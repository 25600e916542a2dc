"""A WebXR controller as the operator, as a headset's browser drives the daemon: normal priority,
one `xr_input` per XR frame over the twin websocket (docs/xr.md, docs/protocol.md).

    python bench/_xr_sender.py ws://127.0.0.1:PORT/twin --rate 90 [--seconds 0] [--token T]

Connects without an Origin header (a non-browser client: the server allows it), reads the
hello, takes the tool's position from the first `state` with the robot connected (the base
frame; in clutch mode, the default, only the motion counts, so this is just a plausible hand
position), sends `select_input xr` (with --token, or GRASPLOOK_SECURITY__CONTROL_TOKEN, when
the server needs one) and waits for its ack. Then streams `xr_input` at --rate Hz (headsets
draw at 72-90 Hz, some at 120) on absolute deadlines (time.monotonic, skipping the slots it
missed after a pause of more than 5 periods, as a browser drops frames): the same motion as
`grasplook mock haptic --motion circle --loops 0` (grasplook/mocks/haptic/motions.py: a 3 cm
circle every 4 s, each 12 s pass starting with the dead-man released for 0.2 s, so the daemon
sees a release before each press), turned from the haptic frame into the base frame by
`[mapping] haptic2base_rotation`, so the tool moves exactly as with the haptic sender.

Every server message is read (50 Hz `state`, one `xr_feedback` or `error` per sample), so the
socket never backs up. Runs until --seconds (0: until SIGTERM / SIGINT or the server closes),
then prints one JSON line: samples sent, xr_feedback received (and how many said engaged),
how often xr_feedback went from engaged to not engaged (its own releases, counted beside,
included), errors by code with the first message of each, states, feedback round trip and the
sender's own send interval (ms percentiles).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
import time
from pathlib import Path

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.bench_cycle import percentiles  # noqa: E402
from grasplook.config import load_settings  # noqa: E402
from grasplook.haptic.packet import BUTTON_ENGAGE  # noqa: E402
from grasplook.mocks.haptic.motions import circle  # noqa: E402

MAX_BEHIND_PERIODS = 5  # as grasplook/mocks/haptic/player.py
SENT_KEPT = 4096        # send times remembered for the feedback round trip
FALLBACK_CENTRE_M = (0.0, -0.40, 0.15)  # [mapping] absolute_base_origin_m's default, if no state comes


class Counts:
    def __init__(self) -> None:
        self.sent = 0
        self.feedback = 0
        self.feedback_engaged = 0
        self.disengages = 0     # xr_feedback engaged -> not engaged (own releases included)
        self.own_releases = 0   # passes begun after the first (each starts released)
        self._engaged = False
        self.states = 0
        self.other = 0
        self.errors: dict[str, int] = {}
        self.first_error: dict[str, str] = {}
        self.sent_at: list[tuple[int, float]] = [(-1, 0.0)] * SENT_KEPT
        self.rtt_ms: list[float] = []
        self.send_interval_ms: list[float] = []
        self.skipped_slots = 0

    def on_message(self, text: str | bytes, now_s: float) -> dict | None:
        if isinstance(text, bytes):  # a video frame (not asked for here)
            self.other += 1
            return None
        message = json.loads(text)
        kind = message.get("type")
        if kind == "state":
            self.states += 1
        elif kind == "xr_feedback":
            self.feedback += 1
            engaged = bool(message.get("engaged"))
            self.feedback_engaged += engaged
            self.disengages += self._engaged and not engaged
            self._engaged = engaged
            seq, sent_s = self.sent_at[message["seq"] % SENT_KEPT]
            if seq == message["seq"]:
                self.rtt_ms.append((now_s - sent_s) * 1000.0)
        elif kind == "error":
            code = str(message.get("code"))
            self.errors[code] = self.errors.get(code, 0) + 1
            self.first_error.setdefault(code, str(message.get("message")))
        else:
            self.other += 1
        return message


async def run(args: argparse.Namespace, counts: Counts, stop: asyncio.Event) -> dict:
    settings = load_settings(None)
    rotation = settings.mapping.haptic2base_rotation
    token = args.token or os.environ.get("GRASPLOOK_SECURITY__CONTROL_TOKEN") or None
    motion = circle()
    async with connect(args.url, compression=None, max_size=2 ** 22, open_timeout=10) as ws:
        hello = json.loads(await ws.recv())
        if hello.get("type") != "hello":
            raise SystemExit(f"_xr_sender: expected hello, got {hello.get('type')!r}")
        if hello.get("token_required") and not hello.get("authorized") and not token:
            raise SystemExit("_xr_sender: the server needs a control token (--token)")
        centre = None
        deadline = time.monotonic() + 10.0
        while centre is None and time.monotonic() < deadline:
            try:
                message = counts.on_message(await asyncio.wait_for(ws.recv(), deadline - time.monotonic()),
                                            time.monotonic())
            except TimeoutError:
                break
            robot = (message or {}).get("robot") or {}
            if (message or {}).get("type") == "state" and robot.get("connected") and any(robot.get("tcp", [])[:3]):
                centre = tuple(float(v) for v in robot["tcp"][:3])
        centre_from = "state.robot.tcp" if centre is not None else "fallback (no state with the robot connected)"
        if centre is None:
            centre = FALLBACK_CENTRE_M
        select = {"type": "command", "command": "select_input", "value": "xr", "id": "bench-select"}
        if token:
            select["token"] = token
        await ws.send(json.dumps(select))
        while True:
            message = counts.on_message(await asyncio.wait_for(ws.recv(), 10.0), time.monotonic()) or {}
            if message.get("id") == "bench-select":
                if message.get("type") != "ack":
                    raise SystemExit(f"_xr_sender: select_input xr refused: {message}")
                break

        async def receive() -> None:
            try:
                async for frame in ws:
                    counts.on_message(frame, time.monotonic())
            except ConnectionClosed:
                pass
            stop.set()

        receiver = asyncio.create_task(receive(), name="xr-receive")
        period = 1.0 / args.rate
        start = time.monotonic()
        end = start + args.seconds if args.seconds > 0 else float("inf")
        k = 0
        last_sent = None
        try:
            while not stop.is_set():
                slot = start + k * period
                now = time.monotonic()
                if slot > end:
                    break
                if slot > now:
                    try:  # sleep until the slot, or until told to stop
                        await asyncio.wait_for(stop.wait(), slot - now)
                        break
                    except TimeoutError:
                        pass
                elif now - slot > MAX_BEHIND_PERIODS * period:
                    behind = int((now - start) / period) + 1
                    counts.skipped_slots += behind - k
                    k = behind
                    continue
                t = k * period
                if k and int(t // motion.duration_s) != int((t - period) // motion.duration_s):
                    counts.own_releases += 1
                (hx, hy, hz), gripper, buttons = motion.at(t % motion.duration_s)
                offset = [rotation[i][0] * hx + rotation[i][1] * hy + rotation[i][2] * hz for i in range(3)]
                now = time.monotonic()
                seq = counts.sent & 0xFFFFFFFF
                sample = {"type": "xr_input", "seq": seq, "t": now,
                          "position_m": [round(centre[i] + offset[i], 6) for i in range(3)],
                          "gripper": gripper, "engage": bool(buttons & BUTTON_ENGAGE)}
                if token:
                    sample["token"] = token
                try:
                    await ws.send(json.dumps(sample))
                except ConnectionClosed:
                    break
                counts.sent_at[seq % SENT_KEPT] = (seq, now)
                counts.sent += 1
                if last_sent is not None:
                    counts.send_interval_ms.append((now - last_sent) * 1000.0)
                last_sent = now
                k += 1
            await asyncio.sleep(0.05)  # the last replies
        finally:
            receiver.cancel()
            try:
                await receiver
            except asyncio.CancelledError:
                pass
    return {"centre_m": [round(v, 4) for v in centre], "centre_from": centre_from,
            "seconds": round(time.monotonic() - start, 3)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("url", help="the twin websocket (the ready file's twin_url)")
    p.add_argument("--rate", type=float, default=90.0, help="xr_input per second (a headset's frame rate: 72-90)")
    p.add_argument("--seconds", type=float, default=0.0, help="stop after this long (0: at SIGTERM / SIGINT)")
    p.add_argument("--token", default=None, help="the control token, when the server has one")
    args = p.parse_args()
    counts = Counts()

    async def main_async() -> dict:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        return await run(args, counts, stop)

    extra: dict = {}
    try:
        extra = asyncio.run(main_async())
    except (OSError, ConnectionClosed) as exc:
        extra = {"failed": f"{type(exc).__name__}: {exc}"}
    print(json.dumps({"operator": "xr", "rate_hz": args.rate, "sent": counts.sent, "xr_feedback": counts.feedback,
                      "feedback_engaged": counts.feedback_engaged, "feedback_disengages": counts.disengages,
                      "own_releases": counts.own_releases, "errors": counts.errors,
                      "first_error": counts.first_error, "states": counts.states, "other": counts.other,
                      "skipped_slots": counts.skipped_slots, "feedback_rtt_ms": percentiles(counts.rtt_ms),
                      "send_interval_ms": percentiles(counts.send_interval_ms), **extra}), flush=True)


if __name__ == "__main__":
    main()
