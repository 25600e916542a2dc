"""Twin websocket messages as pydantic models: the schema of docs/protocol.md.

Server → client messages are built as plain dicts on the hot path and these models describe
them (the JSON Schema in docs/schema/twin.schema.json is generated from them and from the
client → server models of twin/client_messages.py, which are re-exported here; tests
validate real server output against them).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from grasplook.twin.client_messages import (  # noqa: F401 (re-exported: the client side's names)
    COMMAND_NAMES,
    PROTOCOL_VERSION,
    READ_ONLY_COMMANDS,
    Auth,
    Axis,
    CameraCommand,
    Command,
    DeadmanCommand,
    DisengageCommand,
    EngageCommand,
    Finite,
    MessageError,
    MessageId,
    Metres,
    Ping,
    ResendProgramCommand,
    SelectInputCommand,
    SetLocksCommand,
    SetModeCommand,
    SetScaleCommand,
    StopCommand,
    TrialLabelsCommand,
    TrialOutcomeCommand,
    TrialStartCommand,
    TrialStopCommand,
    UnlockProtectiveStopCommand,
    XrInput,
    _Message,
    parse_client_message,
    validate_client_message,
)


# --- server → client -------------------------------------------------------------------
class KinematicsInfo(_Message):
    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float
    tcp2flange_m: tuple[float, float, float]


class Rates(_Message):
    twin_hz: float
    control_hz: float


class WorkspaceInfo(_Message):
    center_m: tuple[float, float, float]
    radius_m: float
    floor_z_m: float
    keepout_radius_m: float


class ControlInfo(_Message):
    token_required: bool
    authorized: bool


class CameraInfo(_Message):
    """One video stream. Its index in ``Hello.cameras`` is the camera index of its binary frames
    (header ``<4sHdd``: b"GLV1", camera index, capture time monotonic and wall clock, s; then a JPEG)."""

    id: str
    name: str
    width: int
    height: int
    fps: float
    available: bool
    reason: str | None = None


class ViewerInfo(_Message):
    standing_offset_m: tuple[float, float, float] = Field(
        description="the VR operator's standing point on the floor, base frame, m ([viewer])")
    class_size_m: dict[str, tuple[float, float]] = Field(
        {}, description="each class's real height and width, m (vision/classes.py): the viewer's 3D models")


class InputInfo(_Message):
    device: Literal["haptic", "xr"] = Field(description="the input device that may drive now (select_input)")
    stale_s: float = Field(description="an input stream silent this long disengages, s ([haptic] stale_s)")
    rate_hz: float = Field(description="xr_input messages accepted per second per client ([twin] input_rate_hz)")


class Hello(_Message):
    type: Literal["hello"]
    protocol: int
    server: str
    session_id: str
    robot_model: str
    kinematics: KinematicsInfo
    rates: Rates
    classes: list[str]
    workspace: WorkspaceInfo
    control: ControlInfo
    cameras: list[CameraInfo] = []
    viewer: ViewerInfo | None = None
    input: InputInfo | None = None


class RobotTwin(_Message):
    connected: bool
    q: list[float] = Field(min_length=6, max_length=6)
    tcp: list[float] = Field(min_length=6, max_length=6)
    gripper: float
    gripper_object: bool
    gripper_connected: bool
    mode: str
    safety: str
    program_ready: bool
    program_stopped_by_user: bool = False   # stopped on the robot; resend_program restarts it


class ForceTwin(_Message):
    """The force last sent to the haptic device (zero while not engaged), N."""

    haptic_n: list[float] = Field(min_length=3, max_length=3)  # haptic frame, as sent
    base_n: list[float] = Field(min_length=3, max_length=3)    # the same force in the base frame
    gripper_n: float


class TeleopTwin(_Message):
    engaged: bool
    scale: int
    locks: list[Axis]
    mode: Literal["clutch", "absolute"]
    target: list[float] | None = Field(description="the operator's target for the TCP, base frame, m (before the "
                                                   "workspace clamp); null when not engaged")
    hold_reason: str | None
    force: ForceTwin | None = None
    following: bool = Field(description="engaged and the arm is on the operator's target")
    limit: Literal["singularity", "out_of_reach", "joint_limit", "workspace", "speed"] | None = Field(
        description="why the arm is not following (null when following or not engaged)")
    following_error_m: Finite = Field(ge=0.0, description="distance from the operator's target to the commanded "
                                                          "tool, m (0 when not engaged)")
    input: Literal["haptic", "xr"] = Field("haptic", description="the input device that may drive (select_input)")


class ObjectTwin(_Message):
    id: int
    class_: str = Field(alias="class")
    score: float
    position: list[float] = Field(min_length=3, max_length=3)
    distance_bbox: float | None
    distance_mask: float | None
    age: float
    visible: bool = Field(description="inside the camera's latest view (false: the camera moved away)")
    stale: bool = Field(description="not detected for longer than [perception] stale_s")


class PerceptionTwin(BaseModel):
    model_config = ConfigDict(extra="allow")
    enabled: bool
    reason: str | None = None


class State(_Message):
    type: Literal["state"]
    seq: int
    t: float
    robot: RobotTwin
    teleop: TeleopTwin
    objects: list[ObjectTwin]
    perception: PerceptionTwin
    trial: dict | None = None


class CompactState(_Message):
    """``state`` in the compact encoding (``grasplook.msgpack``, docs/protocol.md): the fields that
    changed since the previous state on this connection (inside ``robot``, ``teleop``, ``perception``
    and ``trial`` too; a field that left: null) or, with ``full``, all of them; never ``objects``
    (they come in ``objects`` messages). A client merges it into the state it holds."""

    type: Literal["state"]
    seq: int
    t: float
    full: bool = Field(False, description="every field, not only the changed ones (once a second)")
    robot: dict[str, Any] | None = Field(None, description="the changed fields of State.robot")
    teleop: dict[str, Any] | None = Field(None, description="the changed fields of State.teleop")
    perception: dict[str, Any] | None = Field(None, description="the changed fields of State.perception")
    trial: dict[str, Any] | None = Field(None, description="the changed fields of State.trial; null: no trial")


class ObjectsMessage(_Message):
    """The tracked objects in the compact encoding: those that appeared or changed (and the ids that
    left), or with ``full`` all of them (once a second: the client replaces its table). ``age`` is
    each object's age at ``t``; a client adds the time since (the newest ``state.t`` minus ``t``)."""

    type: Literal["objects"]
    t: float = Field(description="the server's clock when these were current, s (as state.t)")
    full: bool = False
    objects: list[ObjectTwin]
    removed: list[int] = Field([], description="ids of objects that left")


