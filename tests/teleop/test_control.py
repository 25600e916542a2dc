"""The control loop's safety rules, with the real kinematics and a recording stand-in robot."""

from dataclasses import dataclass, replace

import numpy as np
import pytest

from grasplook.haptic.packet import BUTTON_ENGAGE, BUTTON_SCALE_UP, BUTTON_TRIAL, HapticPacket
from grasplook.haptic.tracker import HapticTracker
from grasplook.kinematics import IKSolver, get_model, tcp2base
from grasplook.teleop.control import ControlLoop
from grasplook.teleop.mapping import WorkspaceMapper
from grasplook.teleop.motion import MotionStepper
from grasplook.teleop.stall_names import VCPU_STEAL_WAIT_S
from grasplook.teleop.workspace import Workspace

MODEL = get_model("ur3")
Q0 = (0.0, -1.9, 1.9, -1.571, -1.571, 0.0)
TCP2FLANGE = np.eye(4)
TCP2FLANGE[2, 3] = 0.174


@dataclass
class FakeState:
    q_rad: tuple = Q0
    safety_mode: int = 1
    program_ready: bool = True


class FakeRobot:
    def __init__(self):
        self.connected = True
        self.state = FakeState()
        self.targets = []
        self.holds = 0

    def cycle(self):
        """A new RTDE data package: the controller's next cycle."""
        self.state = replace(self.state)

    def servo_to(self, q):
        self.targets.append(tuple(q))

    def hold(self):
        self.holds += 1


class FakeGripper:
    def __init__(self):
        self.commands = []

    def command(self, closed_fraction):
        self.commands.append(closed_fraction)


def make_loop(locks=(), scale=3, policy="refuse", tool_speed=10.0, fixed_rotation=None, mode="clutch",
              speed_fraction=1.0, workspace=None, stall_between=None, vcpu_stall_between=None, **mapper_kw):
    robot = FakeRobot()
    tracker = HapticTracker(stale_s=0.1)
    ws = workspace or Workspace((0.0, 0.0, MODEL.d1), 0.45, 0.02, 0.12)
    mapper = WorkspaceMapper(haptic2base_rotation=((1, 0, 0), (0, 1, 0), (0, 0, 1)), scale=scale, locks=locks,
                             mode=mode, workspace=ws, **mapper_kw)
    solver = IKSolver(MODEL, tcp2flange=TCP2FLANGE, speed_scale=speed_fraction)
    stepper = MotionStepper(solver, ws, max_tool_speed_m_s=tool_speed, max_tool_angular_speed_rad_s=0.3,
                            velocity_policy=policy, max_dt_s=0.016)
    events = []
    gripper = FakeGripper()
    loop = ControlLoop(
        tracker=tracker, mapper=mapper, stepper=stepper, robot=robot, gripper=gripper,
        tool_rotation_at=lambda q: tuple(map(tuple, tcp2base(MODEL, q, TCP2FLANGE)[:3, :3])),
        tool_position_at=lambda q: tuple(tcp2base(MODEL, q, TCP2FLANGE)[:3, 3]),
        fixed_tool_rotation=fixed_rotation, on_event=events.append, stall_between=stall_between,
        vcpu_stall_between=vcpu_stall_between)
    return loop, robot, tracker, events, gripper


class Operator:
    def __init__(self, loop, tracker, source="udp:127.0.0.1:9"):
        self.loop, self.tracker, self.source = loop, tracker, source
        self.seq = 0
        self.t = 100.0

    def send(self, position=(0.0, 0.0, 0.0), buttons=BUTTON_ENGAGE, gripper=0.0, dt=0.002, source=None, cycle=True):
        """One packet; by default a controller cycle starts just before it (a target may leave)."""
        self.t += dt
        self.seq += 1
        if cycle:
            self.loop.robot.cycle()
        sample = self.tracker.offer(HapticPacket(self.seq, self.t, position, gripper, buttons),
                                    source or self.source, self.t)
        self.loop.step(self.t)
        return sample

    def engage(self, position=(0.0, 0.0, 0.0)):
        """Release, then press: engaged, nothing sent yet."""
        self.send(position, buttons=0)
        self.send(position)
        assert self.loop.engaged

    def resumes_held_then_engages(self, after_s):
        """The sender resumes ``after_s`` later with the button held: nothing resumes by itself;
        a release and a press engage."""
        self.t += after_s
        self.send()
        assert not self.loop.engaged
        self.engage()


