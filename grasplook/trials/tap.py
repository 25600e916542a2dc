"""The recording tap: what the daemon writes to the session recording, channel by channel.

The spine calls one method per thing that happens (a haptic sample, an RTDE package, a target,
a gripper change, detections, an event); each is a no-op while no recording is open, so the
hot path pays one attribute test when recording is off. The channels and their fields:
grasplook/trials/channels.py (docs/trials.md).

Camera frames (``video/<camera id>``) go to a recorder of their own in a child process
(video_recorder.py), set up with the session when a camera records (its process spawned with
the first frame): the daemon's process only hands their JPEG bytes over.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Iterable, Mapping, Sequence

from grasplook.kinematics.rotations import rows_to_rotvec
from grasplook.trials.errors import RecordingError
from grasplook.trials.recorder import SessionRecorder
from grasplook.trials.video_recorder import VideoRecorderProcess

log = logging.getLogger("grasplook.trials.tap")

#: The video child's last flush and summary, well within the daemon's shutdown bound (app.py)
VIDEO_CLOSE_TIMEOUT_S = 3.0


class RecordingTap:
    """`settings`: the `[recording]` section; `tcp_pose(q_rad)` gives p[x, y, z, rx, ry, rz] in base."""

    def __init__(self, settings, session_id: str, tcp_pose: Callable[[Sequence[float]], tuple]) -> None:
        self.settings = settings
        self.session_id = session_id
        self._tcp_pose = tcp_pose
        self.recorder: SessionRecorder | None = None
        self.video: VideoRecorderProcess | None = None
        self._tool_rotvec: tuple | None = None  # the tool rotation held since the last engage

    def open(self, metadata: Mapping[str, Any], *, video: bool = False) -> None:
        """Start the session recording if `[recording] enabled`, and the video recorder's child
        when ``video`` (a camera records); a failure is logged and that part stays off."""
        r = self.settings
        if not r.enabled:
            return
        try:
            self.recorder = SessionRecorder(
                r.directory, max_bytes=r.max_bytes, flush_interval_s=r.flush_interval_s,
                max_total_bytes=r.max_total_bytes or None, session_id=self.session_id, metadata=metadata)
            log.info("recording this session to %s", self.recorder.session_dir)
        except RecordingError as exc:
            log.error("recording disabled: %s", exc)
            return
        if video:
            try:
                self.video = VideoRecorderProcess(r.directory, self.session_id, max_bytes=r.max_bytes,
                                                  flush_interval_s=r.flush_interval_s)
                self.recorder.extra_bytes = self.video.bytes_written  # one max_total_bytes for both
            except RecordingError as exc:
                log.error("camera recording disabled: %s", exc)

    @property
    def status(self) -> dict:
        if self.recorder is None:
            return {"recording": False}
        status = self.recorder.status.as_dict()
        if self.video is not None:
            status["video"] = self.video.status.as_dict()
        return status

    def close(self) -> None:
        """Blocking (flushes and closes the files, waits for the video child): call it from a thread."""
        if self.video is not None:
            self.video.close(VIDEO_CLOSE_TIMEOUT_S)
        if self.recorder is not None:
            self.recorder.close()

    def video_frame(self, channel: str, t_s: float, jpeg: bytes) -> None:
        """A camera's recorded frame (its worker thread): to the child, while the session records
        (not after ``max_total_bytes`` or a write error stopped it)."""
        rec, video = self.recorder, self.video
        if video is not None and rec is not None and rec.recording:
            video.write(channel, t_s, jpeg)

    # --- one method per channel ------------------------------------------------------------
    def haptic(self, sample, reply=None) -> None:
        """One accepted packet and, when given, the force reply that answered it (its force and
        the engaged / following flags: what a dataset export reads at the haptic rate)."""
        rec = self.recorder
        if rec is not None:
            p = sample.packet
            message = {"seq": p.seq, "t": p.t_s, "position_m": p.position_m, "gripper": p.gripper,
                       "buttons": p.buttons, "source": sample.source}
            if reply is not None:
                message.update(force_n=reply.force_n, gripper_force_n=reply.gripper_force_n,
                               engaged=reply.engaged, following=reply.following)
            rec.write("haptic", sample.received_s, message)

    def robot(self, state) -> None:
        rec = self.recorder
        if rec is not None:
            rec.write("robot", state.received_s, {"timestamp_s": state.timestamp_s, "q_rad": state.q_rad,
                                                 "tcp_pose": self._tcp_pose(state.q_rad), "qd_rad_s": state.qd_rad_s,
                                                 "robot_mode": state.robot_mode, "safety_mode": state.safety_mode,
                                                 "program_ready": bool(state.program_ready)})

    def target(self, t_s: float, position_m: tuple, q_rad: tuple) -> None:
        if self.recorder is not None:
            self.recorder.write("target", t_s, {"position_m": position_m, "rotvec": self._tool_rotvec,
                                                "q_rad": q_rad, "engaged": True})

    def gripper(self, command: float | None, state) -> None:
        if self.recorder is not None:
            self.recorder.write("gripper", time.monotonic(), {
                "command": command, "position": state.position_fraction,
                "object_detected": state.object_detected, "connected": state.connected})

    def detections(self, t_s: float, objects: list) -> None:
        if self.recorder is not None:
            self.recorder.write("detections", t_s, {"objects": objects})

    def teleop_event(self, event, tool_rotation_rows) -> None:
        """A control-loop event (engage, disengage, stop, scale); at engage the held tool rotation."""
        if event.kind == "engage":
            self._tool_rotvec = tuple(rows_to_rotvec(tool_rotation_rows))
        fields = {"value": event.detail} if event.kind == "scale" else {"reason": event.detail}
        self.event(event.t_s, {"event": event.kind, **fields})

    def event(self, t_s: float, event: dict) -> None:
        if self.recorder is not None:
            self.recorder.write("events", t_s, event)

    def events(self, t_s: float, events: Iterable[dict]) -> None:
        for event in events:
            self.event(t_s, event)
