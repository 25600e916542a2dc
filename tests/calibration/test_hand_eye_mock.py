"""End to end against the mock robot (real RTDE + servo program over loopback), the mock
camera rendering OpenCV's board on the table, and the haptic dead-man."""

import asyncio
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from grasplook.calibration.cli import run_hand_eye
from grasplook.calibration.errors import MotionAborted
from grasplook.calibration.motion import Mover
from grasplook.calibration.report import difference, snippet
from grasplook.calibration.session import build_driver, targets_for
from grasplook.config import Settings
from grasplook.daemon.stalls import StallMonitor
from grasplook.kinematics import pose_to_transform
from grasplook.mocks.ur.controller import MockRobot

TRUE_POSE = (0.008, 0.068, 0.04, 0.03, -0.04, 0.05)   # 14.5 mm and 4 deg from the configured pose
# The shared test machine can stall the event loop for 100+ ms: wider watchdog and dead-man windows
# than the defaults, so a stall does not stop the arm (which would be right, and fail the test).
LOADED_MACHINE = {"GRASPLOOK_ROBOT__WATCHDOG_S": "0.3", "GRASPLOOK_CALIBRATION__DEADMAN_TIMEOUT_S": "0.5"}


def _settings(**calibration):
    s = Settings()
    camera = s.camera.model_copy(update={"mock": s.camera.mock.model_copy(update={"true_cam2flange": TRUE_POSE})})
    cal = s.calibration.model_copy(update={"poses": 6, "speed_rad_s": 1.0, "accel_rad_s2": 3.0, "settle_s": 0.1,
                                           "deadman_timeout_s": 0.5, **calibration})
    robot = s.robot.model_copy(update={"watchdog_s": 0.3})
    return s.model_copy(update={"camera": camera, "calibration": cal, "robot": robot})


@pytest.mark.slow
@pytest.mark.parametrize("deadman", ["haptic", "twin"])
async def test_mock_calibration_recovers_the_true_mounting(deadman):
    report, truth = await asyncio.wait_for(run_hand_eye(_settings(deadman=deadman), mock=True), 90)
    assert len(report.views) >= 5
    mm, deg = difference(truth, report.result.best.cam2flange)
    assert mm < 2.0 and deg < 0.5
    before_mm, before_deg = difference(truth, pose_to_transform(Settings().camera.cam2flange))
    assert before_mm > 10 and before_deg > 3        # it really had something to find
    text = snippet(report)
    import tomllib
    found = tomllib.loads(text)["cam2flange"]
    assert difference(pose_to_transform(found), truth)[0] < 2.0


class _Switch:
    def __init__(self):
        self.on = True

    def held(self, now_s):
        return self.on

    def release(self):
        self.on = False


@pytest.fixture
def host_stalls():
    """Host stalls (a VM paused, `make test-stalls`) as the daemon sees them: the robot's watchdog
    rightly halts the program then, and the mover releases the dead-man."""
    monitor = StallMonitor()
    monitor.start()
    yield monitor
    monitor.stop()


async def _hold_until(done, move, switch, mover, host_stalls, timeout_s, tries=4):
    """Hold the dead-man until done() or the move ends; where a link fault released it and a
    host stall came with it, press again (as an operator would), at most *tries* times."""
    for _ in range(tries):
        switch.on = True
        pressed_s, faults = time.monotonic(), mover.link_faults
        while not (done() or move.done()) and switch.on and time.monotonic() - pressed_s < timeout_s:
            await asyncio.sleep(0.01)
        if switch.on or move.done() or done():
            return
        assert mover.link_faults > faults
        assert host_stalls.stall_between(pressed_s, time.monotonic()) is not None, \
            "the mover lost the robot link with no host stall to explain it"
    raise AssertionError(f"host stalls released the dead-man {tries} times")


async def _rig():
    s = Settings()
    robot = MockRobot("ur3", rtde_port=0, script_port=0, dashboard_port=0, q_rad=s.mock.robot_start_q_rad)
    await robot.start()
    p = robot.ports
    rs = s.robot.model_copy(update={"rtde_port": p.rtde, "script_port": p.script, "dashboard_port": p.dashboard,
                                    "power_on_at_start": True, "watchdog_s": 0.3})
    return robot, s.model_copy(update={"robot": rs})


async def test_releasing_the_deadman_holds_the_arm_and_a_press_resumes(host_stalls):
    robot, s = await _rig()
    switch = _Switch()
    mover = None
    driver = build_driver(s, lambda st: mover.on_state(st))
    mover = Mover(driver, switch, speed_rad_s=0.5, accel_rad_s2=2.0, wait_s=5.0, max_link_faults=8)
    task = asyncio.create_task(driver.run())
    try:
        for _ in range(200):
            if driver.ready:
                break
            await asyncio.sleep(0.05)
        q0 = np.array(driver.state.q_rad)
        target = tuple(q0 + np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.3]))
        move = asyncio.create_task(mover.move_to(target))
        await _hold_until(lambda: driver.state.q_rad[0] - q0[0] > 0.05, move, switch, mover, host_stalls, 3.0)
        switch.on = False
        for _ in range(300):                                          # the hold takes effect
            await asyncio.sleep(0.01)
            if max(map(abs, driver.state.qd_rad_s)) < 0.001:
                break
        await asyncio.sleep(0.1)
        q_held = np.array(driver.state.q_rad)
        assert max(map(abs, driver.state.qd_rad_s)) < 0.01           # stopped
        assert 0.05 < q_held[0] - q0[0] < 0.35                       # part-way
        await asyncio.sleep(0.3)
        assert np.allclose(driver.state.q_rad, q_held, atol=1e-4)    # and stays there
        assert not move.done()
        await _hold_until(lambda: False, move, switch, mover, host_stalls, 5.0)
        await asyncio.wait_for(move, 0.1)
        assert np.allclose(driver.state.q_rad, target, atol=3e-3)
        assert mover.releases == 1
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await robot.stop()


