"""One hand-eye calibration run: connect, move through the views, picture the board, solve.

The parts come in from outside (the CLI builds them, real or mock): the ``Settings``, a
frame source factory ``pose_at -> FrameSource`` and a started dead-man. The robot is
driven through our own servo program by a :class:`~grasplook.io.ur.driver.RobotDriver`
and :class:`~grasplook.calibration.motion.Mover`; nothing moves before the views are
planned and checked, so a refusal for too few reachable views leaves the arm where it is.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from grasplook.calibration.board import BoardDetector, BoardObservation
from grasplook.calibration.deadman import DeadMan
from grasplook.calibration.errors import CalibrationError
from grasplook.calibration.intrinsics import IntrinsicsCheck, check_intrinsics
from grasplook.calibration.motion import Mover
from grasplook.calibration.poses import Workspace, generate_views, load_targets, path_violation, plan_targets
from grasplook.calibration.solve import HandEyeResult, solve_hand_eye
from grasplook.io.ur.driver import RobotDriver
from grasplook.kinematics import flange2base, get_model, pose_to_transform
from grasplook.vision.frames import Intrinsics
from grasplook.vision.runtime.handeye import JointHistory

log = logging.getLogger("grasplook.calibration")

CANDIDATES_PER_VIEW = 4       # generated views per wanted one (unreachable ones are dropped)
READY_TIMEOUT_S = 15.0
CAPTURE_TRIES = 3


@dataclass
class View:
    index: int
    q_rad: tuple[float, ...]
    flange2base: np.ndarray
    observation: BoardObservation
    intrinsics: Intrinsics


@dataclass
class Report:
    result: HandEyeResult
    views: list[View]
    skipped: list[str] = field(default_factory=list)
    configured_cam2flange: np.ndarray | None = None
    intrinsics: IntrinsicsCheck | None = None
    elapsed_s: float = 0.0


def workspace_of(settings) -> Workspace:
    model = get_model(settings.robot.model)
    w = settings.workspace
    cx, cy, cz = w.center_m or (0.0, 0.0, model.d1)
    return Workspace((float(cx), float(cy), float(cz)), w.radius_m, w.floor_z_m, w.keepout_radius_m,
                     tuple(settings.robot.tcp2flange_m))


def targets_for(settings, q_start, poses_file=None) -> list[tuple[float, ...]]:
    """The joint targets to visit, checked against the joint limits and the workspace."""
    cal = settings.calibration
    model = get_model(settings.robot.model)
    workspace = workspace_of(settings)
    if poses_file is None:
        views = generate_views(cal.poses * CANDIDATES_PER_VIEW, cal.board_center_base_m, cal.view_distance_m,
                               cal.view_tilt_deg, cal.view_roll_deg, cal.seed)
        return plan_targets(model, views, pose_to_transform(settings.camera.cam2flange), q_start, workspace,
                            cal.poses)
    targets = load_targets(poses_file)
    previous = tuple(q_start)
    for k, q in enumerate(targets):
        for j, (v, (lo, hi)) in enumerate(zip(q, model.joint_limits_rad)):
            if not lo <= v <= hi:
                raise CalibrationError(f"{poses_file}: pose {k} joint {j + 1} at {v:.3f} rad is outside its limits")
        problem = workspace.violation(flange2base(model, q)) or path_violation(model, workspace, previous, q)
        if problem is not None:
            raise CalibrationError(f"{poses_file}: pose {k} or the path to it leaves the workspace ({problem})")
        previous = q
    return targets


def build_driver(settings, on_state) -> RobotDriver:
    r = settings.robot
    return RobotDriver.from_settings(r, model=get_model(r.model), frequency_hz=r.frequency_hz or None,
                                     on_state=on_state)


async def calibrate(settings, source_factory: Callable, deadman: DeadMan, *, poses_file=None,
                    with_intrinsics: bool = False, on_prompt: Callable[[str], None] | None = None) -> Report:
    """Run the whole calibration; raises CalibrationError (MotionAborted) with the reason."""
    started = time.monotonic()
    cal = settings.calibration
    model = get_model(settings.robot.model)
    history = JointHistory(model, max_gap_s=settings.perception.pose_max_gap_s)
    mover: Mover | None = None

    def on_state(state) -> None:
        history.add(state.received_s, state.q_rad)
        if mover is not None:
            mover.on_state(state)

    driver = build_driver(settings, on_state)
    mover = Mover(driver, deadman, speed_rad_s=cal.speed_rad_s, accel_rad_s2=cal.accel_rad_s2, on_prompt=on_prompt)
    robot_task = asyncio.create_task(driver.run(), name="calibration-robot")
    source = None
    views: list[View] = []
    skipped: list[str] = []
    detector = BoardDetector(cal.board, cal.min_corners)
    try:
        await _wait_ready(driver)
        targets = targets_for(settings, driver.state.q_rad, poses_file)  # type: ignore[union-attr]
        if len(targets) < cal.min_views:
            raise CalibrationError(f"only {len(targets)} view(s) to visit (reachable, looking at the board near "
                                   f"{cal.board_center_base_m}; at least {cal.min_views} needed): "
                                   "the arm was not moved")
        source = source_factory(history.pose_at)
        if source is None:
            raise CalibrationError(f"no camera to calibrate ([camera] source = {settings.camera.source})")
        await asyncio.to_thread(source.open)  # the mock builds its scene here: keep the robot link fed
        await _wait_ready(driver)
        log.info("calibration: %d views, joints at most %.2f rad/s", len(targets), cal.speed_rad_s)
        for k, q in enumerate(targets):
            await _wait_ready(driver)   # a reconnect while the arm held still is no motion fault
            await mover.move_to(q)
            settled_s = time.monotonic() + cal.settle_s
            await asyncio.sleep(cal.settle_s)
            view = await _capture(k, source, detector, history, settled_s, cal.max_reprojection_px)
            if isinstance(view, str):
                skipped.append(view)
                log.warning("view %d: %s", k, view)
                continue
            views.append(view)
            log.info("view %d/%d: %d corners, %.2f px", k + 1, len(targets), len(view.observation.corner_ids),
                     view.observation.reprojection_px)
    finally:
        try:
            driver.hold()
            if driver.connected:  # also on Ctrl-C: see the arm stopped before the link closes
                await asyncio.shield(driver.stop_motion(timeout_s=1.0))
        finally:
            robot_task.cancel()
            await asyncio.gather(robot_task, return_exceptions=True)
            if source is not None:
                source.close()
    corners = np.asarray(detector.board.getChessboardCorners(), dtype=np.float64)
    result = solve_hand_eye([v.flange2base for v in views], [v.observation.board2cam for v in views], corners,
                            min_views=cal.min_views, min_rotation_deg=cal.min_rotation_deg)
    intrinsics = None
    if with_intrinsics:
        intrinsics = check_intrinsics(detector.board, [v.observation for v in views], views[-1].intrinsics)
    return Report(result, views, skipped, pose_to_transform(settings.camera.cam2flange), intrinsics,
                  time.monotonic() - started)


async def _wait_ready(driver: RobotDriver) -> None:
    deadline = time.monotonic() + READY_TIMEOUT_S
    while not (driver.ready and driver.state is not None):
        if time.monotonic() > deadline:
            why = f": {driver.last_error}" if driver.last_error else ""
            raise CalibrationError(f"robot {driver.host}:{driver.rtde_port} not ready within {READY_TIMEOUT_S:g} s "
                                   f"(connection {driver.connection_state}{why})")
        await asyncio.sleep(0.05)


async def _capture(k: int, source, detector: BoardDetector, history: JointHistory, settled_s: float,
                   max_reprojection_px: float) -> View | str:
    """A view from the first frame taken after *settled_s*, or the reason there is none."""
    for _ in range(CAPTURE_TRIES):
        frame = await asyncio.to_thread(source.read, 2.0)
        if frame is None or frame.timestamp_s < settled_s:
            continue
        q = history.q_at(frame.timestamp_s)
        if q is None:
            return "no joint state at the frame's time"
        observation = await asyncio.to_thread(detector.detect, frame.colour, frame.intrinsics, frame.timestamp_s)
        if observation is None:
            return f"board not found (fewer than {detector.min_corners} corners)"
        if observation.reprojection_px > max_reprojection_px:
            return f"board pose reprojects at {observation.reprojection_px:.2f} px (> {max_reprojection_px:g})"
        return View(k, tuple(float(v) for v in q), history.pose_at(frame.timestamp_s), observation,  # type: ignore[arg-type]
                    frame.intrinsics)
    return "no frame from the camera"