def tcp_of(q):
    return tcp2base(MODEL, q, TCP2FLANGE)[:3, 3]


def test_follows_only_while_engaged_and_lands_on_the_mapped_target():
    loop, robot, tracker, events, _ = make_loop(scale=2)
    op = Operator(loop, tracker)
    start = tcp_of(Q0)
    op.send((0.0, 0.0, 0.0), buttons=0)
    assert robot.targets == [] and not loop.engaged
    for i in range(0, 51):
        op.send((0.0002 * i, 0.0, 0.0))
    assert loop.engaged and loop.outcome.following and loop.status()["following"] is True
    assert tcp_of(robot.targets[-1]) == pytest.approx(start + [0.02, 0.0, 0.0], abs=1e-9)
    rot = tcp2base(MODEL, robot.targets[-1], TCP2FLANGE)[:3, :3]
    assert rot == pytest.approx(tcp2base(MODEL, Q0, TCP2FLANGE)[:3, :3], abs=1e-9)  # orientation held
    n = len(robot.targets)
    op.send((0.02, 0.0, 0.0), buttons=0)
    assert not loop.engaged and robot.holds == 1 and len(robot.targets) == n
    assert [e.kind for e in events] == ["engage", "disengage"]


@dataclass
class Window:
    start_s: float
    end_s: float

    @property
    def duration_s(self):
        return self.end_s - self.start_s

    def describe(self):
        return f"{self.duration_s * 1e3:.0f} ms"


class Stalls:
    """Stand-in for daemon/stalls.py's stall_between: host stalls as windows."""

    def __init__(self):
        self.windows = []
        self.asked = []

    def add(self, start_s, end_s):
        self.windows.append(Window(start_s, end_s))

    def __call__(self, t0_s, t1_s):
        self.asked.append((t0_s, t1_s))
        return next((w for w in self.windows if w.end_s > t0_s and w.start_s <= t1_s), None)


def test_input_stale_because_of_a_host_stall_is_named_host_stall_and_still_needs_a_new_press():
    stalls = Stalls()
    loop, robot, tracker, events, _ = make_loop(stall_between=stalls)
    op = Operator(loop, tracker)
    op.engage()
    stalls.add(op.t + 0.001, op.t + 0.15)  # the daemon and the sender frozen together
    loop.step(op.t + 0.15)
    assert not loop.engaged and loop.hold_reason == "host_stall" and robot.holds == 1
    assert stalls.asked[-1] == (pytest.approx(op.t), pytest.approx(op.t + 0.15))
    assert [e.detail for e in events if e.kind == "disengage"] == ["host_stall"]
    assert loop.counters["host_stall"] == 1
    op.resumes_held_then_engages(after_s=0.15)


def test_stale_input_without_a_stall_is_still_the_operators():
    stalls = Stalls()
    stalls.add(0.0, 50.0)  # long before this operator's packets
    loop, robot, tracker, events, _ = make_loop(stall_between=stalls)
    op = Operator(loop, tracker)
    op.engage()
    loop.step(op.t + 0.2)
    assert loop.hold_reason == "haptic_stale" and loop.counters["host_stall"] == 0


class CpuSteal:
    """Stand-in for daemon/stalls.py's vcpu_stall_between: one CPU taken from ``start_s`` for
    ``stolen_s``, its steal visible (accounted) only from ``visible_s`` on."""

    def __init__(self, start_s=None, stolen_s=0.0, visible_s=0.0):
        self.start_s, self.stolen_s, self.visible_s = start_s, stolen_s, visible_s
        self.asked = []

    def __call__(self, t0_s, t1_s, min_steal_s):
        self.asked.append((t0_s, t1_s, min_steal_s))
        if self.start_s is None or t1_s < self.visible_s or self.start_s < t0_s - 0.05 or self.stolen_s < min_steal_s:
            return None
        return Window(self.start_s, self.start_s + self.stolen_s)


