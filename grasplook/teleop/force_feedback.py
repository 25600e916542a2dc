"""The force renderer: one control step's outcome → one force reply for the haptic device.

`ForceRenderer.render(inputs)` runs once per accepted haptic packet, right after the control
step it answers, on plain data (`ForceInputs`) — no clocks, no I/O; time is the sender's
packet time, so a replayed packet stream renders the same forces. The fixtures themselves
are pure functions (teleop.fixtures); this module adds what needs memory:

- the handle velocity (finite difference of packet positions, low-pass filtered) for the
  dampers;
- ramps, so nothing steps: after engaging every force fades in over `ramp_s`; the
  following spring and the grasp force each fade in and out over `ramp_s` as their
  condition comes and goes (the wall needs none: it grows from zero with the depth);
- the caps: each fixture's `max_force_n`, then the global `max_force_n` on the sum
  (always below the Omega.7's 12 N).

Safety (docs/safety.md): the force is **zero at once** — not ramped — on the first packet
that is not engaged (dead-man released, stale input, source change, robot fault, stop);
the ramp state is reset, so re-engaging fades in again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from grasplook.haptic.force_reply import FLAG_CLAMPED, FLAG_ENGAGED, FLAG_FOLLOWING, ZERO_FORCE, ForceReply
from grasplook.teleop.fixtures import ZERO, base_to_haptic, cap, grasp_force, penetration_base, spring_force, wall_force
from grasplook.teleop.force_settings import ForceFeedbackSettings
from grasplook.teleop.workspace import Vec3, Workspace

VELOCITY_FILTER_S = 0.004  # first-order low-pass on the finite-difference velocity
MAX_PACKET_GAP_S = 0.1     # a longer gap between packets restarts the velocity estimate
MAX_RAMP_DT_S = 0.02       # the most one packet may advance a ramp: after a pause (a host stall,
                           # a late packet) the force goes on fading, it does not step


@dataclass(frozen=True, slots=True)
class ForceInputs:
    """What one control step left behind, as the renderer needs it."""

    seq: int                        # the answered packet's sequence number
    t_s: float                      # the packet's own time (sender clock)
    handle_m: Vec3                  # handle position, haptic frame
    engaged: bool                   # the control loop is engaged after this step
    following: bool = False         # this step's target went to the robot
    clamped: bool = False           # the workspace moved this step's target
    limit: str | None = None        # another reason the arm cannot follow: rate_limited, ik_unreachable, …
    raw_target_base_m: Vec3 | None = None  # mapped target before the workspace clamp
    commanded_base_m: Vec3 | None = None   # the target after clamp and speed limit
    actual_base_m: Vec3 | None = None      # where the tool actually is (measured joints)
    haptic2base_rotation: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    scale: float = 1.0
    locks: tuple[str, ...] = ()
    gripper_command: float = 0.0    # operator's squeeze, closed fraction 0…1
    gripper_position: float | None = None  # the gripper's reported position, closed fraction
    gripper_object: bool = False    # the gripper reports an object held
    local_walls: bool = False       # the sender renders the walls itself (teleop/wall_model.py): leave them out


@dataclass(frozen=True, slots=True)
class RenderedForce:
    """The reply plus its parts (haptic frame, N) for the twin and recordings."""

    reply: ForceReply
    wall_n: Vec3 = ZERO
    following_n: Vec3 = ZERO
    gain: float = 0.0               # engage ramp 0…1


def _slew(value: float, target: float, step: float) -> float:
    return min(target, value + step) if target > value else max(target, value - step)


class ForceRenderer:
    def __init__(self, settings: ForceFeedbackSettings, workspace: Workspace) -> None:
        self.settings = settings
        self.workspace = workspace
        self.last: RenderedForce | None = None
        self._reset()

    def _reset(self) -> None:
        self._gain = 0.0          # engage ramp
        self._following_on = 0.0  # following-spring ramp
        self._grasp_on = 0.0      # grasp ramp
        self._last_t_s: float | None = None
        self._last_handle: Vec3 | None = None
        self._velocity: Vec3 = ZERO

    def _zero(self, inputs: ForceInputs) -> RenderedForce:
        self._reset()
        flags = FLAG_ENGAGED if inputs.engaged else 0
        rendered = RenderedForce(ForceReply(inputs.seq, ZERO_FORCE, 0.0, flags))
        self.last = rendered
        return rendered

    def _step_time(self, inputs: ForceInputs) -> float:
        """Seconds since the previous packet (0 for the first), updating the velocity estimate."""
        last_t, last_h = self._last_t_s, self._last_handle
        self._last_t_s, self._last_handle = inputs.t_s, inputs.handle_m
        if last_t is None or last_h is None:
            return 0.0
        dt = inputs.t_s - last_t
        if not 0.0 < dt <= MAX_PACKET_GAP_S:
            self._velocity = ZERO
            return 0.0 if dt <= 0.0 else MAX_PACKET_GAP_S
        raw = tuple((inputs.handle_m[i] - last_h[i]) / dt for i in range(3))
        alpha = dt / (VELOCITY_FILTER_S + dt)
        v = self._velocity
        self._velocity = (v[0] + alpha * (raw[0] - v[0]), v[1] + alpha * (raw[1] - v[1]),
                          v[2] + alpha * (raw[2] - v[2]))
        return dt

    def render(self, inputs: ForceInputs) -> RenderedForce:
        s = self.settings
        if not s.enabled or not inputs.engaged:
            return self._zero(inputs)
        dt = self._step_time(inputs)
        ramp_step = min(dt, MAX_RAMP_DT_S) / s.ramp_s
        self._gain = _slew(self._gain, 1.0, ramp_step)
        v = self._velocity
        to_haptic = (inputs.haptic2base_rotation, inputs.scale, inputs.locks)

        wall = ZERO
        if s.workspace.enabled and inputs.raw_target_base_m is not None and not inputs.local_walls:
            depth_base = penetration_base(self.workspace, inputs.raw_target_base_m)
            if depth_base != ZERO:
                depth_haptic = base_to_haptic(depth_base, *to_haptic)
                wall = cap(wall_force(depth_haptic, v, s.workspace.stiffness_n_m, s.workspace.damping_n_s_m),
                           s.workspace.max_force_n)

        limited = inputs.clamped or inputs.limit is not None
        self._following_on = _slew(self._following_on, 1.0 if limited and s.following.enabled else 0.0, ramp_step)
        following = ZERO
        if self._following_on > 0.0 and inputs.actual_base_m is not None and inputs.commanded_base_m is not None:
            # The part of the following error the wall does not already render: from where the
            # handle asks the arm to be (inside the workspace) to where the arm is.
            a, c = inputs.actual_base_m, inputs.commanded_base_m
            error_haptic = base_to_haptic((a[0] - c[0], a[1] - c[1], a[2] - c[2]), *to_haptic)
            spring = cap(spring_force(error_haptic, v, s.following.stiffness_n_m, s.following.damping_n_s_m),
                         s.following.max_force_n)
            on = self._following_on
            following = (spring[0] * on, spring[1] * on, spring[2] * on)

        g = self._gain
        total = cap((g * (wall[0] + following[0]), g * (wall[1] + following[1]), g * (wall[2] + following[2])),
                    s.max_force_n)

        grasping = s.grasp.enabled and inputs.gripper_object
        self._grasp_on = _slew(self._grasp_on, 1.0 if grasping else 0.0, ramp_step)
        gripper_n = 0.0
        if self._grasp_on > 0.0:
            squeeze_n = min(grasp_force(inputs.gripper_command, inputs.gripper_position, True, s.grasp.stiffness_n),
                            s.grasp.max_force_n)
            gripper_n = min(self._gain * self._grasp_on * squeeze_n, s.max_gripper_force_n)

        flags = FLAG_ENGAGED | (FLAG_FOLLOWING if inputs.following else 0) | (FLAG_CLAMPED if inputs.clamped else 0)
        if not all(math.isfinite(c) for c in total) or not math.isfinite(gripper_n):
            return self._zero(inputs)  # never send what we cannot vouch for
        rendered = RenderedForce(ForceReply(inputs.seq, total, gripper_n, flags), wall, following, self._gain)
        self.last = rendered
        return rendered
