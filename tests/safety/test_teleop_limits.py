"""The daemon's own joint targets against its limits, from the outside (docs/safety.md,
"Motion limits in time, and engaging without a jump").

The daemon runs in-process with the mock robot and gripper on loopback; haptic packets go
over UDP and twin commands over the websocket. What is checked is what the daemon hands
its RTDE driver (every `servo_to` call, stamped with the monotonic clock on arrival), and
for the speed must-show, the mock arm's own joint speeds.
"""

import asyncio
import itertools
import json
import math
import random
import time

import pytest
from websockets.asyncio.client import connect

from grasplook.config import load_settings
from grasplook.haptic.packet import BUTTON_ENGAGE
from grasplook.kinematics import get_model, rotvec_to_rows, rows_to_rotvec, tcp2base
from tests.e2e.daemon import EPHEMERAL
from tests.safety.conftest import running_harness, twin_state

pytestmark = pytest.mark.slow

# A loaded test machine can stall the event loop past the 0.1 s defaults; these tests are
# about the limits, not the watchdogs (tests/safety/test_safety.py has those).
PATIENT = {"GRASPLOOK_ROBOT__WATCHDOG_S": "1.0", "GRASPLOOK_HAPTIC__STALE_S": "1.0"}
OPEN_WORKSPACE = {**PATIENT, "GRASPLOOK_WORKSPACE__KEEPOUT_RADIUS_M": "0.0"}
TIME_TOL_S = 1e-6  # the daemon reads its clock after each target left; we read ours before it leaves


class TargetLog:
    """Every joint target the daemon hands its RTDE driver: (monotonic s, q_rad, the robot
    state package of that cycle)."""

    def __init__(self, app) -> None:
        self.records: list = []
        driver = app.robot
        original = driver.servo_to

        def servo_to(q_rad):
            self.records.append((time.monotonic(), tuple(q_rad), driver.state))
            return original(q_rad)

        driver.servo_to = servo_to

    def since(self, t0_s: float) -> list:
        return [r for r in self.records if r[0] >= t0_s]


def joint_limits(app) -> list[float]:
    return [v * app.settings.robot.joint_speed_fraction for v in app.model.max_joint_speed_rad_s]


def assert_steps_within_limits(app, records, tool_speed_m_s=None) -> dict:
    """Each commanded step within limit × elapsed; at most one target per controller cycle."""
    limits = joint_limits(app)
    tool_speed_m_s = tool_speed_m_s or app.settings.workspace.max_tool_speed_m_s
    worst_joint = worst_tool = 0.0
    for (t0, q0, s0), (t1, q1, s1) in itertools.pairwise(records):
        dt = t1 - t0 + TIME_TOL_S
        assert s1 is not s0, "two joint targets in one controller cycle"
        for i in range(6):
            worst_joint = max(worst_joint, abs(q1[i] - q0[i]) / (limits[i] * dt))
            assert abs(q1[i] - q0[i]) <= limits[i] * dt + 1e-9, (i, q0, q1, dt)
        step_m = math.dist(app.tcp.pose(q0)[:3], app.tcp.pose(q1)[:3])
        worst_tool = max(worst_tool, step_m / (tool_speed_m_s * dt))
        assert step_m <= tool_speed_m_s * dt + 1e-9, (step_m, dt)
    return {"worst_joint_fraction": worst_joint, "worst_tool_fraction": worst_tool}


def handle_for(app, base_m) -> tuple:
    """The handle displacement (haptic frame) that moves the target by base_m (base frame)."""
    rows, scale = app.settings.mapping.haptic2base_rotation, app.settings.mapping.scale
    return tuple(sum(rows[j][i] * base_m[j] for j in range(3)) / scale for i in range(3))  # Rᵀ · base / scale


def inward(app) -> tuple:
    """Unit vector, base frame, horizontal, from the tool toward the base's Z axis."""
    x, y, _ = app.tcp.pose(app.robot.state.q_rad)[:3]
    r = math.hypot(x, y)
    return (-x / r, -y / r, 0.0)