def test_input_stale_while_the_host_took_the_senders_cpu_is_named_host_stall_once_its_steal_shows():
    loop, robot, tracker, events, _ = make_loop(stall_between=Stalls(), vcpu_stall_between=(steal := CpuSteal()))
    op = Operator(loop, tracker)
    op.engage()
    # the sender's CPU taken for 110 ms from just after its last packet; the guest accounts the
    # steal when the CPU runs again, 0.12 s after: the daemon ran all along (no stall of its own)
    steal.start_s, steal.stolen_s, steal.visible_s = op.t + 0.001, 0.11, op.t + 0.12
    t_stale = op.t + 0.101
    loop.step(t_stale)
    assert not loop.engaged and robot.holds == 1  # stopped at once, as for any stale input
    assert loop.hold_reason == "haptic_stale" and [e for e in events if e.kind == "disengage"] == []
    assert steal.asked[-1][2] == pytest.approx(0.05)  # half of stale_s on one CPU
    loop.step(op.t + 0.13)  # (asked again at most every VCPU_STEAL_ASK_EVERY_S)
    assert loop.hold_reason == "host_stall" and loop.last_disengage == "host_stall"
    assert [(e.t_s, e.detail) for e in events if e.kind == "disengage"] == [(t_stale, "host_stall")]
    assert loop.counters["host_stall"] == 1
    op.resumes_held_then_engages(after_s=0.13)


def test_input_stale_with_no_cpu_taken_is_the_operators_after_the_wait():
    loop, robot, tracker, events, _ = make_loop(stall_between=Stalls(), vcpu_stall_between=(steal := CpuSteal()))
    op = Operator(loop, tracker)
    op.engage()
    t_stale = op.t + 0.101
    loop.step(t_stale)
    assert not loop.engaged and robot.holds == 1
    loop.step(t_stale + VCPU_STEAL_WAIT_S / 2)
    assert [e for e in events if e.kind == "disengage"] == []
    loop.step(t_stale + VCPU_STEAL_WAIT_S + 1e-6)
    assert [(e.t_s, e.detail) for e in events if e.kind == "disengage"] == [(t_stale, "haptic_stale")]
    assert loop.hold_reason == "haptic_stale" and loop.counters["host_stall"] == 0
    n = len(steal.asked)
    loop.step(t_stale + 1.0)
    assert len(steal.asked) == n  # named: not asked again


def test_an_engage_while_a_stale_disengage_is_unnamed_names_it_first():
    loop, robot, tracker, events, _ = make_loop(vcpu_stall_between=CpuSteal())
    op = Operator(loop, tracker)
    op.engage()
    op.t += 0.101
    loop.step(op.t)  # stale; not named yet
    op.engage()  # release and press within VCPU_STEAL_WAIT_S
    assert [e.kind for e in events] == ["engage", "disengage", "engage"]
    assert events[1].detail == "haptic_stale" and events[1].t_s <= events[2].t_s


def test_the_servo_program_halted_just_after_a_host_stall_is_named_host_stall():
    stalls = Stalls()
    loop, robot, tracker, events, _ = make_loop(stall_between=stalls)
    op = Operator(loop, tracker)
    op.engage()
    stalls.add(op.t, op.t + 0.06)  # shorter than stale_s: the watchdog tripped, the input did not
    robot.state = replace(robot.state, program_ready=False)
    op.send(cycle=False)
    assert loop.hold_reason == "host_stall" and not loop.engaged
    op.send()  # the button still held while the program re-arms: still the stall's doing
    assert loop.hold_reason == "host_stall"
    robot.state = replace(robot.state, program_ready=True)
    op.send()
    assert not loop.engaged  # re-armed, the button held all along: no motion until release + press
    op.engage()


def test_a_stall_too_short_to_trip_the_watchdog_does_not_take_the_blame():
    stalls = Stalls()
    loop, robot, tracker, events, _ = make_loop(stall_between=stalls)
    op = Operator(loop, tracker)
    op.engage()
    stalls.add(op.t, op.t + 0.02)
    robot.state = replace(robot.state, program_ready=False)
    op.send(cycle=False)
    assert loop.hold_reason == "program_not_ready"


def test_a_robot_fault_long_after_a_stall_keeps_its_name():
    stalls = Stalls()
    loop, robot, tracker, events, _ = make_loop(stall_between=stalls)
    op = Operator(loop, tracker)
    op.engage()
    stalls.add(op.t - 5.0, op.t - 4.9)
    robot.state = replace(robot.state, program_ready=False)
    op.send(cycle=False)
    assert loop.hold_reason == "program_not_ready"
    robot.state = replace(robot.state, program_ready=True, safety_mode=3)  # a protective stop is never a stall's
    op.send(buttons=0)
    op.send()
    assert loop.hold_reason == "robot_safety_stop"


def test_stale_input_disengages_and_needs_a_new_press():
    loop, robot, tracker, events, _ = make_loop()
    op = Operator(loop, tracker)
    op.engage()
    loop.step(op.t + 0.2)  # no packet for 200 ms
    assert not loop.engaged and loop.hold_reason == "haptic_stale" and robot.holds == 1
    op.t += 0.2
    op.send()  # input returns with the button still held: no motion
    assert not loop.engaged
    n = len(robot.targets)
    op.engage()
    op.send()
    assert len(robot.targets) == n + 1


