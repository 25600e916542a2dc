"""Twin websocket messages as pydantic models: the schema of docs/protocol.md.

Client → server messages are validated here (`parse_client_message`); server → client
messages are built as plain dicts on the hot path and these models describe them (the
JSON Schema in docs/schema/twin.schema.json is generated from them, and tests validate
real server output against them).
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from grasplook.teleop.mapping import SCALE_MAX, SCALE_MIN

PROTOCOL_VERSION = 1
MessageId = Union[Annotated[str, Field(max_length=64)], int, None]
Axis = Literal["x", "y", "z"]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Metres = Annotated[float, Field(allow_inf_nan=False, ge=-10.0, le=10.0)]  # the haptic packet's position_range


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid")


# --- client → server -------------------------------------------------------------------
class Ping(_Message):
    type: Literal["ping"]
    id: MessageId = None
    client_t: Finite | None = None


class Auth(_Message):
    type: Literal["auth"]
    id: MessageId = None
    token: Annotated[str, Field(max_length=256)]


class XrInput(_Message):
    """One sample of a WebXR controller used as the input device (docs/xr.md): the same fields as
    the haptic packet (grasplook/haptic/packet.py), with the position in the robot **base** frame.
    It enters the same tracker and control step as a UDP/TCP packet (grasplook/haptic/xr_input.py)."""

    type: Literal["xr_input"]
    id: MessageId = None
    token: Annotated[str, Field(max_length=256)] | None = None
    seq: Annotated[int, Field(ge=0, le=0xFFFFFFFF, strict=True)]
    t: Finite = Field(description="the sender's monotonic clock, s (any epoch)")
    position_m: tuple[Metres, Metres, Metres] = Field(description="controller grip, base frame, m")
    gripper: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = Field(
        description="trigger: 0 open ... 1 closed")
    engage: Annotated[bool, Field(strict=True)] = Field(description="the dead-man (grip/squeeze) is held")


class _Command(_Message):
    type: Literal["command"]
    id: MessageId = None
    token: Annotated[str, Field(max_length=256)] | None = None


class StopCommand(_Command):
    command: Literal["stop"]


class EngageCommand(_Command):
    command: Literal["engage"]


class DisengageCommand(_Command):
    command: Literal["disengage"]


class SetScaleCommand(_Command):
    command: Literal["set_scale"]
    value: Annotated[int, Field(ge=SCALE_MIN, le=SCALE_MAX, strict=True)]


class SetLocksCommand(_Command):
    command: Literal["set_locks"]
    axes: Annotated[list[Axis], Field(max_length=2)]


class SetModeCommand(_Command):
    command: Literal["set_mode"]
    value: Literal["clutch", "absolute"]


class CameraCommand(_Command):
    """Opt this connection in to (or out of) one camera's video frames. ``camera``: an id from the
    hello's ``cameras``; unset: the first camera. (``id`` stays the request id echoed in the reply.)"""

    command: Literal["camera"]
    camera: Annotated[str, Field(max_length=64)] | None = None
    enabled: bool


class _TrialLabelFields(_Command):
    participant: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    mode: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    attempt: Annotated[int, Field(ge=1, le=1000, strict=True)] | None = None
    target_m: tuple[Finite, Finite, Finite] | None = None
    target_class: Annotated[str, Field(max_length=64)] | None = None
    note: Annotated[str, Field(max_length=500)] | None = None


class TrialLabelsCommand(_TrialLabelFields):
    command: Literal["trial_labels"]


class TrialStartCommand(_TrialLabelFields):
    command: Literal["trial_start"]


class TrialStopCommand(_Command):
    command: Literal["trial_stop"]
    outcome: Literal["success", "fail", "abort"] = "success"


class TrialOutcomeCommand(_Command):
    command: Literal["trial_outcome"]
    outcome: Literal["success", "fail", "abort"]


class UnlockProtectiveStopCommand(_Command):
    command: Literal["unlock_protective_stop"]


class ResendProgramCommand(_Command):
    """Start the robot program again after it was stopped on the robot (pendant, dashboard)."""
    command: Literal["resend_program"]


class SelectInputCommand(_Command):
    """Which input device drives: the haptic endpoints or a WebXR controller (xr_input). Switching
    disengages; the new device must then show a release and a press."""

    command: Literal["select_input"]
    value: Literal["haptic", "xr"]


class DeadmanCommand(_Command):
    """Hold-to-move for `grasplook calibrate hand-eye` with `[calibration] deadman = "twin"`:
    the arm moves while this arrives at least every `deadman_timeout_s`. The daemon rejects it."""

    command: Literal["deadman"]


Command = Annotated[
    Union[StopCommand, EngageCommand, DisengageCommand, SetScaleCommand, SetLocksCommand, SetModeCommand,
          CameraCommand, TrialLabelsCommand, TrialStartCommand, TrialStopCommand, TrialOutcomeCommand,
          UnlockProtectiveStopCommand, ResendProgramCommand, DeadmanCommand, SelectInputCommand],
    Field(discriminator="command"),
]
COMMAND_NAMES = ("stop", "engage", "disengage", "set_scale", "set_locks", "set_mode", "camera",
                 "trial_labels", "trial_start", "trial_stop", "trial_outcome", "unlock_protective_stop",
                 "resend_program", "deadman", "select_input")
# Commands anyone may send; everything else needs control when a token is configured.
READ_ONLY_COMMANDS = frozenset({"stop", "camera"})

_COMMAND = TypeAdapter(Command)
_BY_TYPE: dict[str, TypeAdapter[Any]] = {"ping": TypeAdapter(Ping), "auth": TypeAdapter(Auth),
                                         "xr_input": TypeAdapter(XrInput)}


class MessageError(ValueError):
    def __init__(self, code: str, message: str, message_id: Any = None) -> None:
        super().__init__(message)
        self.code = code
        self.message_id = message_id


def parse_client_message(text: str | bytes):
    """Validate one client frame. Raises MessageError(code, message, id)."""
    if isinstance(text, bytes):
        raise MessageError("bad_message", "binary frames are not accepted from clients")
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:  # RecursionError: deeply nested arrays/objects
        raise MessageError("bad_json", f"not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise MessageError("bad_message", "a message must be a JSON object")
    message_id = data.get("id") if isinstance(data.get("id"), (str, int)) else None
    kind = data.get("type")
    try:
        if kind == "command":
            if data.get("command") not in COMMAND_NAMES:
                raise MessageError("unknown_command", f"unknown command {data.get('command')!r}; "
                                   f"known: {', '.join(COMMAND_NAMES)}", message_id)
            return _COMMAND.validate_python(data)
        adapter = _BY_TYPE.get(kind) if isinstance(kind, str) else None  # a list or object is unhashable
        if adapter is None:
            raise MessageError("bad_message", f"unknown message type {kind!r}; "
                               "expected command, ping, auth or xr_input", message_id)
        return adapter.validate_python(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = first["loc"][1:] if kind == "command" else first["loc"]  # a command's first part is its tag
        where = ".".join(str(p) for p in loc if not str(p).startswith("function")) or "message"
        raise MessageError("bad_message", f"{where}: {first['msg']}", message_id) from None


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


SERVER_MESSAGES = (Hello, State, Ack, ErrorReply, Pong, XrFeedback)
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
            "description": "Messages of ws://HOST:PORT/twin, protocol version %d (docs/protocol.md)" % PROTOCOL_VERSION,
            "$defs": defs}
