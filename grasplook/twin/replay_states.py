"""What a replay serves, rebuilt from a recording: the hello, the states and the video frames.

Used by twin/replay.py's `ReplayServer` (its docstring says what a replay is). The states come
from the ``twin_state`` channel when the daemon recorded it, or are rebuilt from the robot,
gripper, target, detections and events channels.
"""

from __future__ import annotations

import base64
import bisect
import dataclasses
import logging
import math

from pydantic import ValidationError

from grasplook import __version__
from grasplook.config import Settings
from grasplook.io.ur.rtde_fields import RobotMode
from grasplook.kinematics import get_model
from grasplook.kinematics.errors import UnknownModelError
from grasplook.teleop.workspace import Workspace
from grasplook.trials.channels import VIDEO_PREFIX
from grasplook.trials.reader import Recording
from grasplook.trials.trial import TrialController
from grasplook.twin.messages import Hello
from grasplook.twin.state import build_state, robot_twin
from grasplook.twin.views import build_hello
from grasplook.video.header import FrameHeader, encode_frame

log = logging.getLogger("grasplook.twin.replay")

CAMERA_FIELDS = ("id", "name", "width", "height", "fps")
REPLAY_CONTROL = {"token_required": True, "authorized": False}

#: a replayed detection older than this is flagged stale (the [perception] stale_s default)
REPLAY_STALE_S = 0.5


def recorded_settings(recording: Recording) -> Settings:
    """The daemon's settings from the recording's ``config`` metadata; the defaults if absent or invalid."""
    config = recording.meta_json("config")
    if isinstance(config, dict):
        try:
            return Settings.model_validate({**config, "security": {}})
        except ValidationError as exc:
            log.warning("%s: recorded config not usable (%s); using the defaults", recording.name,
                        exc.errors()[0]["msg"])
    return Settings()


def hello_message(recording: Recording, speed: float) -> dict:
    server = f"grasplook {__version__} replay of {recording.name} at {speed:g}x"
    recorded = recording.meta_json("hello")
    try:
        hello = Hello.model_validate(recorded).model_dump(mode="json", by_alias=True)
    except ValidationError:
        s = recorded_settings(recording)
        try:
            model = get_model(recording.metadata.get("robot_model") or s.robot.model)
        except UnknownModelError:
            model = get_model(s.robot.model)
        w = s.workspace
        workspace = Workspace(w.center_m or (0.0, 0.0, model.d1), w.radius_m, w.floor_z_m, w.keepout_radius_m)
        rates = recorded.get("rates", {}) if isinstance(recorded, dict) else {}
        control_hz = rates.get("control_hz") or s.robot.frequency_hz or model.rtde_rate_hz
        hello = build_hello(session_id=recording.name, model=model, tcp2flange_m=s.robot.tcp2flange_m,
                            twin_hz=s.twin.rate_hz, control_hz=control_hz, workspace=workspace,
                            token_required=True, authorized=False,
                            cameras=recorded.get("cameras") if isinstance(recorded, dict) else None)
    hello.update(server=server, session_id=recording.name, control=dict(REPLAY_CONTROL))
    return hello


def recorded_video(recording: Recording, hello: dict) -> list[tuple[float, int, bytes]]:
    """The recorded frames as (t_s, camera index, GLV1 frame), in time order. Sets
    ``hello["cameras"]``: the hello's cameras plus any recorded camera missing from it, each
    ``available`` exactly when frames of it were recorded."""
    cameras = []
    for c in hello.get("cameras") or []:
        if isinstance(c, dict) and isinstance(c.get("id"), str):
            cameras.append({"id": c["id"], "name": str(c.get("name", c["id"])), "width": int(c.get("width", 0)),
                            "height": int(c.get("height", 0)), "fps": float(c.get("fps", 0.0))})
    ids = [c["id"] for c in cameras]
    try:  # the wall clock of a recorded frame, from the session's start on both clocks
        wall_minus_mono_s = (float(recording.metadata["started_unix_s"])
                             - float(recording.metadata["started_monotonic_s"]))
    except (KeyError, ValueError):
        wall_minus_mono_s = 0.0
    frames = []
    for channel in sorted(c for c in recording.messages if c.startswith(VIDEO_PREFIX)):
        camera_id = channel[len(VIDEO_PREFIX):]
        if camera_id not in ids:
            ids.append(camera_id)
            cameras.append({"id": camera_id, "name": camera_id, "width": 0, "height": 0, "fps": 0.0})
        index = ids.index(camera_id)
        for t_s, message in recording.channel(channel):
            try:
                jpeg = base64.b64decode(message["data"], validate=True)
                frames.append((t_s, index, encode_frame(FrameHeader(index, t_s, t_s + wall_minus_mono_s), jpeg)))
            except (KeyError, TypeError, ValueError):
                continue  # a damaged frame is skipped, the replay goes on
    recorded = {index for _, index, _ in frames}
    for index, camera in enumerate(cameras):
        camera["available"] = index in recorded
        camera["reason"] = None if index in recorded else "not recorded in this session"
    hello["cameras"] = cameras
    frames.sort(key=lambda f: (f[0], f[1]))
    return frames


