"""What the twin server shows of the running daemon: `hello` per client, `state` per tick, `/health`.

`build_hello` is a pure function of the settings and the arm (the replay uses it too); `DaemonViews`
reads the live parts' snapshots. Message shapes: grasplook/twin/messages.py, docs/protocol.md.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

from grasplook import __version__
from grasplook.kinematics.models import URModel
from grasplook.twin.messages import PROTOCOL_VERSION
from grasplook.twin.state import build_state, robot_twin
from grasplook.vision.classes import CLASS_NAMES, CLASS_SIZE_M


def build_hello(*, session_id: str, model: URModel, tcp2flange_m: Sequence[float], twin_hz: float,
                control_hz: float, workspace, token_required: bool, authorized: bool,
                server: str = f"grasplook {__version__}", cameras: list | None = None) -> dict:
    """The `hello` message; `workspace` is a grasplook.teleop.workspace.Workspace; `cameras` the
    video streams (grasplook.video.hub.VideoHub.cameras())."""
    m = model
    return {"type": "hello", "protocol": PROTOCOL_VERSION, "server": server,
            "session_id": session_id, "robot_model": m.name,
            "kinematics": {"d1": m.d1, "a2": m.a2, "a3": m.a3, "d4": m.d4, "d5": m.d5, "d6": m.d6,
                           "tcp2flange_m": list(tcp2flange_m)},
            "rates": {"twin_hz": twin_hz, "control_hz": control_hz},
            "classes": list(CLASS_NAMES),
            "workspace": {"center_m": list(workspace.center_m), "radius_m": workspace.radius_m,
                          "floor_z_m": workspace.floor_z_m, "keepout_radius_m": workspace.keepout_radius_m},
            "control": {"token_required": token_required, "authorized": authorized},
            "cameras": list(cameras or [])}


class DaemonViews:
    """hello/state/health of one daemon, read from its parts (duck-typed: robot driver, gripper driver or
    None, control loop, perception service, trial controller, haptic tracker, recording tap, supervisor)."""

    def __init__(self, *, session_id: str, model: URModel, settings, control_hz: float, workspace, tcp,
                 robot, gripper, control, perception, trials, tracker, tap, supervisor,
                 twin_clients: Callable[[], int], started_s: float | None = None,
                 realtime: Callable[[], dict] | None = None, video=None, force=None,
                 host_stalls: Callable[[], dict] | None = None,
                 processes: Callable[[], dict] | None = None) -> None:
        self.session_id = session_id
        self.model = model
        self.settings = settings
        self.control_hz = control_hz
        self.workspace = workspace
        self.tcp = tcp
        self.robot = robot
        self.gripper = gripper
        self.control = control
        self.force = force  # grasplook.teleop.force_link.ForceLink, or None
        self.perception = perception
        self.trials = trials
        self.tracker = tracker
        self.tap = tap
        self.supervisor = supervisor
        self.twin_clients = twin_clients
        self.realtime = realtime  # scheduling and GC pauses (grasplook/realtime.py)
        self.video = video  # a grasplook.video.hub.VideoHub, or None
        self.host_stalls = host_stalls  # grasplook.daemon.stalls.StallMonitor.status
        self.processes = processes  # CPU use of the daemon and its children (grasplook.daemon.cpu_use)
        self.started_s = time.monotonic() if started_s is None else started_s

    def hello(self, authorized: bool) -> dict:
        s = self.settings
        hello = build_hello(session_id=self.session_id, model=self.model, tcp2flange_m=s.robot.tcp2flange_m,
                            twin_hz=s.twin.rate_hz, control_hz=self.control_hz, workspace=self.workspace,
                            token_required=bool(s.security.control_token), authorized=authorized,
                            cameras=self.video.cameras() if self.video is not None else [])
        hello["viewer"] = {"standing_offset_m": list(s.viewer.standing_offset_m),
                           "class_size_m": {name: list(size) for name, size in CLASS_SIZE_M.items()}}
        hello["input"] = {"device": self.tracker.input_device, "stale_s": s.haptic.stale_s,
                          "rate_hz": s.twin.input_rate_hz}
        return hello

    def state(self) -> dict:
        now = time.monotonic()
        state = self.robot.state
        tcp_pose = None if state is None else self.tcp.pose(state.q_rad)
        robot = robot_twin(state, self.robot.connected, self.gripper.state if self.gripper else None, tcp_pose)
        teleop = self.control.status()
        teleop["input"] = self.tracker.input_device
        if self.force is not None:
            teleop["force"] = self.force.status()
        return build_state(now, robot, teleop, self.perception.objects(now), self.perception.status,
                           trial=self.trials.snapshot(now))

    def health(self) -> dict:
        robot_ok = self.robot.connected
        gripper = self.gripper.state if self.gripper else None
        now = time.monotonic()
        status = "ok" if robot_ok and (gripper is None or gripper.connected) else "degraded"
        return {"status": status, "uptime_s": round(now - self.started_s, 3), "session_id": self.session_id,
                "robot": {"connected": robot_ok, "model": self.model.name, "address": self.settings.robot.host,
                          "program_stopped_by_user": self.robot.program_stopped_by_user},
                "gripper": None if gripper is None else {"connected": gripper.connected,
                                                          "activated": gripper.activated},
                "haptic": {"accepted": self.tracker.accepted, "dropped": dict(self.tracker.dropped),
                           "fresh": self.tracker.fresh(now) is not None},
                "teleop": self.control.status(), "perception": self.perception.status,
                "twin_clients": self.twin_clients(), "recording": self.tap.status,
                "video": self.video.status() if self.video is not None else [],
                "tasks": self.supervisor.status(),
                "realtime": None if self.realtime is None else self.realtime(),
                "host_stalls": None if self.host_stalls is None else self.host_stalls(),
                "processes": None if self.processes is None else self.processes()}
