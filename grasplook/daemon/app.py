"""The spine: builds every part from the settings and runs them under one supervisor.

Tasks (policy in grasplook/daemon/supervisor.py):

| task            | what                                                     | policy  |
|-----------------|----------------------------------------------------------|---------|
| robot           | RTDE driver: state in, joint targets out, reconnects      | restart |
| gripper         | Robotiq URCap socket client                              | restart |
| control-tick    | 100 Hz safety tick of the control loop (stale input)     | fatal   |
| gc              | garbage collection on the loop thread (realtime.py)      | fatal   |
| twin-broadcast  | `state` to every websocket client at the twin rate       | fatal   |
| perception      | detector worker in a thread pool                         | restart |

Haptic UDP/TCP listeners and the twin server are sockets owned here, not tasks. The video
streams (`[[video]]`, grasplook/video/) are one low-priority thread per camera, outside the
supervisor: each retries its own camera with back-off and never touches the control loop.
The control loop itself runs inside the haptic endpoint's callback (on each accepted
packet) and inside the robot driver's callback (on each RTDE data package).

Wired here, owned elsewhere: the TCP (kinematics/tcp.py), the twin's hello/state/health
(twin/views.py), twin commands (twin/commands.py), the session recording (trials/tap.py).

Shutdown (SIGINT/SIGTERM): the control loop stops and the robot's motion is stopped and
acknowledged first, then tasks are cancelled and sockets closed, then the mocks stop.
"""

from __future__ import annotations

import asyncio
import logging
import os
import signal
import time
import uuid
from typing import TYPE_CHECKING

import numpy as np

from grasplook import aio, realtime
from grasplook.config import Settings
from grasplook.daemon.cpu_use import CpuUse
from grasplook.daemon.endpoints import Endpoints
from grasplook.daemon.metrics import make_registry, render
from grasplook.daemon.stalls import StallMonitor
from grasplook.daemon.supervisor import Supervisor
from grasplook.haptic.endpoints import HapticInput
from grasplook.haptic.force_reply import ForceReply
from grasplook.haptic.tracker import HapticTracker
from grasplook.haptic.xr_input import XrInputGate
from grasplook.io.ur.driver import RobotDriver
from grasplook.kinematics import IKSolver, get_model, rotvec_to_rows
from grasplook.kinematics.tcp import ToolCenterPoint
from grasplook.remote.relay import relay_handler
from grasplook.runner import listen
from grasplook.teleop.control import ControlLoop, TeleopEvent
from grasplook.teleop.force_feedback import ForceRenderer
from grasplook.teleop.force_link import ForceLink
from grasplook.teleop.mapping import WorkspaceMapper
from grasplook.teleop.motion import MotionStepper
from grasplook.teleop.workspace import Workspace
from grasplook.trials import TrialController
from grasplook.trials.tap import RecordingTap
from grasplook.twin.commands import CommandDispatcher
from grasplook.twin.server import TwinServer
from grasplook.twin.views import DaemonViews

if TYPE_CHECKING:
    from grasplook.io.robotiq.gripper import GripperDriver
    from grasplook.vision.runtime.service import PerceptionService

log = logging.getLogger("grasplook.daemon.app")

# SIGTERM/SIGINT → exit: the robot gets ROBOT_STOP_TIMEOUT_S to acknowledge the stop, then
# everything else at most CLOSE_BOUND_S. A service manager's stop timeout must exceed the sum.
ROBOT_STOP_TIMEOUT_S = 2.0
CLOSE_BOUND_S = 5.0
SHUTDOWN_BOUND_S = ROBOT_STOP_TIMEOUT_S + CLOSE_BOUND_S


