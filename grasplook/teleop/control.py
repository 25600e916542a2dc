"""The control loop: latest valid haptic sample → mapped target → bounded step → joint target.

`ControlLoop.step()` runs on every accepted haptic packet, on every robot state package
and on a 100 Hz tick. It is plain synchronous code on floats and tuples: no awaits,
nothing that can block.

- **One joint target per controller cycle.** A joint target leaves at most once per robot
  state package (the controller's cycle): the first step of a cycle sends one, made from
  the newest haptic sample; packets later in the same cycle only update the sample, and the
  next cycle's step uses the newest. While engaged a target leaves every cycle, so the arm
  keeps closing in on a target it could not reach in one step.
- **Limits in time.** Each step is bounded by the tool and joint speed limits times the
  monotonic time since the previous joint target (teleop/motion.py), whatever the packet rate.

Safety rules (docs/safety.md):
- dead-man: the arm follows only while the engage button is held; release → hold;
- engaging needs a release then a press of the button, seen by this loop: from start-up
  and after any disengage (stale input, source change, robot fault, stop command), so a
  fault or a button held at start-up never starts motion by itself;
- engaging never moves the arm: the first target is the tool where it is; orientation,
  absolute-mode and scale / lock / mode jumps are ramped (mapping.py, motion.py);
- a target that fails IK, exceeds the joint speed limit or leaves the workspace is not
  sent as such: the arm goes as far as it can along the straight line toward it, or holds;
  `outcome` says whether it follows and why not;
- the gripper follows the operator while engaged, whether or not the arm can;
- `stop()` (the twin's stop button) halts the arm now, whatever the engage state;
- a disengage that a host stall caused (the daemon was not scheduled, or the host took the
  CPU the operator's sender ran on: stale input, or the servo program halted by its watchdog)
  is named ``host_stall`` (stall_names.py); it stops the arm like any other, and engaging
  again needs a release and a press.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, Sequence

from grasplook.haptic.packet import BUTTON_ENGAGE, BUTTON_SCALE_DOWN, BUTTON_SCALE_UP
from grasplook.haptic.tracker import HapticSample, HapticTracker
from grasplook.io.ur.rtde_fields import SafetyMode
from grasplook.teleop.mapping import SCALE_MAX, SCALE_MIN, WorkspaceMapper
from grasplook.teleop.motion import MotionStepper
from grasplook.teleop.outcome import FOLLOW_TOL_M, IDLE, ControlOutcome
from grasplook.teleop.stall_names import STALL_FAULTS, Stall, StallNames

_MOTION_SAFETY_MODES = (SafetyMode.NORMAL, SafetyMode.REDUCED)  # the arm may move in these
_ERROR_COUNTERS = {"velocity": "ik_velocity", "unreachable": "ik_unreachable", "joint_limit": "ik_joint_limit",
                   "singular": "singular_zone"}

log = logging.getLogger("grasplook.control")


class Robot(Protocol):
    @property
    def connected(self) -> bool: ...

    @property
    def state(self): ...  # a new object per controller cycle (RTDE data package)
    def servo_to(self, q_rad: Sequence[float]) -> object: ...
    def hold(self) -> None: ...


class Gripper(Protocol):
    def command(self, closed_fraction: float) -> None: ...


@dataclass(frozen=True, slots=True)
class TeleopEvent:
    t_s: float
    kind: str       # engage, disengage, stop, scale (trial button: grasplook.trials.TrialController)
    detail: str = ""


class ControlLoop:
    def __init__(self, *, tracker: HapticTracker, mapper: WorkspaceMapper, stepper: MotionStepper, robot: Robot,
                 tool_rotation_at: Callable[[tuple], tuple], tool_position_at: Callable[[tuple], tuple],
                 gripper: Gripper | None = None, gripper_threshold: float = 0.02,
                 fixed_tool_rotation: tuple | None = None,
                 on_event: Callable[[TeleopEvent], None] | None = None,
                 on_target: Callable[[float, tuple, tuple], None] | None = None,
                 on_outcome: Callable[[ControlOutcome], None] | None = None,
                 clock: Callable[[], float] | None = None,
                 stall_between: Callable[[float, float], Stall | None] | None = None,
                 stall_fault_min_s: float = 0.05,
                 vcpu_stall_between: Callable[[float, float, float], Stall | None] | None = None) -> None:
        self.tracker = tracker
        self.mapper = mapper
        self.stepper = stepper
        self.robot = robot
        self.gripper = gripper
        self.gripper_threshold = gripper_threshold
        self._tool_rotation_at = tool_rotation_at  # q_rad → 3×3 nested tuples, tcp2base rotation
        self._tool_position_at = tool_position_at  # q_rad → (x, y, z) tcp in base
        self._fixed_rotation = fixed_tool_rotation
        self._on_event = on_event
        self._on_target = on_target
        self._on_outcome = on_outcome
        # The joint-target clock: read when a step starts and again just after its target
        # left, so the time a step may use is never more than the time that really passed
        # between two targets. None: the step's now_s (tests with a simulated clock).
        self._clock = clock
        self.engaged = False
        self.hold_reason: str | None = "not_engaged"
        self.last_disengage: str | None = None  # why the newest disengage happened
        self.outcome: ControlOutcome = IDLE
        self._q_cmd: tuple | None = None
        self._p_cmd: tuple | None = None      # commanded TCP position, base frame, m
        self._r_cmd: tuple | None = None      # commanded TCP rotation, tcp2base rows
        self._r_goal: tuple | None = None     # the orientation held while engaged
        self._cmd_t_s = 0.0                   # when the last joint target left (or engage)
        self._cmd_cycle: object = None        # the robot state of the cycle that last got a target
        self._source: str | None = None
        self._armed = False         # set by a packet with the button released: a press may engage
        self._last_buttons = 0
        self._last_sample_seen: HapticSample | None = None
        self._gripper_sent: float | None = None
        self.software_enabled = True
        self.counters = {"ik_unreachable": 0, "ik_joint_limit": 0, "ik_velocity": 0, "clamped": 0,
                         "rate_limited": 0, "singular_zone": 0, "commands": 0, "held": 0, "host_stall": 0}
        self._stalls = StallNames(self.counters, stall_between=stall_between, vcpu_stall_between=vcpu_stall_between,
                                  fault_min_s=stall_fault_min_s)

    @property
    def target_m(self) -> tuple | None:
        """The operator's target for the TCP, base frame, m (None when not engaged)."""
        return self.outcome.target_tcp_base_m if self.engaged else None

    @property
    def tool_rotation(self) -> tuple | None:
        """The commanded tcp2base rotation (3×3 nested tuples)."""
        return self._r_cmd

    @property
    def gripper_command(self) -> float | None:
        """The last closed fraction sent to the gripper."""
        return self._gripper_sent

    # --- commands from the twin or buttons ----------------------------------------------
    def stop(self, reason: str = "stop_command") -> None:
        """Halt now, whatever the engage state; re-engaging needs a new press."""
        self._disengage(reason, time.monotonic())
        self.robot.hold()
        self._emit(time.monotonic(), "stop", reason)

    def set_software_enabled(self, enabled: bool) -> None:
        self.software_enabled = enabled
        if not enabled and self.engaged:
            self._disengage("software_disengage", time.monotonic())

    # --- the step ------------------------------------------------------------------------
    def step(self, now_s: float | None = None) -> None:
        now_s = time.monotonic() if now_s is None else now_s
        if self._stalls.pending:
            self._name_stale(now_s)
        sample = self.tracker.fresh(now_s)
        robot_state = self.robot.state
        if sample is None:
            if self.engaged:
                latest = self.tracker.latest
                silent_since_s = now_s - self.tracker.stale_s if latest is None else latest.received_s
                reason = self._stalls.stale(silent_since_s, now_s, self.tracker.stale_s)
                # stopped now in any case; a pending verdict is named when a CPU's steal can say
                self._disengage(reason or "haptic_stale", now_s, announce=reason is not None)
            return
        fault = self._robot_fault(robot_state)
        packet = sample.packet
        new_sample = sample is not self._last_sample_seen
        if new_sample:
            self._last_sample_seen = sample
            self._buttons(packet.buttons, now_s)
        pressed = bool(packet.buttons & BUTTON_ENGAGE)
        if self.engaged:
            if fault is not None:
                self._disengage(self._stalls.fault(fault, now_s), now_s)
                return
            if sample.source != self._source:
                self._disengage("source_change", now_s)
                return
            if not pressed or not self.software_enabled:
                self._disengage("released" if not pressed else "software_disengage", now_s)
                return
            if new_sample:
                self._gripper(packet.gripper)
            if robot_state is not self._cmd_cycle:  # the first step of this controller cycle
                self._command(sample, robot_state, now_s)
            return
        if not pressed:
            self._armed = True
            self.hold_reason = fault or "not_engaged"
            return
        if fault is not None:
            # the servo program a host stall halted is re-arming: still the stall's doing
            if not (self.hold_reason == "host_stall" and fault in STALL_FAULTS):
                self.hold_reason = fault
            self._armed = False  # pressed during a fault: a new press is needed once it clears
            return
        if self._armed and self.software_enabled:
            self._engage(sample, robot_state, now_s)
            self._gripper(packet.gripper)

    def _robot_fault(self, robot_state) -> str | None:
        if not self.robot.connected or robot_state is None:
            return "robot_disconnected"
        if robot_state.safety_mode not in _MOTION_SAFETY_MODES:
            return "robot_safety_stop"
        if not robot_state.program_ready:
            return "program_not_ready"
        return None

    def _engage(self, sample: HapticSample, robot_state, now_s: float) -> None:
        """Take the arm where it is: nothing is sent now; the first target leaves next cycle."""
        if self._stalls.pending:  # the disengage before it is named first, in order
            self._name_stale(now_s, final=True)
        q = tuple(robot_state.q_rad)
        self._q_cmd = q
        self._r_cmd = self._tool_rotation_at(q)
        self._r_goal = self._fixed_rotation or self._r_cmd  # a fixed orientation is turned to at the ramp speed
        tcp_m = tuple(self._tool_position_at(q))
        self._p_cmd = tcp_m
        self._cmd_t_s = now_s if self._clock is None else self._clock()
        self._cmd_cycle = robot_state
        self.mapper.engage(sample.packet.position_m, tcp_m, self._cmd_t_s)
        self._source = sample.source
        self.engaged = True
        self._armed = False
        self.hold_reason = None
        self._publish(ControlOutcome(now_s, True, True, None, False, False, tcp_m, tcp_m, 0.0, q))
        log.info("engaged (source %s, scale %d, locks %s)", sample.source, self.mapper.scale, list(self.mapper.locks))
        self._emit(now_s, "engage", sample.source)

    def _name_stale(self, now_s: float, final: bool = False) -> None:
        """Announce the pending stale disengage once it is named (stall_names.py)."""
        named = self._stalls.name_pending(now_s, final)
        if named is not None:
            reason, disengaged_s = named
            if reason == "host_stall" and self.hold_reason == "haptic_stale":
                self.hold_reason = reason
            self._announce(reason, disengaged_s)

    def _disengage(self, reason: str, now_s: float, announce: bool = True) -> None:
        self.hold_reason = reason
        self._armed = reason == "released"
        if not self.engaged:
            return
        self.engaged = False
        self.mapper.disengage()
        self._source = None
        self.robot.hold()
        self._publish(ControlOutcome(now_s, False, False, None, False, False, None, self._p_cmd, 0.0, self._q_cmd))
        if announce:
            self._announce(reason, now_s)

    def _announce(self, reason: str, disengaged_s: float) -> None:
        """The disengage in the log, ``last_disengage`` and the events, at its own time."""
        self.last_disengage = reason
        log.info("disengaged: %s", reason)
        self._emit(disengaged_s, "disengage", reason)

    def _command(self, sample: HapticSample, robot_state, now_s: float) -> None:
        """One bounded step toward the operator's target (at most one per controller cycle)."""
        self._cmd_cycle = robot_state
        clock = self._clock
        t_s = now_s if clock is None else clock()
        mapped = self.mapper.map(sample.packet.position_m, t_s)
        if mapped.clamped:
            self.counters["clamped"] += 1
        p_cmd, r_cmd, q_cmd, r_goal = self._p_cmd, self._r_cmd, self._q_cmd, self._r_goal
        assert p_cmd is not None and r_cmd is not None and q_cmd is not None and r_goal is not None  # set at engage
        result = self.stepper.step(p_cmd, r_cmd, q_cmd, mapped.position_m, r_goal, t_s - self._cmd_t_s)
        if result.error is not None:
            self.counters[_ERROR_COUNTERS[result.error]] += 1
        elif result.limit == "speed":
            self.counters["rate_limited"] += 1
        q = result.q_rad
        sent = q is not None
        if q is not None:
            self._q_cmd, self._p_cmd, self._r_cmd = q, result.position_m, result.rotation
            self.robot.servo_to(q)
            self._cmd_t_s = now_s if clock is None else clock()  # read after the target left
            self.mapper.commit(self._cmd_t_s)
            self.counters["commands"] += 1
            if self._on_target is not None:
                self._on_target(now_s, result.position_m, q)
        else:
            self.counters["held"] += 1
        target, p = mapped.target_m, self._p_cmd
        assert p is not None
        error_m = math.sqrt((target[0] - p[0]) ** 2 + (target[1] - p[1]) ** 2 + (target[2] - p[2]) ** 2)
        limit = result.limit
        if result.error is None and mapped.clamped:
            limit = "workspace"
        if limit is None and (error_m > FOLLOW_TOL_M or self._r_cmd is not self._r_goal):
            limit = "speed"  # not there yet: closing in at the speed limits
        self._publish(ControlOutcome(now_s, True, limit is None, limit, mapped.clamped, sent, target, p, error_m,
                                     self._q_cmd))

    def _publish(self, outcome: ControlOutcome) -> None:
        self.outcome = outcome
        if self._on_outcome is not None:
            self._on_outcome(outcome)

    def _gripper(self, closed_fraction: float) -> None:
        gripper = self.gripper
        if gripper is None:
            return
        if not getattr(gripper, "connected", True):
            self._gripper_sent = None  # sent again once it is back
            return
        last = self._gripper_sent
        if last is None or abs(closed_fraction - last) >= self.gripper_threshold or (
                closed_fraction in (0.0, 1.0) and closed_fraction != last):
            self._gripper_sent = closed_fraction
            gripper.command(closed_fraction)

    def _buttons(self, buttons: int, now_s: float) -> None:
        rising = buttons & ~self._last_buttons
        self._last_buttons = buttons
        if rising & BUTTON_SCALE_UP and self.mapper.scale < SCALE_MAX:
            self.mapper.set_scale(self.mapper.scale + 1)
            self._emit(now_s, "scale", str(self.mapper.scale))
        if rising & BUTTON_SCALE_DOWN and self.mapper.scale > SCALE_MIN:
            self.mapper.set_scale(self.mapper.scale - 1)
            self._emit(now_s, "scale", str(self.mapper.scale))

    def _emit(self, t_s: float, kind: str, detail: str = "") -> None:
        if self._on_event is not None:
            self._on_event(TeleopEvent(t_s, kind, detail))

    def status(self) -> dict:
        """The twin's `teleop` object (docs/protocol.md)."""
        o = self.outcome
        engaged = self.engaged
        target = o.target_tcp_base_m if engaged else None
        return {"engaged": engaged, "scale": self.mapper.scale, "locks": list(self.mapper.locks),
                "mode": self.mapper.mode, "hold_reason": self.hold_reason,
                "target": None if target is None else [round(v, 6) for v in target],
                "following": engaged and o.following, "limit": o.limit if engaged else None,
                "following_error_m": round(o.following_error_m, 6) if engaged else 0.0}