def toward_base_axis(app, distance_m: float) -> tuple:
    """Handle displacement that moves the target `distance_m` toward the base's Z axis."""
    return handle_for(app, tuple(c * distance_m for c in inward(app)))


def circle_through_the_singular_side(app, radius_m: float = 0.1):
    """path(u): one horizontal circle of the target starting at the tool, reaching radius_m
    away from the base's axis (toward full reach), then toward it (the shoulder singularity)."""
    i = inward(app)
    t = (-i[1], i[0], 0.0)

    def path(u: float) -> tuple:
        a = 2 * math.pi * u
        return handle_for(app, tuple(radius_m * ((1 - math.cos(a)) * t[k] - math.sin(a) * i[k]) for k in range(3)))
    return path


async def send_packets(haptic, path, duration_s: float, rate_hz: float, *, jitter: bool = False, seed: int = 0,
                       buttons: int = BUTTON_ENGAGE, gripper: float = 0.0) -> int:
    """path(u), u in [0, 1], at rate_hz: evenly spaced, or with Poisson gaps (bursts and pauses)."""
    rng = random.Random(seed)
    n = max(1, int(duration_s * rate_hz))
    start = time.monotonic()
    due = 0.0
    for k in range(n + 1):
        haptic.send(path(k / n), buttons, gripper)
        due += rng.expovariate(rate_hz) if jitter else 1.0 / rate_hz
        delay = start + due - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
    return n + 1


async def command(url: str, **message) -> None:
    async with connect(url) as ws:
        await asyncio.wait_for(ws.recv(), 2)  # hello
        await ws.send(json.dumps({"type": "command", "id": 1, **message}))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            reply = json.loads(await asyncio.wait_for(ws.recv(), 2))
            if reply["type"] in ("ack", "error") and reply.get("id") == 1:
                assert reply["type"] == "ack", reply
                return
    raise AssertionError(f"no ack for {message}")


@pytest.mark.parametrize("jitter", [False, True], ids=["clean", "jittered"])
@pytest.mark.parametrize("rate_hz", [250, 500, 1000, 2000])
async def test_commanded_steps_stay_within_limit_times_elapsed(tmp_path, rate_hz, jitter):
    async with running_harness(tmp_path, **OPEN_WORKSPACE) as h:
        log = TargetLog(h.app)
        await h.release()
        path = circle_through_the_singular_side(h.app)  # ~0.5 m/s, into the singular zone and out to reach
        accepted = h.app.tracker.accepted
        t0 = time.monotonic()
        sent = await send_packets(h.haptic, path, 1.2, rate_hz, jitter=jitter, seed=rate_hz)
        elapsed = time.monotonic() - t0
        records = log.since(t0)
        cycles = len({id(r[2]) for r in records})
        assert h.app.tracker.accepted - accepted >= 0.2 * sent  # packets did arrive (UDP drops some when loaded)
        assert len(records) > 30 and cycles == len(records)
        assert len(records) <= elapsed * h.app.model.rtde_rate_hz * 1.1 + 2  # one per controller cycle at most
        worst = assert_steps_within_limits(h.app, records)
        assert max(worst.values()) > 0.8  # the test drove the arm at one of its limits


