"""Force feedback end to end: `grasplook serve --mock` as a subprocess, the mock haptic device
pushing the handle into the workspace floor over loopback UDP, every force reply recorded.

The handle engages at the haptic origin with the tool at the mock's start pose, so the
floor (`workspace.floor_z_m`) lies (tool z − floor) / scale below the origin in handle
terms. The motion pushes 2 cm of handle past it, holds, withdraws back inside, pushes in
again and releases the dead-man while still in.
"""

from __future__ import annotations

import asyncio
import json
import time

import pytest
from websockets.asyncio.client import connect

from grasplook.config import Settings
from grasplook.haptic.packet import BUTTON_ENGAGE
from grasplook.kinematics import get_model
from grasplook.kinematics.tcp import ToolCenterPoint
from grasplook.mocks.haptic.force_log import ForceLog, read_force_log
from grasplook.mocks.haptic.motions import wall
from grasplook.mocks.haptic.player import play
from tests.e2e.daemon import start_daemon

pytestmark = pytest.mark.slow

SETTINGS = Settings()
TOOL_Z_M = ToolCenterPoint(get_model(SETTINGS.robot.model), SETTINGS.robot.tcp2flange_m).position_m(
    SETTINGS.mock.robot_start_q_rad)[2]
SCALE = SETTINGS.mapping.scale
FLOOR_HANDLE_Z_M = -(TOOL_Z_M - SETTINGS.workspace.floor_z_m) / SCALE   # haptic z of the floor
K = SETTINGS.force_feedback.workspace.stiffness_n_m
PAST_M = 0.02


@pytest.fixture
def daemon(tmp_path):
    # A loaded test machine can stall the player or the daemon past the default 0.1 s input
    # staleness and robot watchdog, which would (rightly) disengage mid-motion; this test is
    # about the forces of one engagement, so it allows 0.5 s for both.
    d = start_daemon(tmp_path, extra_env={"GRASPLOOK_HAPTIC__STALE_S": "0.5", "GRASPLOOK_ROBOT__WATCHDOG_S": "0.5"})
    yield d
    if d.process.poll() is None:
        d.process.kill()
        d.process.wait()


