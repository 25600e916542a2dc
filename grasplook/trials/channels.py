"""The recorded channels and the JSON Schema of each channel's messages.

Every message is one JSON object (MCAP message encoding ``json``, schema encoding
``jsonschema``), so Foxglove and ``mcap cat --json`` show it as is. Positions are in the robot
base frame, metres; rotations are rotation vectors, rad; ``t`` fields are seconds.
The MCAP log time of each message is the ``t_s`` the daemon passed to ``write()`` (its
monotonic clock), in nanoseconds.
"""

from __future__ import annotations

import json

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_BOOL = {"type": "boolean"}


def _vec(n: int, what: str) -> dict:
    return {"type": "array", "items": _NUM, "minItems": n, "maxItems": n, "description": what}


def _obj(title: str, properties: dict, required: list[str], description: str) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    }


SCHEMAS: dict[str, dict] = {
    "haptic": _obj(
        "grasplook.HapticSample",
        {
            "seq": _INT,
            "t": {"type": "number", "description": "sender timestamp, s"},
            "position_m": _vec(3, "handle position, haptic frame, m"),
            "gripper": {"type": "number", "description": "0 open … 1 closed"},
            "buttons": {"type": "integer", "description": "bit 0 engage, 1 trial toggle, 2/3 scale"},
            "source": {"type": "string", "description": "udp:HOST:PORT or tcp:HOST:PORT"},
            "force_n": _vec(3, "force reply sent for this packet, haptic frame, N"),
            "gripper_force_n": {"type": "number", "description": "gripper force reply, N"},
            "engaged": {"type": "boolean", "description": "the reply's engaged flag"},
            "following": {"type": "boolean", "description": "the reply's following flag (arm on the target)"},
        },
        ["seq", "t", "position_m", "gripper", "buttons"],
        "One accepted haptic packet, and the force reply that answered it.",
    ),
    "target": _obj(
        "grasplook.Target",
        {
            "position_m": _vec(3, "target tcp2base position, m"),
            "rotvec": _vec(3, "target tcp2base rotation vector, rad"),
            "q_rad": _vec(6, "the joint target sent to the robot this cycle, rad"),
            "engaged": _BOOL,
        },
        ["position_m", "engaged"],
        "The TCP target of one control cycle and the joint target sent for it.",
    ),
    "robot": _obj(
        "grasplook.RobotState",
        {
            "timestamp_s": {"type": "number", "description": "controller time (RTDE timestamp)"},
            "q_rad": _vec(6, "actual joint positions, rad"),
            "tcp_pose": _vec(6, "TCP pose p[x,y,z,rx,ry,rz] from the measured joints and the configured "
                                "tcp2flange, base frame"),
            "qd_rad_s": _vec(6, "actual joint speeds, rad/s"),
            "robot_mode": _INT,
            "safety_mode": _INT,
            "program_ready": {"type": "boolean", "description": "the control program runs and reads targets"},
        },
        ["q_rad", "tcp_pose"],
        "One RTDE data package.",
    ),
    "gripper": _obj(
        "grasplook.Gripper",
        {
            "command": {"type": "number", "description": "commanded closed fraction 0 … 1"},
            "position": {"type": "number", "description": "reported closed fraction 0 … 1"},
            "object_detected": _BOOL,
            "connected": _BOOL,
        },
        ["command"],
        "Gripper command and feedback, written on change.",
    ),
    "detections": _obj(
        "grasplook.Detections",
        {
            "objects": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "id": _INT,
                        "class": {"type": "string"},
                        "score": _NUM,
                        "position": _vec(3, "object centre, base frame, m"),
                        "distance_bbox": _NUM,
                        "distance_mask": _NUM,
                        "age": _NUM,
                        "visible": {"type": "boolean"},
                        "stale": {"type": "boolean"},
                    },
                    "required": ["class", "position"],
                },
            }
        },
        ["objects"],
        "The twin's objects list (docs/protocol.md), written when it changes.",
    ),
    "events": _obj(
        "grasplook.Event",
        {
            "event": {
                "type": "string",
                "enum": [
                    "engage", "disengage", "scale", "locks", "mode", "stop",
                    "trial_labels", "trial_start", "trial_stop", "trial_outcome", "note", "host_stall",
                ],
            },
            "value": {"description": "scale value, locks list, mode name"},
            "reason": {"type": "string"},
            "trial_id": {"type": "string"},
            "participant": {"type": "string"},
            "mode": {"type": "string", "description": "control mode label, e.g. camera / vr"},
            "attempt": _INT,
            "target_m": {"anyOf": [_vec(3, "target grasp point, base frame, m"), {"type": "null"}]},
            "target_class": {"type": ["string", "null"]},
            "outcome": {"type": "string", "enum": ["success", "fail", "abort"]},
            "note": {"type": "string"},
            "start_s": {"type": "number", "description": "host_stall: monotonic time the daemon last ran before it, s"},
            "duration_s": {"type": "number", "description": "host_stall: how long the daemon was not scheduled, s"},
            "kind": {"type": "string", "enum": ["vm", "guest"], "description": "host_stall: the host's steal time "
                     "accounts for it (vm), or not (guest: frozen or not scheduled here)"},
            "steal_s": {"type": ["number", "null"], "description": "host_stall: host steal time over it, per CPU, s"},
        },
        ["event"],
        "Teleoperation and trial events.",
    ),
    "twin_state": {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "grasplook.TwinState",
        "description": "A full twin state message (docs/protocol.md), optional, replayed verbatim.",
        "type": "object",
        "properties": {"type": {"const": "state"}, "seq": _INT, "t": _NUM, "robot": {"type": "object"}},
        "required": ["type", "robot"],
    },
}

#: The video channels (``video/<camera id>``): Foxglove's CompressedImage in its JSON encoding,
#: so Foxglove's Image panel shows them next to the robot data. ``timestamp`` is the capture
#: time on the daemon's monotonic clock (the MCAP log time, like every other channel).
COMPRESSED_IMAGE_SCHEMA: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "foxglove.CompressedImage",
    "description": "A compressed image (one recorded video frame).",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "title": "time", "description": "capture time",
                      "properties": {"sec": {"type": "integer", "minimum": 0},
                                     "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
        "frame_id": {"type": "string", "description": "the camera id"},
        "data": {"type": "string", "contentEncoding": "base64", "description": "the JPEG file"},
        "format": {"type": "string", "description": "image format: jpeg"},
    },
}
VIDEO_PREFIX = "video/"

#: A schema for channels the daemon adds later: any JSON object.
ANY_OBJECT_SCHEMA: dict = {"$schema": "https://json-schema.org/draft/2020-12/schema", "type": "object"}


def schema_bytes(channel: str) -> tuple[str, bytes]:
    """(schema name, schema JSON bytes) for a channel; unknown channels get ANY_OBJECT_SCHEMA."""
    if channel.startswith(VIDEO_PREFIX):
        schema = COMPRESSED_IMAGE_SCHEMA
    else:
        schema = SCHEMAS.get(channel, ANY_OBJECT_SCHEMA)
    name = schema.get("title", f"grasplook.{channel}")
    return name, json.dumps(schema, separators=(",", ":")).encode()