class Ack(_Message):
    type: Literal["ack"]
    id: MessageId = None
    command: str


class ErrorReply(_Message):
    type: Literal["error"]
    id: MessageId = None
    code: Literal["bad_json", "bad_message", "unknown_command", "unauthorized", "rate_limited", "too_large",
                  "rejected"]
    message: str


class XrFeedback(_Message):
    """The answer to an accepted xr_input: the force reply of the haptic path (docs/protocol.md,
    Force reply) for the controller's vibration. A dropped xr_input gets an error instead."""

    type: Literal["xr_feedback"]
    seq: int = Field(description="the answered xr_input's seq")
    force_n: list[float] = Field(min_length=3, max_length=3, description="force on the hand, base frame, N")
    gripper_n: float
    engaged: bool
    following: bool
    clamped: bool


class Pong(_Message):
    type: Literal["pong"]
    id: MessageId = None
    client_t: float | None = None
    server_t: float


SERVER_MESSAGES = (Hello, State, Ack, ErrorReply, Pong, XrFeedback, CompactState, ObjectsMessage)
CLIENT_MESSAGES = (Ping, Auth, StopCommand, EngageCommand, DisengageCommand, SetScaleCommand, SetLocksCommand,
                   SetModeCommand, CameraCommand, TrialLabelsCommand, TrialStartCommand, TrialStopCommand,
                   TrialOutcomeCommand, UnlockProtectiveStopCommand, ResendProgramCommand, DeadmanCommand,
                   SelectInputCommand, XrInput)


def json_schema() -> dict:
    """One JSON Schema document with every message under $defs."""
    defs: dict[str, Any] = {}
    for model in SERVER_MESSAGES + CLIENT_MESSAGES:
        schema = model.model_json_schema(by_alias=True, ref_template="#/$defs/{model}")
        defs.update(schema.pop("$defs", {}))
        defs[model.__name__] = schema
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "GraspLook twin websocket",
            "description": "Messages of ws://HOST:PORT/twin, protocol version %d (docs/protocol.md): JSON text "
                           "frames; with the grasplook.msgpack subprotocol MessagePack frames whose map keys may be "
                           "indices of the key table (docs/protocol.md), state as CompactState plus ObjectsMessage"
                           % PROTOCOL_VERSION,
            "$defs": defs}