def test_source_change_disengages():
    loop, robot, tracker, _, _ = make_loop()
    op = Operator(loop, tracker)
    op.engage()
    op.t += 0.15  # the first source goes quiet: another may take over, but not drive on
    op.send(source="udp:10.0.0.9:1")
    assert not loop.engaged and loop.hold_reason == "source_change"


def test_stop_halts_regardless_of_engage_and_requires_release():
    loop, robot, tracker, events, _ = make_loop()
    op = Operator(loop, tracker)
    op.engage()
    loop.stop()
    assert not loop.engaged and robot.holds >= 1 and events[-1].kind == "stop"
    n = len(robot.targets)
    op.send((0.01, 0, 0))
    assert len(robot.targets) == n
    loop.stop()  # also when not engaged
    assert robot.holds >= 2


def test_unreachable_target_goes_to_the_boundary_and_says_why():
    loop, robot, tracker, _, _ = make_loop(scale=5, policy="scale", tool_speed=0.25)
    loop.mapper.workspace = Workspace((0.0, 0.0, 0.0), 5.0, -5.0, 0.0)  # let the mapper ask the impossible
    loop.stepper.workspace = loop.mapper.workspace
    op = Operator(loop, tracker)
    op.engage()
    for _ in range(1500):  # 3 s toward a target 2.5 m away
        op.send((-0.5, 0.0, 0.0))
    assert loop.engaged
    o = loop.outcome
    assert not o.following and o.limit == "out_of_reach" and o.following_error_m > 1.0
    status = loop.status()
    assert status["following"] is False and status["limit"] == "out_of_reach"
    assert status["following_error_m"] == pytest.approx(o.following_error_m, abs=1e-6)
    reach = MODEL.a2 + MODEL.a3  # negative on UR: lengths along -x
    assert abs(reach) > 0
    _assert_bounded(robot.targets, 0.002, MODEL.max_joint_speed_rad_s)


def test_joint_velocity_refusal_holds():
    loop, robot, tracker, _, _ = make_loop(scale=5)
    op = Operator(loop, tracker)
    op.engage()
    op.send()
    safe = robot.targets[-1]
    op.send((0.03, 0.0, 0.0), dt=0.002)  # 15 cm in 2 ms: the tool speed allows 2 cm, the joints far less
    assert robot.targets[-1] == safe
    assert loop.counters["ik_velocity"] == 1
    assert loop.outcome.limit == "speed" and not loop.outcome.following


def test_robot_fault_disengages_and_blocks_engage():
    loop, robot, tracker, _, _ = make_loop()
    op = Operator(loop, tracker)
    op.engage()
    robot.state = FakeState(safety_mode=3)  # protective stop
    op.send()
    assert not loop.engaged and loop.hold_reason == "robot_safety_stop"
    robot.state = FakeState()
    op.send()
    assert not loop.engaged  # still held: needs a new press
    op.engage()
    robot.connected = False
    op.send()
    assert not loop.engaged and loop.hold_reason == "robot_disconnected"


def test_gripper_sent_on_change_only():
    loop, robot, tracker, _, gripper = make_loop()
    op = Operator(loop, tracker)
    op.send(buttons=0)
    for g in (0.0, 0.0, 0.005, 0.5, 0.5, 1.0, 1.0):
        op.send(gripper=g)
    assert gripper.commands == [0.0, 0.5, 1.0]


def test_scale_buttons_on_rising_edges():
    loop, robot, tracker, events, _ = make_loop(scale=3)
    op = Operator(loop, tracker)
    op.send(buttons=BUTTON_SCALE_UP)
    op.send(buttons=BUTTON_SCALE_UP)
    assert loop.mapper.scale == 4
    op.send(buttons=0)
    op.send(buttons=BUTTON_TRIAL)  # the trial button is the trial controller's, not the loop's
    assert [e.kind for e in events] == ["scale"]


def _assert_bounded(targets_with_or_without_t, dt_s, speeds):
    """Every step between consecutive targets within speed × dt (targets one cycle apart)."""
    for a, b in zip(targets_with_or_without_t, targets_with_or_without_t[1:]):
        for i in range(6):
            assert abs(b[i] - a[i]) <= speeds[i] * dt_s + 1e-12, (i, a, b)
