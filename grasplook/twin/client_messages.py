"""Client → server twin messages as pydantic models, and their validation (docs/protocol.md).

`parse_client_message` takes one JSON text frame, `validate_client_message` one decoded
message (JSON or the compact encoding, twin/compact.py); both raise `MessageError` with the
code the error reply carries. The server → client models are in twin/messages.py.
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
    return validate_client_message(data)


def validate_client_message(data: Any):
    """Validate one decoded client message (from JSON, or from the compact encoding: twin/compact.py)."""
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
