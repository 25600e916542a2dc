"""The remote operator's session, the same on loopback and across the test network: strokes on
`haptic` that the tool must follow (handle × scale), GLF1 replies, twin states with `link`, a
release, and a cut link that holds the arm and needs a release and a press afterwards."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

import numpy as np

from grasplook.config import Settings
from tests.remote.client import ENGAGE, RemoteOperator
from tests.remote.observer import StateObserver

SETTINGS = Settings()
SCALE = SETTINGS.mapping.scale
HAPTIC2BASE = np.asarray(SETTINGS.mapping.haptic2base_rotation)
STALE_S = SETTINGS.haptic.stale_s
STATE_PERIOD_S = 1.0 / SETTINGS.twin.rate_hz
CONTROL_TICK_S = 0.01  # the daemon's safety tick (daemon/app.py)
FOLLOW_M = 0.005
RATE_HZ = 200.0


def distance_m(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))


async def wait_ready(observer: StateObserver, timeout_s: float = 30.0) -> None:
    if await asyncio.to_thread(observer.wait, lambda s: s.ready, timeout_s) is None:
        raise AssertionError("the robot never became ready")


async def engage_and_follow(op: RemoteOperator, observer: StateObserver, delta_m, settle_s: float = 12.0) -> float:
    """Release, press at the origin, stroke to *delta_m*, hold until the tool is there: the error, m.

    A disengage on the way (a stall of this shared machine: `haptic_stale` or `host_stall`) is
    met as an operator meets it: let go, press again, and steer by what the arm shows (clutch).
    It ends engaged by both the twin and the newest force reply (a stall can lie between them)."""
    def engaged() -> bool:
        return bool(observer.last.engaged and op.replies and op.replies[-1].flags & ENGAGE)

    await op.play(lambda u: (0.0, 0.0, 0.0), 0.3, RATE_HZ, buttons=0)
    start_m = observer.last.tcp_m
    want_m = np.asarray(start_m) + SCALE * HAPTIC2BASE @ np.asarray(delta_m)
    await op.play(lambda u: tuple(d * u for d in delta_m), 1.5, RATE_HZ)
    handle = np.asarray(delta_m, dtype=float)
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline:
        if not engaged():
            op.re_engages += 1
            await op.play(lambda u, h=handle: tuple(h), 0.1, RATE_HZ, buttons=0)
            await op.play(lambda u, h=handle: tuple(h), 0.3, RATE_HZ)
            error_base = want_m - np.asarray(observer.last.tcp_m)
            target = handle + HAPTIC2BASE.T @ error_base / SCALE
            await op.play(lambda u, a=handle, b=target: tuple(a + (b - a) * u), 0.5, RATE_HZ)
            handle = target
        await op.play(lambda u, h=handle: tuple(h), 0.5, RATE_HZ)
        if distance_m(observer.last.tcp_m, want_m) < FOLLOW_M / 2 and engaged():
            await op.play(lambda u, h=handle: tuple(h), 0.5, RATE_HZ)  # settled there
            if engaged():  # (a disengage while settling: press again, as above)
                break
    op.hold_m = tuple(handle)
    return distance_m(observer.last.tcp_m, want_m)


async def hold(op: RemoteOperator, position, seconds: float, buttons: int = ENGAGE) -> None:
    await op.play(lambda u: tuple(position), seconds, RATE_HZ, buttons=buttons)


async def hold_until(op: RemoteOperator, observer: StateObserver, position, seen, timeout_s: float) -> bool:
    """Hold the button at *position* until the cell shows *seen* (a Seen -> bool), bounded: whether
    it did. Where the operator's hand may carry on (a host stall disengaged it), it presses again
    meanwhile."""
    deadline = time.monotonic() + timeout_s
    while not seen(observer.last):
        if time.monotonic() > deadline:
            return False
        await hold(op, position, 0.1)
    return True


async def cut_link(op: RemoteOperator, observer: StateObserver, position, cut, seconds: float = 2.0) -> dict:
    """Cut the link for *seconds* while the operator holds the button; what the cell saw.

    *cut(on)* cuts or restores the path (None: the operator's packets simply stop, as on loopback)."""
    cut_s = time.monotonic()
    if cut is not None:
        cut(True)
        await hold(op, position, seconds)
        cut(False)
    else:
        await asyncio.sleep(seconds)
    held = observer.since(cut_s)
    first_off = next((s for s in held if not s.engaged), None)
    after = [s for s in held if first_off is not None and s.t_s >= first_off.t_s]
    moved_m = max((distance_m(s.tcp_m, after[0].tcp_m) for s in after), default=0.0)
    # the button still held once the link is back: nothing resumes
    back_s = time.monotonic()
    await hold(op, position, 1.0)
    resumed = any(s.engaged for s in observer.since(back_s))
    return {"cut_s": cut_s, "first_off": first_off, "moved_after_m": moved_m, "resumed": resumed}


async def release_and_press(op: RemoteOperator, observer: StateObserver, position,
                            stall_ms: Callable[[], float] | None = None, tries: int = 3) -> bool:
    """Let go, press and hold: whether the cell engaged on the press. With *stall_ms* (the cell's
    time in host stalls so far) a press a stall swallowed (the program re-arming after its
    watchdog tripped, `make test-stalls`) is tried again, up to *tries* in all."""
    for _ in range(tries):
        stalled = None if stall_ms is None else stall_ms()
        await hold(op, position, 0.3, buttons=0)
        pressed_s = time.monotonic()
        await hold(op, position, 1.5)
        if any(s.engaged for s in observer.since(pressed_s)):
            return True
        if stall_ms is None or stall_ms() == stalled:
            return False
    return False


async def release(op: RemoteOperator, observer: StateObserver, position) -> float | None:
    """Let go: how long until the cell shows the arm disengaged (None: not within 1 s)."""
    released_s = time.monotonic()
    await hold(op, position, 1.0, buttons=0)
    off = next((s for s in observer.since(released_s) if not s.engaged), None)
    return None if off is None else off.t_s - released_s