class Application:
    # Built by start() (_build): the parts exist from then on.
    robot: RobotDriver
    perception: PerceptionService

    def __init__(self, settings: Settings, *, mock: bool = False) -> None:
        self.settings = settings
        self.mock = mock
        self.model = get_model(settings.robot.model)
        self.session_id = uuid.uuid4().hex
        self.supervisor = Supervisor()
        self.mocks: list = []
        self.gripper: GripperDriver | None = None
        self.trials = TrialController(self.session_id)
        self.started_s = time.monotonic()
        self._stop = asyncio.Event()
        self._background: set[asyncio.Task] = set()
        self._shutting_down = False
        self.exit_status = 0
        self.scheduling: realtime.Scheduling | None = None  # set by serve() once running
        self.gc_pauses = realtime.GcPauses()
        self.stalls = StallMonitor()
        # Before any child is spawned; shutdown() puts the process's previous class back.
        self._previous_child_class = realtime.set_child_class(settings.daemon.child_class)
        self._child_class_restored = False

    # --- building ----------------------------------------------------------------------
    async def _start_mocks(self) -> dict:
        """Start the mock robot and gripper and point the settings at them."""
        from grasplook.daemon.mock_devices import start_mock_devices

        self.mocks, ports, self.settings = await start_mock_devices(self.settings, self.model)
        return ports

    def _build(self) -> None:
        s = self.settings
        model = self.model
        tcp2flange = np.eye(4)
        tcp2flange[:3, 3] = s.robot.tcp2flange_m
        self.tcp2flange = tcp2flange
        self.tcp = ToolCenterPoint(model, s.robot.tcp2flange_m)
        self.control_rate_hz = s.robot.frequency_hz or model.rtde_rate_hz
        self.tracker = HapticTracker(s.haptic.stale_s, s.haptic.input_device)
        self.tap = RecordingTap(s.recording, self.session_id, self.tcp.pose)
        self.stalls.on_stall = lambda stall: self.tap.event(stall.end_s, stall.as_event())
        rate_hz = self.control_rate_hz
        center = s.workspace.center_m or (0.0, 0.0, model.d1)
        self.workspace = Workspace(center, s.workspace.radius_m, s.workspace.floor_z_m, s.workspace.keepout_radius_m)
        self.mapper = WorkspaceMapper(
            haptic2base_rotation=s.mapping.haptic2base_rotation, scale=s.mapping.scale, locks=s.mapping.locks,
            mode=s.mapping.mode, workspace=self.workspace, ramp_speed_m_s=s.mapping.ramp_speed_m_s,
            absolute_haptic_origin_m=s.mapping.absolute_haptic_origin_m,
            absolute_base_origin_m=s.mapping.absolute_base_origin_m, max_dt_s=2.0 / rate_hz)
        # Speed limits are applied per joint target against the time since the previous one
        # (teleop/motion.py); at most one target per controller cycle.
        self.solver = IKSolver(model, tcp2flange=tcp2flange, weights=s.robot.ik_weights, loop_rate_hz=rate_hz,
                               velocity_policy="refuse", speed_scale=s.robot.joint_speed_fraction)
        self.stepper = MotionStepper(self.solver, self.workspace, max_tool_speed_m_s=s.workspace.max_tool_speed_m_s,
                                     max_tool_angular_speed_rad_s=s.mapping.ramp_angular_speed_rad_s,
                                     velocity_policy=s.robot.velocity_policy, max_dt_s=2.0 / rate_hz)
        self.robot = RobotDriver.from_settings(s.robot, model=model, frequency_hz=rate_hz,
                                               on_state=self._on_robot_state, on_connection=self._on_robot_connection)
        if s.gripper.enabled:
            from grasplook.io.robotiq.gripper import GripperDriver

            self.gripper = GripperDriver.from_settings(s.gripper, on_change=self._on_gripper_change)
        fixed = None if s.mapping.tool_rotvec is None else rotvec_to_rows(*s.mapping.tool_rotvec)
        self.control = ControlLoop(
            tracker=self.tracker, mapper=self.mapper, stepper=self.stepper, robot=self.robot, gripper=self.gripper,
            gripper_threshold=s.gripper.change_threshold, fixed_tool_rotation=fixed, clock=time.monotonic,
            tool_rotation_at=self.tcp.rotation_rows, tool_position_at=self.tcp.position_m,
            on_event=self._on_event, on_target=self.tap.target, stall_between=self.stalls.stall_between,
            stall_fault_min_s=s.robot.watchdog_s / 2, vcpu_stall_between=self.stalls.vcpu_stall_between)
        self.force = ForceLink(ForceRenderer(s.force_feedback, self.workspace), control=self.control,
                               mapper=self.mapper, haptic2base_rotation=s.mapping.haptic2base_rotation,
                               tool_position_at=self.tcp.position_m, robot=self.robot, gripper=self.gripper)
        self.haptic = HapticInput(self.tracker, udp_host=s.haptic.udp_host, udp_port=s.haptic.udp_port,
                                  tcp_host=s.haptic.tcp_host, tcp_port=s.haptic.tcp_port, on_sample=self._on_haptic,
                                  allowed_sources=s.haptic.allowed_sources, side_message=self.force.wall_model_datagram)
        self._build_perception()
        self._build_video()
        self.registry = make_registry(self)
        self.views = DaemonViews(
            session_id=self.session_id, model=model, settings=s, control_hz=rate_hz, workspace=self.workspace,
            tcp=self.tcp, robot=self.robot, gripper=self.gripper, control=self.control, force=self.force,
            perception=self.perception,
            trials=self.trials, tracker=self.tracker, tap=self.tap, supervisor=self.supervisor,
            twin_clients=lambda: len(self.twin.clients), started_s=self.started_s,
            realtime=lambda: realtime.status(self.scheduling, self.gc_pauses), video=self.video,
            host_stalls=self.stalls.status, processes=CpuUse().status)
        xr = XrInputGate(self.tracker, s.mapping.haptic2base_rotation, self._on_haptic)  # a VR controller
        commands = CommandDispatcher(control=self.control, mapper=self.mapper, trials=self.trials,
                                     record_event=self.tap.event, unlock_protective_stop=self._unlock_protective_stop,
                                     resend_program=self.robot.resend_program, tracker=self.tracker)
        self.gateway_relay = relay_handler(s)  # POST /webrtc to the WebRTC gateway's process, when [remote] is on
        self.twin = TwinServer(s.twin, s.security, hello=self.views.hello, state=self.views.state,
                               on_command=commands, health=self.views.health, metrics=lambda: render(self.registry),
                               on_xr_input=lambda number, message: xr.handle(number, message, time.monotonic()),
                               on_disconnect=xr.forget, http_handler=self.gateway_relay,
                               more_metrics=self.gateway_relay.metrics if self.gateway_relay is not None else None)
        self.twin.camera_ids = self.video.ids

    def _build_perception(self) -> None:
        from grasplook.daemon.sources import make_frame_source, perception_and_camera
        from grasplook.vision.runtime.handeye import JointHistory
        from grasplook.vision.runtime.service import PerceptionService

        s = self.settings
        self.joint_history = JointHistory(self.model, max_gap_s=s.perception.pose_max_gap_s)
        perception, camera = perception_and_camera(s, mock=self.mock)
        source = make_frame_source(camera, self.joint_history.pose_at, mock=self.mock and camera.source == "mock")
        self.perception = PerceptionService.from_config(perception, camera, source=source,
                                                        pose_at=self.joint_history.pose_at,
                                                        on_detections=self.tap.detections)
        if self.perception.source is not None:  # its colour frames also feed `realsense` video streams
            from grasplook.vision.frames import TeeSource

            def offer(image, t_s, rgb=False):  # to the video streams built after perception
                self.video_sources.offer(image, t_s, rgb=rgb)

            self.perception.source = TeeSource(self.perception.source, offer)

    def _build_video(self) -> None:
        from grasplook.daemon.sources import build_video

        self.video_sources, self.video = build_video(
            self.settings, self.model, mock=self.mock, perception=lambda: self.perception,
            q_at=lambda: None if self.robot.state is None else self.robot.state.q_rad)

    def health(self) -> dict:
        return self.views.health()

    # --- callbacks: the hot path -------------------------------------------------------
    def _on_haptic(self, sample) -> ForceReply:
        self.control.step(sample.received_s)
        reply = self.force.reply(sample)  # sent back to the packet's source by the endpoint
        self.tap.haptic(sample, reply)
        self.tap.events(sample.received_s, self.trials.on_buttons(sample.received_s, sample.packet.buttons))
        return reply

    def _on_robot_state(self, state) -> None:
        self.control.step(state.received_s)
        self.joint_history.add(state.received_s, state.q_rad)
        self.tap.robot(state)

    def _on_gripper_change(self, state) -> None:
        self.tap.gripper(self.control.gripper_command, state)

    def _on_robot_connection(self, status: str) -> None:
        if status != "connected":
            self.control.step()

    def _on_event(self, event: TeleopEvent) -> None:
        log.debug("teleop event %s %s", event.kind, event.detail)
        self.tap.teleop_event(event, self.control.tool_rotation)

    def _unlock_protective_stop(self) -> None:
        from grasplook.io.ur.dashboard_client import unlock_protective_stop

        task = asyncio.create_task(unlock_protective_stop(self.settings.robot.host, self.settings.robot.dashboard_port),
                                   name="unlock-protective-stop")
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    # --- running -----------------------------------------------------------------------
    async def _control_tick(self) -> None:
        """Run the control loop's checks even when no packet or package arrives."""
        while True:
            await asyncio.sleep(0.01)
            self.control.step()

    async def start(self) -> Endpoints:
        mock_ports = await self._start_mocks() if self.mock else {}
        self._build()
        self.tap.open({"robot_model": self.model.name, "hello": self.views.hello(False),
                       "config": self.settings.model_dump(mode="json", exclude={"security"})},
                      video=any(entry.record_rate_hz > 0 for entry in self.settings.video))
        if self.tap.video is not None:
            self.video.set_recorder(self.tap.video_frame)  # JPEGs to the recorder's child process
        if self.perception.enabled:
            started = time.monotonic()
            # torch import and model load, before the robot connects; in a thread so that a
            # signal during the load is handled at once
            log.info("perception: loading the detector")
            await aio.in_daemon_thread(self.perception.prepare, "perception-load")
            log.info("perception ready in %.1f s", time.monotonic() - started)
        s = self.settings
        await listen(self.haptic.start_udp(), "haptic.udp_port", s.haptic.udp_host, s.haptic.udp_port)
        await listen(self.haptic.start_tcp(), "haptic.tcp_port", s.haptic.tcp_host, s.haptic.tcp_port)
        await listen(self.twin.start(), "twin.port", s.twin.host, s.twin.port)
        self.video.attach(asyncio.get_running_loop(), broadcast=self.twin.broadcast_camera,
                          wanted=self.twin.camera_wanted)
        self.video.start()
        self.stalls.start(s.daemon.realtime_priority)
        sup = self.supervisor
        sup.add("robot", self.robot.run, "restart")
        if self.gripper is not None:
            sup.add("gripper", self.gripper.run, "restart")
        sup.add("control-tick", self._control_tick, "fatal")
        if (collector := realtime.LoopCollector.from_settings(self.settings.daemon)) is not None:
            sup.add("gc", collector.run, "fatal")
        sup.add("twin-broadcast", self.twin.run_broadcast, "fatal")
        if self.perception.enabled:
            sup.add("perception", self.perception.run, "restart")
        else:
            log.warning("perception off: %s", self.perception.status["reason"])
        sup.start()
        http = "https" if s.twin.tls else "http"
        return Endpoints(twin_url=f"{self.twin.scheme}://{s.twin.host}:{self.twin.port}/twin",
                         health_url=f"{http}://{s.twin.host}:{self.twin.port}/health",
                         haptic_udp=f"{s.haptic.udp_host}:{self.haptic.udp_port}",
                         haptic_tcp=f"{s.haptic.tcp_host}:{self.haptic.tcp_port}",
                         robot=f"{s.robot.host}:{s.robot.rtde_port}", mock_ports=mock_ports)

    def request_stop(self) -> None:
        if self._stop.is_set() and self._shutting_down:
            # A second signal while shutting down: the operator wants out now. The control
            # program's watchdog halts the arm once heartbeats stop.
            log.warning("second stop signal during shutdown: exiting now")
            os._exit(128 + signal.SIGTERM)
        self._stop.set()

    async def wait(self) -> None:
        stop = asyncio.create_task(self._stop.wait())
        failed = asyncio.create_task(self.supervisor.stopping.wait())
        await asyncio.wait({stop, failed}, return_when=asyncio.FIRST_COMPLETED)
        stop.cancel()
        failed.cancel()
        if self.supervisor.failure is not None:
            self.exit_status = 1

    async def shutdown(self) -> None:
        """Robot motion first, then everything else; bounded (SHUTDOWN_BOUND_S) in every state.

        Safe after a partial start (a signal during start-up): only what was built is closed.
        """
        self._shutting_down = True
        control = getattr(self, "control", None)
        if control is not None:
            log.info("shutting down: stopping robot motion")
            control.stop("shutdown")
        robot: RobotDriver | None = getattr(self, "robot", None)  # absent when a signal came before the build
        if robot is None or not robot.connected:
            log.info("robot not connected: nothing to stop from here (the control program's watchdog halts it)")
        elif await robot.stop_motion(timeout_s=ROBOT_STOP_TIMEOUT_S):
            log.info("robot motion stopped and acknowledged")
        else:
            log.warning("robot did not acknowledge the stop within %.0f s; its watchdog halts it when the link "
                        "closes", ROBOT_STOP_TIMEOUT_S)
        try:
            async with asyncio.timeout(CLOSE_BOUND_S):
                await self._close_everything()
        except TimeoutError:
            log.error("shutdown: closing took longer than %.0f s; exiting with what is left open", CLOSE_BOUND_S)
        if not self._child_class_restored:
            self._child_class_restored = True
            realtime.restore_child_class(self._previous_child_class)
        log.info("stopped")

    async def _close_everything(self) -> None:
        await self.supervisor.cancel_all(timeout_s=2.0)
        self.stalls.stop()
        for task in list(self._background):
            await aio.stop_task(task)
        video = getattr(self, "video", None)
        if video is not None:
            await asyncio.to_thread(video.stop)
        log.debug("tasks and video threads stopped")
        now = time.monotonic()
        tap = getattr(self, "tap", None)  # absent when a signal came before the build
        if tap is not None:
            tap.events(now, self.trials.on_daemon_stop(now))
            if tap.recorder is not None:
                await asyncio.to_thread(tap.close)
        for name in ("haptic", "twin"):
            endpoint = getattr(self, name, None)
            if endpoint is not None:
                await endpoint.close()
        log.debug("sockets closed")
        for mock in reversed(self.mocks):
            await mock.stop()
            log.debug("stopped %s", type(mock).__name__)