async def test_a_lost_link_holds_the_arm_until_the_link_is_back_and_a_new_press(host_stalls):
    robot, s = await _rig()
    switch = _Switch()
    prompts = []
    mover = None
    driver = build_driver(s, lambda st: mover.on_state(st))
    mover = Mover(driver, switch, speed_rad_s=0.5, accel_rad_s2=2.0, wait_s=10.0, max_link_faults=8,
                  on_prompt=prompts.append)
    task = asyncio.create_task(driver.run())
    try:
        for _ in range(200):
            if driver.ready:
                break
            await asyncio.sleep(0.05)
        q0 = np.array(driver.state.q_rad)
        target = tuple(q0 + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
        move = asyncio.create_task(mover.move_to(target))
        await _hold_until(lambda: driver.state.q_rad[0] - q0[0] > 0.05, move, switch, mover, host_stalls, 3.0)
        faults = mover.link_faults
        robot.set_streaming(False)                  # the link goes silent: the program's watchdog stops the arm
        for _ in range(300):
            if not switch.on:
                break
            await asyncio.sleep(0.01)
        assert not switch.on and mover.link_faults == faults + 1   # the fault released the dead-man
        robot.set_streaming(True)
        await asyncio.sleep(1.5)                    # the link is back, but nobody pressed again
        assert not move.done()
        assert np.allclose(driver.state.q_rad[0], robot.history()[-1].q_rad[0], atol=1e-3)
        moved_so_far = driver.state.q_rad[0] - q0[0]
        assert moved_so_far < 0.45
        await _hold_until(lambda: False, move, switch, mover, host_stalls, 8.0)   # the new press
        await asyncio.wait_for(move, 0.1)
        assert np.allclose(driver.state.q_rad, target, atol=3e-3)
        assert any("press the dead-man again" in p for p in prompts)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await robot.stop()


async def test_protective_stop_aborts_the_motion():
    robot, s = await _rig()
    mover = None
    driver = build_driver(s, lambda st: mover.on_state(st))
    mover = Mover(driver, _Switch(), speed_rad_s=0.5, accel_rad_s2=2.0)
    task = asyncio.create_task(driver.run())
    try:
        for _ in range(200):
            if driver.ready:
                break
            await asyncio.sleep(0.05)
        target = tuple(np.array(driver.state.q_rad) + 0.5)
        move = asyncio.create_task(mover.move_to(target))
        await asyncio.sleep(0.4)
        robot.protective_stop()
        with pytest.raises(MotionAborted, match="safety mode|not ready|not running"):
            await asyncio.wait_for(move, 2.0)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await robot.stop()


def _cli(args, env_extra=None, timeout=120):
    import os

    env = dict(os.environ, **LOADED_MACHINE, **(env_extra or {}))
    return subprocess.run([sys.executable, "-m", "grasplook", "calibrate", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_cli_refuses_too_few_poses_without_moving(tmp_path):
    q = Settings().mock.robot_start_q_rad
    targets = targets_for(Settings(), q)[:3]
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps({"q_rad": [list(t) for t in targets]}))
    out = tmp_path / "c2f.toml"
    r = _cli(["hand-eye", "--mock", "--poses", str(poses), "--out", str(out)])
    assert r.returncode == 1, r.stderr
    assert "only 3 view(s) to visit" in r.stderr and "not moved" in r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_cli_refuses_poses_rotating_about_one_axis(tmp_path):
    base = targets_for(Settings(), Settings().mock.robot_start_q_rad)[0]
    rows = [list(base[:5]) + [base[5] + 0.12 * k] for k in range(6)]   # wrist 3 only
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps({"q_rad": rows}))
    r = _cli(["hand-eye", "--mock", "--poses", str(poses)],
             {"GRASPLOOK_CALIBRATION__SPEED_RAD_S": "1.0", "GRASPLOOK_CALIBRATION__ACCEL_RAD_S2": "3.0",
              "GRASPLOOK_CALIBRATION__SETTLE_S": "0.1"})
    assert r.returncode == 1, r.stderr
    assert "one axis only" in r.stderr


def test_cli_rejects_a_malformed_pose_file(tmp_path):
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps({"q_rad": [[0.0, 1.0]]}))
    r = _cli(["hand-eye", "--mock", "--poses", str(poses)])
    assert r.returncode == 1
    assert "pose 0 is not 6 finite joint angles" in r.stderr


def test_cli_writes_the_board(tmp_path):
    r = _cli(["board", "--out", str(tmp_path / "board.png"), "--dpi", "150"])
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "board.png").stat().st_size > 1000
    assert "7x5 squares of 30 mm" in r.stdout
