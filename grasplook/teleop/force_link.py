"""Force feedback wired to the live parts: one accepted packet → one `ForceReply`.

`ForceLink.reply(sample)` runs in the haptic endpoint's callback right after the control
step for that packet. It reads the parts' latest snapshots — the control loop's engage
state and step outcome, the mapper's origins, the arm's measured joints, the gripper's
object report — into a `ForceInputs` and renders it (teleop/force_feedback.py).

The wall is computed from *this* packet's handle position through the mapping, not from
the control step's outcome: a joint target leaves at most once per controller cycle
(125 Hz on a CB3), while the wall must be rendered at the packet rate to stay stiff and
stable. The following spring uses the outcome's `limit` to know whether the arm can follow,
and the arm's *measured* TCP for where it is.

A UDP sender that flags ``BUTTON_LOCAL_WALLS`` renders the walls itself (model-mediated, no
round trip in that loop): its replies leave the wall out, and `wall_model_datagram` gives
the endpoint the GLW1 datagram it needs (teleop/wall_model.py) when the sender engages,
when the mapping or the walls change, and every `wall_model.PERIOD_S` of packet time.
"""

from __future__ import annotations

from typing import Callable, Sequence

from grasplook.haptic.force_reply import ForceReply
from grasplook.haptic.packet import BUTTON_LOCAL_WALLS
from grasplook.haptic.tracker import HapticSample
from grasplook.teleop import wall_model
from grasplook.teleop.fixtures import AXES
from grasplook.teleop.force_feedback import ForceInputs, ForceRenderer, RenderedForce
from grasplook.teleop.wall_model import WallModel
from grasplook.teleop.workspace import Vec3

# Outcome limits the following spring answers; "workspace" is the wall's.
FOLLOWING_LIMITS = frozenset({"singularity", "out_of_reach", "joint_limit", "speed"})


def _rotate(rows, v: Sequence[float]) -> list[float]:
    return [rows[i][0] * v[0] + rows[i][1] * v[1] + rows[i][2] * v[2] for i in range(3)]


class ForceLink:
    def __init__(self, renderer: ForceRenderer, *, control, mapper, haptic2base_rotation,
                 tool_position_at: Callable[[Sequence[float]], Vec3], robot, gripper=None) -> None:
        self.renderer = renderer
        self.control = control
        self.mapper = mapper
        self.haptic2base = tuple(tuple(float(v) for v in row) for row in haptic2base_rotation)
        self.tool_position_at = tool_position_at
        self.robot = robot
        self.gripper = gripper
        self._model_sent: WallModel | None = None   # the last GLW1 sent, and the packet time it went at
        self._model_sent_t_s = 0.0
        self.models_sent = 0

    @staticmethod
    def renders_walls_itself(sample: HapticSample) -> bool:
        return bool(sample.packet.buttons & BUTTON_LOCAL_WALLS) and sample.source.startswith("udp:")

    def _target(self, handle_m: Vec3) -> Vec3:
        raw = self.mapper.raw_target(handle_m)
        ox, oy, oz = getattr(self.mapper, "offset_m", (0.0, 0.0, 0.0))  # a ramping jump, when the mapper has one
        return (raw[0] + ox, raw[1] + oy, raw[2] + oz)

    def inputs(self, sample: HapticSample) -> ForceInputs:
        packet = sample.packet
        mapper = self.mapper
        if not (self.control.engaged and mapper.engaged):
            return ForceInputs(packet.seq, packet.t_s, packet.position_m, engaged=False)
        target = self._target(packet.position_m)
        inside = mapper.workspace.clamp(target)
        outcome = getattr(self.control, "outcome", None)
        limit = getattr(outcome, "limit", None)
        following = bool(getattr(outcome, "following", True))
        state = self.robot.state
        actual: Vec3 | None = None
        if state is not None:
            ax, ay, az = self.tool_position_at(state.q_rad)
            actual = (float(ax), float(ay), float(az))
        gripper_state = None if self.gripper is None else self.gripper.state
        return ForceInputs(
            packet.seq, packet.t_s, packet.position_m, engaged=True, following=following,
            clamped=inside != target, limit=limit if limit in FOLLOWING_LIMITS else None,
            raw_target_base_m=target, commanded_base_m=inside, actual_base_m=actual,
            haptic2base_rotation=self.haptic2base, scale=mapper.scale, locks=tuple(mapper.locks),
            gripper_command=packet.gripper,
            gripper_position=None if gripper_state is None else gripper_state.position_fraction,
            gripper_object=bool(gripper_state is not None and gripper_state.object_detected),
            local_walls=self.renders_walls_itself(sample))

    def wall_model_datagram(self, sample: HapticSample) -> bytes | None:
        """The GLW1 datagram to send after this packet's reply, or None (not due, not asked for)."""
        if not (self.renders_walls_itself(sample) and self.control.engaged and self.mapper.engaged):
            self._model_sent = None
            return None
        model = self.wall_model(sample)
        t_s = sample.packet.t_s
        if model.same_geometry(self._model_sent) and 0.0 <= t_s - self._model_sent_t_s < wall_model.PERIOD_S:
            return None
        self._model_sent, self._model_sent_t_s = model, t_s
        self.models_sent += 1
        return wall_model.encode(model)

    def wall_model(self, sample: HapticSample) -> WallModel:
        """The mapping and walls as they stand for this packet (the mapper must be engaged)."""
        packet, mapper, s = sample.packet, self.mapper, self.renderer.settings
        h, r, scale, locks = packet.position_m, self.haptic2base, float(mapper.scale), tuple(mapper.locks)
        target = self._target(h)
        offset = tuple(target[i] - (0.0 if AXES[i] in locks else scale * sum(r[i][j] * h[j] for j in range(3)))
                       for i in range(3))
        walls_on = s.enabled and s.workspace.enabled
        rows = tuple((row[0], row[1], row[2]) for row in r)
        return WallModel(packet.seq, scale, (rows[0], rows[1], rows[2]), (offset[0], offset[1], offset[2]), locks,
                         self.renderer.workspace, s.workspace.stiffness_n_m if walls_on else 0.0,
                         s.workspace.damping_n_s_m if walls_on else 0.0, s.workspace.max_force_n,
                         s.max_force_n, s.ramp_s)

    def reply(self, sample: HapticSample) -> ForceReply:
        return self.renderer.render(self.inputs(sample)).reply

    def status(self) -> dict:
        """The twin's `teleop.force`: the last reply, haptic and base frame (N)."""
        last: RenderedForce | None = self.renderer.last
        if last is None or not self.control.engaged:  # no packets while disengaged: nothing is applied
            return {"haptic_n": [0.0, 0.0, 0.0], "base_n": [0.0, 0.0, 0.0], "gripper_n": 0.0}
        f = last.reply.force_n
        return {"haptic_n": [round(v, 4) for v in f],
                "base_n": [round(v, 4) for v in _rotate(self.haptic2base, f)],
                "gripper_n": round(last.reply.gripper_force_n, 4)}