@pytest.mark.parametrize("rate_hz", [500, 1000])
async def test_toward_a_singularity_joint_speeds_stay_within_the_limit(tmp_path, rate_hz):
    async with running_harness(tmp_path, **OPEN_WORKSPACE) as h:
        log = TargetLog(h.app)
        await h.release()
        across = toward_base_axis(h.app, 0.5)
        t0 = h.controller_time()
        t0_s = time.monotonic()
        await send_packets(h.haptic, lambda u: tuple(c * min(1.0, 1.5 * u) for c in across), 3.0, rate_hz)
        limits = joint_limits(h.app)
        measured = [max(abs(s.qd_rad_s[i]) for s in h.mock_robot.history() if s.t_s >= t0) for i in range(6)]
        for i in range(6):
            assert measured[i] <= limits[i] * 1.15, (i, measured, limits)
        assert max(measured[i] / limits[i] for i in range(6)) > 0.3  # it did move, fast
        assert h.app.control.engaged, h.app.control.hold_reason
        assert h.app.control.outcome.limit == "singularity"
        # the hand stays where the stroke ended while the twin is read (not gone: stale in 1 s)
        hold = asyncio.create_task(send_packets(h.haptic, lambda u: across, 5.0, rate_hz))
        try:
            state = await twin_state(h.endpoints.twin_url, lambda m: m["teleop"]["engaged"])
        finally:
            hold.cancel()
        assert state["teleop"]["following"] is False and state["teleop"]["limit"] == "singularity"
        assert state["teleop"]["following_error_m"] > 0.05
        assert_steps_within_limits(h.app, log.since(t0_s))


async def test_first_packet_with_the_button_held_does_not_move(harness):
    q0 = harness.q()
    await harness.haptic.play(lambda u: (-0.03 * u, 0.0, 0.0), 0.5)  # held from the very first packet
    await asyncio.sleep(0.1)
    assert not harness.app.control.engaged and harness.app.control.counters["commands"] == 0
    assert max(abs(a - b) for a, b in zip(harness.q(), q0)) < 1e-9
    await harness.release((-0.03, 0.0, 0.0))
    await harness.play_engaged(lambda u: (-0.03 - 0.02 * u, 0.0, 0.0), 0.5)
    assert harness.app.control.engaged
    assert max(abs(a - b) for a, b in zip(harness.q(), q0)) > 0.01


async def test_gripper_follows_while_the_arm_is_held_at_an_unreachable_target(tmp_path):
    env = {**OPEN_WORKSPACE, "GRASPLOOK_WORKSPACE__RADIUS_M": "2.0", "GRASPLOOK_WORKSPACE__FLOOR_Z_M": "-1.0"}
    async with running_harness(tmp_path, **env) as h:
        await h.release()
        away = toward_base_axis(h.app, -0.6)  # 0.6 m outward: beyond reach
        await h.haptic.play(lambda u: tuple(c * u for c in away), 0.3)
        await h.haptic.play(lambda u: away, 2.5)  # the arm closes in at its limits, then holds
        assert not h.app.control.outcome.sent
        control = h.app.control
        assert control.engaged and control.outcome.limit == "out_of_reach", (
            control.hold_reason, control.outcome, h.mock_robot.event_kinds())
        q_held = h.q()
        assert h.app.gripper.state.position_fraction is None or h.app.gripper.state.position_fraction < 0.1
        play = asyncio.create_task(h.haptic.play(lambda u: away, 3.0, gripper=1.0))  # close, arm still held
        try:
            await h.wait_for(lambda: (h.app.gripper.state.position_fraction or 0.0) > 0.9, 2.5, "gripper closed")
            assert h.app.control.gripper_command == 1.0
            state = await twin_state(h.endpoints.twin_url, lambda m: m["teleop"]["engaged"], 1.0)
        finally:
            await play
        assert max(abs(a - b) for a, b in zip(h.q(), q_held)) < 1e-3  # the arm stayed held
        t = state["teleop"]
        assert t["following"] is False and t["limit"] == "out_of_reach" and t["following_error_m"] > 0.1


def _start_tcp2base(env: dict):
    settings = load_settings(None, environ={**EPHEMERAL, **env})
    model = get_model(settings.robot.model)
    tcp2flange = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    for i in range(3):
        tcp2flange[i][3] = settings.robot.tcp2flange_m[i]
    import numpy as np

    return tcp2base(model, settings.mock.robot_start_q_rad, np.array(tcp2flange))