async def wait_ready(url: str, timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    async with connect(url) as ws:
        while time.monotonic() < deadline:
            message = json.loads(await asyncio.wait_for(ws.recv(), 5))
            if message["type"] == "state" and message["robot"]["program_ready"]:
                return
    raise AssertionError("robot never became ready")


async def twin_force_during(url: str, seconds: float) -> list:
    """teleop.force of every twin state for `seconds`."""
    forces = []
    deadline = time.monotonic() + seconds
    async with connect(url) as ws:
        while time.monotonic() < deadline:
            message = json.loads(await asyncio.wait_for(ws.recv(), 5))
            if message["type"] == "state":
                forces.append(message["teleop"].get("force"))
    return forces


async def test_pushing_into_the_floor_feels_the_wall_and_releasing_zeroes_it(daemon, tmp_path):
    await wait_ready(daemon.twin_url)
    depth_m = -FLOOR_HANDLE_Z_M + PAST_M
    motion = wall(depth_m)
    log = ForceLog(tmp_path / "forces.csv")
    try:
        playing = asyncio.create_task(play(motion, *daemon.udp, rate_hz=500.0, on_reply=log))
        await asyncio.sleep(4.2)                       # into the hold, 2 cm past the floor
        twin = await twin_force_during(daemon.twin_url, 0.5)
        sent = await asyncio.wait_for(playing, 30)
    finally:
        log.close()
    rows = read_force_log(tmp_path / "forces.csv")
    assert daemon.log().count("disengaged:") == 1 and "disengaged: released" in daemon.log(), daemon.log()[-2000:]
    assert len({r["seq"] for r in rows}) == len(rows), "a packet was answered twice"
    assert len(rows) >= 0.97 * sent, (len(rows), sent)

    def past(row):                                      # handle depth beyond the floor, m
        return max(0.0, FLOOR_HANDLE_Z_M - row["z_m"])

    engaged = [r for r in rows if r["engaged"]]
    # Force grows with penetration: in the first push, binned by depth, mean fz rises.
    push = [r for r in engaged if r["t_s"] < 4.0 + 0.5]
    bins = [[r["fz_n"] for r in push if lo <= past(r) < lo + 0.004] for lo in (0.002, 0.008, 0.014)]
    means = [sum(b) / len(b) for b in bins if b]
    # (a host stall while the handle crossed a bin leaves it empty: the sender skips the packets
    # it missed, as a device does; then the other two must still rise)
    stalled = any(b["t_s"] - a["t_s"] >= 0.04 for a, b in zip(push, push[1:]))
    assert len(means) == 3 or (stalled and len(means) == 2), (means, stalled)
    if stalled or daemon.host_stall_s() > 0:
        # the stall made the handle jump deeper at once, and the force follows a jump at its ramp
        # (a bounded time per packet, however long the pause: docs/reliability.md), so a bin just
        # after it reads low: the deepest must still beat the shallowest
        assert means[0] < means[-1], means
    else:
        assert all(a < b for a, b in zip(means, means[1:])), means
    assert all(abs(r["fx_n"]) < 0.5 and abs(r["fy_n"]) < 0.5 for r in engaged)
    # Held 2 cm past: stiffness × 2 cm (±10 %), upward (inside), capped.
    held = [r for r in engaged if 4.4 <= r["t_s"] <= 4.9 and past(r) > 0.019]
    assert held, "no replies while holding in the wall"
    for r in held:
        assert r["fz_n"] == pytest.approx(K * PAST_M, rel=0.10), r
        assert r["clamped"] == 1
    assert max(r["fz_n"] for r in rows) <= SETTINGS.force_feedback.max_force_n + 1e-9
    # The twin carried the force: upward in the base frame too (haptic z is base z).
    carried = [f for f in twin if f is not None and f["base_n"][2] > 0.5 * K * PAST_M]
    assert carried, twin[:3]
    # Withdrawing back inside: the force falls to zero without a step.
    withdraw = [r for r in engaged if 5.0 <= r["t_s"] < 6.5]
    # (Where the replies stop for 40 ms or more, the host stalled us all: after it the arm catches
    # up on the handle's travel at its speed limit, and the force with it — the following-error
    # pull while it lags (measured: 1.3 N decaying to zero 0.4 s after a 183 ms stall). The first
    # 0.1 s of that is not a step; none of it is where the force is read as settled. A stall is
    # looked for over every engaged reply: one just before the withdrawal starts counts too.)
    stalls = [(b["t_s"], b["t_s"] - a["t_s"]) for a, b in zip(engaged, engaged[1:]) if b["t_s"] - a["t_s"] >= 0.04]

    def after_stall(row, within_s, per_stall_s=0.0):
        """Within `within_s` + `per_stall_s` x the stall's length of a stall's end."""
        return any(0 <= row["t_s"] - end_s < within_s + per_stall_s * gap_s for end_s, gap_s in stalls)

    # A shorter hitch (a few to tens of ms, the daemon or the sender held up while the other ran)
    # shows in the replies' own following flag instead: the packets behind it come to the control
    # loop in a burst, the next step is speed-limited (the arm closes in at its limit), the daemon
    # answers `following` 0, and the following spring fades in and out over ramp_s — a small,
    # real pull toward the lagging arm (measured: 0.03 N after an 18 ms hitch), not an error.
    ramp_s = SETTINGS.force_feedback.ramp_s
    lagging = [r["t_s"] for r in engaged if not r["following"]]

    def after_lag(row):
        """Within the spring's fade (ramp_s, and 0.05 s for the reply's path) of a not-following reply."""
        return any(0 <= row["t_s"] - t_s < ramp_s + 0.05 for t_s in lagging)

    # Settled: once the handle has been back inside for 0.3 s (the following spring's 0.2 s fade
    # and the arm's lag), until the second push takes it out again, the force is zero, except
    # within 0.2 s + twice a stall's length of its end (the catch-up above) and within the fade of
    # a lag the daemon reported. Read over that whole stretch (about 1.5 s), so that a stalling
    # host still leaves replies to read; the daemon must be following through most of it.
    inside = [r for r in engaged if 5.0 <= r["t_s"] < 8.0 and past(r) == 0.0]
    assert inside, "the handle never came back inside"
    assert min(abs(r["fz_n"]) for r in inside) <= 0.05, "the force never fell to zero inside"
    late = [r for r in inside if r["t_s"] >= inside[0]["t_s"] + 0.3 and not after_stall(r, 0.2, per_stall_s=2.0)]
    assert sum(1 for r in late if not r["following"]) <= 0.2 * len(late), "the arm lagged through the stretch"
    settled = [r for r in late if not after_lag(r)]
    assert all(abs(r["fz_n"]) <= 0.05 for r in settled), (max(settled, key=lambda r: abs(r["fz_n"])), stalls)
    smooth = [(a, b) for a, b in zip(withdraw, withdraw[1:]) if not after_stall(b, 0.1)]
    assert smooth and max(abs(b["fz_n"] - a["fz_n"]) for a, b in smooth) < 0.5, stalls
    # Releasing the dead-man while 2 cm in: the reply to the first released packet is zero.
    first_released = next(i for i, r in enumerate(rows) if i > len(rows) // 2 and not r["engaged"])
    before = rows[first_released - 1]
    assert before["fz_n"] > 0.8 * K * PAST_M and past(before) > 0.019
    for r in rows[first_released:]:
        assert (r["fx_n"], r["fy_n"], r["fz_n"], r["gripper_n"]) == (0.0, 0.0, 0.0, 0.0)
    assert motion.at(9.2)[2] != BUTTON_ENGAGE