@dataclasses.dataclass(frozen=True)
class _RecordedRobot:
    """A recorded ``robot`` message in the shape robot_twin reads (an RTDE state's attributes)."""

    q_rad: tuple
    tcp_pose: tuple
    robot_mode: int
    safety_mode: int
    program_ready: bool

    @classmethod
    def from_message(cls, m: dict) -> "_RecordedRobot":
        mode = int(m.get("robot_mode", RobotMode.RUNNING))
        return cls(tuple(m["q_rad"]), tuple(m["tcp_pose"]), mode, int(m.get("safety_mode", 1)),
                   bool(m.get("program_ready", mode == RobotMode.RUNNING)))


@dataclasses.dataclass(frozen=True)
class _RecordedGripper:
    position_fraction: float | None
    object_detected: bool
    connected: bool

    @classmethod
    def from_message(cls, m: dict) -> "_RecordedGripper":
        position = m.get("position")
        return cls(m.get("command") if position is None else position, bool(m.get("object_detected", False)),
                   bool(m.get("connected", True)))


class _Teleop:
    """The control loop's twin status, followed through the recorded events and targets."""

    def __init__(self, settings: Settings) -> None:
        m = settings.mapping
        self.engaged, self.scale, self.locks, self.mode = False, m.scale, list(m.locks), m.mode
        self.hold_reason: str | None = "not_engaged"

    def apply(self, event: dict) -> None:
        kind, value = event.get("event"), event.get("value")
        if kind == "engage":
            self.engaged, self.hold_reason = True, None
        elif kind in ("disengage", "stop"):
            self.engaged, self.hold_reason = False, event.get("reason") or "not_engaged"
        elif kind == "scale" and value is not None:
            self.scale = int(value)
        elif kind == "locks":
            self.locks = list(value or [])
        elif kind == "mode" and value in ("clutch", "absolute"):
            self.mode = value

    def status(self, target: dict | None) -> dict:
        position = target.get("position_m") if target is not None and self.engaged else None
        return {"engaged": self.engaged, "scale": self.scale, "locks": list(self.locks), "mode": self.mode,
                "hold_reason": self.hold_reason,
                "target": None if position is None else [round(float(v), 6) for v in position],
                # recordings hold the commanded targets only: whether the arm followed is not replayed
                "following": self.engaged, "limit": None, "following_error_m": 0.0}


def _latest(times: list[float], messages: list[tuple[float, dict]], t_s: float) -> tuple[float, dict] | None:
    i = bisect.bisect_right(times, t_s) - 1
    return messages[i] if i >= 0 else None


def build_states(recording: Recording, rate_hz: float | None = 50.0) -> list[tuple[float, dict]]:
    """The session as (t_s, state message without seq), in time order."""
    recorded = recording.channel("twin_state")
    if recorded:
        return [(t, {k: v for k, v in m.items() if k != "seq"}) for t, m in recorded]
    robot = recording.channel("robot")
    if not robot:
        return []
    robot_t = [t for t, _ in robot]
    gripper, target, detections, events = (recording.channel(c) for c in ("gripper", "target", "detections",
                                                                          "events"))
    if rate_hz is None:
        ticks = robot_t
    else:
        step, first, last = 1.0 / rate_hz, robot_t[0], robot_t[-1]
        n = int((last - first) / step) + 1
        if events and events[-1][0] > first + (n - 1) * step:  # a shutdown's events come after the robot's
            n = math.ceil((events[-1][0] - first) / step) + 1
        ticks = [first + k * step for k in range(n)]
    grip_t, target_t, det_t = ([t for t, _ in ch] for ch in (gripper, target, detections))
    teleop = _Teleop(recorded_settings(recording))
    trials = TrialController(recording.name)
    perception = {"enabled": bool(detections), "reason": None if detections else "no detections recorded"}
    ev_i = 0
    states = []
    for tick in ticks:
        while ev_i < len(events) and events[ev_i][0] <= tick:
            t_ev, event = events[ev_i]
            teleop.apply(event)
            trials.replay_event(t_ev, event)
            ev_i += 1
        _, r = robot[max(bisect.bisect_right(robot_t, tick) - 1, 0)]  # ticks start at the first sample
        g = _latest(grip_t, gripper, tick)
        d = _latest(det_t, detections, tick)
        tg = _latest(target_t, target, tick)
        robot_dict = robot_twin(_RecordedRobot.from_message(r), True,
                                None if g is None else _RecordedGripper.from_message(g[1]), tuple(r["tcp_pose"]))
        objects = [] if d is None else [
            {"id": i, "class": o["class"], "score": o["score"], "position": list(o["position"]),
             "distance_bbox": o.get("distance_bbox"), "distance_mask": o.get("distance_mask"),
             "age": round(tick - d[0], 3), "visible": bool(o.get("visible", True)),
             "stale": tick - d[0] > REPLAY_STALE_S}
            for i, o in enumerate(d[1].get("objects", []), start=1)]
        states.append((tick, build_state(tick, robot_dict, teleop.status(None if tg is None else tg[1]), objects,
                                         dict(perception), trial=trials.snapshot(tick))))
    return states