def _angle_between(a, b) -> float:
    m = [[sum(a[k][i] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    return math.sqrt(sum(v * v for v in rows_to_rotvec(m)))


async def test_engage_with_tool_rotvec_turns_no_faster_than_the_ramp(tmp_path):
    start = _start_tcp2base({})
    r0 = start[:3, :3].tolist()
    tilt = rotvec_to_rows(0.6, 0.0, 0.0)  # 0.6 rad about the tool's x axis
    goal = [[sum(r0[i][k] * tilt[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    rotvec = rows_to_rotvec(goal)
    async with running_harness(tmp_path, GRASPLOOK_MAPPING__TOOL_ROTVEC=json.dumps(list(rotvec)), **PATIENT) as h:
        log = TargetLog(h.app)
        ramp = h.app.settings.mapping.ramp_angular_speed_rad_s
        await h.release()
        t0 = time.monotonic()
        await h.haptic.play(lambda u: (0.0, 0.0, 0.0), 0.6 / ramp + 1.5)  # the handle stays still
        records = log.since(t0)
        p0 = h.app.tcp.pose(records[0][1])[:3]
        for (ta, qa, _), (tb, qb, _) in itertools.pairwise(records):
            ra, rb = h.app.tcp.rotation_rows(qa), h.app.tcp.rotation_rows(qb)
            assert _angle_between(ra, rb) <= ramp * (tb - ta + TIME_TOL_S) + 1e-9
            assert math.dist(h.app.tcp.pose(qb)[:3], p0) < 1e-6  # only the orientation moves
        assert _angle_between(h.app.tcp.rotation_rows(records[0][1]), r0) < ramp * 0.02  # first step small
        assert _angle_between(h.app.tcp.rotation_rows(records[-1][1]), goal) < 1e-6  # and it got there
        assert_steps_within_limits(h.app, records)


async def test_absolute_mode_engage_and_changes_while_engaged_move_no_faster_than_the_ramp(tmp_path):
    start = _start_tcp2base({})
    origin = [float(start[i, 3]) + d for i, d in enumerate((0.05, 0.0, 0.03))]
    env = {"GRASPLOOK_MAPPING__MODE": "absolute", "GRASPLOOK_MAPPING__ABSOLUTE_BASE_ORIGIN_M": json.dumps(origin),
           **PATIENT}
    async with running_harness(tmp_path, **env) as h:
        log = TargetLog(h.app)
        ramp = h.app.settings.mapping.ramp_speed_m_s
        handle = (-0.01, 0.0, 0.0)  # 3 cm, then 5 cm, away from the base
        await h.release(handle)
        t0 = time.monotonic()
        hold = asyncio.create_task(h.haptic.play(lambda u: handle, 5.0))
        await asyncio.sleep(2.0)  # engage: the ~7 cm to the absolute target ramps out
        await h.engaged_again()
        await h.wait_for(lambda: h.app.control.outcome.following, 2.0, "following")
        await command(h.endpoints.twin_url, command="set_scale", value=5)  # a 2 cm jump: ramped
        await asyncio.sleep(0.8)
        await command(h.endpoints.twin_url, command="set_locks", axes=["y"])
        await command(h.endpoints.twin_url, command="set_mode", value="clutch")
        await command(h.endpoints.twin_url, command="set_mode", value="absolute")
        await command(h.endpoints.twin_url, command="set_locks", axes=[])
        await hold
        records = log.since(t0)
        for (ta, qa, _), (tb, qb, _) in itertools.pairwise(records):
            step_m = math.dist(h.app.tcp.pose(qa)[:3], h.app.tcp.pose(qb)[:3])
            assert step_m <= ramp * (tb - ta + TIME_TOL_S) + 1e-9, (step_m, tb - ta)
        target = [origin[0], origin[1], origin[2]]
        rows = h.app.settings.mapping.haptic2base_rotation
        for i in range(3):
            target[i] += 5 * sum(rows[i][j] * handle[j] for j in range(3))
        assert math.dist(h.app.tcp.pose(records[-1][1])[:3], target) < 1e-4  # settled on the new target
        assert_steps_within_limits(h.app, records)
