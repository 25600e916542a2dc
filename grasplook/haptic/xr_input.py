"""A WebXR controller as the haptic handle: `xr_input` message ⇄ haptic packet and force reply, sans-I/O.

The browser sends the controller's grip position in the robot **base** frame (docs/xr.md has
the WebXR → base transform). The mapping expects the handle in the **haptic** frame, so the
position is turned back through ``haptic2base_rotation`` (a rotation: its inverse is its
transpose); the mapper turns it forward again, so scale, locks, clutch / absolute mode and
every limit apply exactly as for the Omega.7. The packet then goes through the same
`HapticTracker.offer` and control step as a UDP or TCP packet: one control path.

    gate = XrInputGate(tracker, haptic2base_rotation, on_sample)   # on_sample: the daemon's haptic callback
    reply = gate.handle(client_id, message, now_s)    # xr_feedback, or an error dict: dropped, with the reason
    gate.forget(client_id)                            # the connection closed
"""

from __future__ import annotations

from typing import Callable, Sequence

from grasplook.haptic.force_reply import ForceReply
from grasplook.haptic.packet import BUTTON_ENGAGE, HapticPacket
from grasplook.haptic.tracker import XR_SOURCE_PREFIX, HapticSample, HapticTracker

Rows = Sequence[Sequence[float]]  # 3×3 haptic2base rotation, rows


def xr_source(client_id: int) -> str:
    """The tracker's source name of one twin connection's controller stream."""
    return f"{XR_SOURCE_PREFIX}twin:{client_id}"


def base_to_haptic(position_base_m: Sequence[float], haptic2base_rotation: Rows) -> tuple[float, float, float]:
    """R^T · p: a base-frame vector in the haptic frame (R = haptic2base_rotation)."""
    r = haptic2base_rotation
    x, y, z = position_base_m
    return (r[0][0] * x + r[1][0] * y + r[2][0] * z,
            r[0][1] * x + r[1][1] * y + r[2][1] * z,
            r[0][2] * x + r[1][2] * y + r[2][2] * z)


def haptic_to_base(vector_haptic: Sequence[float], haptic2base_rotation: Rows) -> tuple[float, float, float]:
    """R · v: a haptic-frame vector in the base frame."""
    r = haptic2base_rotation
    x, y, z = vector_haptic
    return tuple(r[i][0] * x + r[i][1] * y + r[i][2] * z for i in range(3))  # type: ignore[return-value]


def to_packet(message, haptic2base_rotation: Rows) -> HapticPacket:
    """An already validated `XrInput` (twin/messages.py) as the haptic packet it stands for."""
    return HapticPacket(seq=message.seq, t_s=message.t,
                        position_m=base_to_haptic(message.position_m, haptic2base_rotation),
                        gripper=message.gripper, buttons=BUTTON_ENGAGE if message.engage else 0)


def feedback_message(reply: ForceReply, haptic2base_rotation: Rows) -> dict:
    """The `xr_feedback` message for one force reply (force in the base frame, as the hand feels it)."""
    return {"type": "xr_feedback", "seq": reply.seq,
            "force_n": [round(f, 4) for f in haptic_to_base(reply.force_n, haptic2base_rotation)],
            "gripper_n": round(reply.gripper_force_n, 4), "engaged": reply.engaged,
            "following": reply.following, "clamped": reply.clamped}


class XrInputGate:
    """The twin-websocket counterpart of the UDP/TCP endpoints' gate: packet → tracker → on_sample."""

    def __init__(self, tracker: HapticTracker, haptic2base_rotation: Rows,
                 on_sample: Callable[[HapticSample], ForceReply]) -> None:
        self.tracker = tracker
        self.rotation = haptic2base_rotation
        self.on_sample = on_sample

    def handle(self, client_id: int, message, now_s: float) -> dict:
        sample = self.tracker.offer(to_packet(message, self.rotation), xr_source(client_id), now_s)
        if sample is None:
            reason = self.tracker.last_drop
            hint = ("; the input device is haptic: send the command select_input xr first"
                    if reason == "not_selected_input" else "")
            return {"type": "error", "code": "rejected", "message": f"xr_input dropped: {reason}{hint}"}
        return feedback_message(self.on_sample(sample), self.rotation)

    def forget(self, client_id: int) -> None:
        self.tracker.forget_source(xr_source(client_id))
