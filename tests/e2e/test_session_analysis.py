"""A session recorded by `serve --mock` analyses into the paper's tables and figures."""

import math
import time

import numpy as np
import pytest

from grasplook.config import Settings
from grasplook.kinematics import get_model, tcp2base
from grasplook.trials.analysis import analyze
from grasplook.twin.client import TwinClient
from tests.e2e.daemon import start_daemon

pytestmark = pytest.mark.slow

SETTINGS = Settings()
MODEL = get_model(SETTINGS.robot.model)


def expected_tcp(delta_haptic_m) -> np.ndarray:
    tcp2flange = np.eye(4)
    tcp2flange[:3, 3] = SETTINGS.robot.tcp2flange_m
    start = tcp2base(MODEL, SETTINGS.mock.robot_start_q_rad, tcp2flange)[:3, 3]
    return start + SETTINGS.mapping.scale * np.asarray(SETTINGS.mapping.haptic2base_rotation) @ delta_haptic_m


async def _make_up_after_host_stalls(daemon, twin, haptic, target, delta, tries=3):
    """After a host stall disengaged the reach, the arm stopped short of the handle's target
    (its following lag at that moment) and the re-engage, in clutch mode, kept it there: as an
    operator watching the arm would, move the handle on by what is left. Only after a named
    host stall: without one the arm must be on the target by itself."""
    handle = tuple(float(v) for v in delta)
    to_haptic = np.asarray(SETTINGS.mapping.haptic2base_rotation).T / SETTINGS.mapping.scale
    for _ in range(tries):
        if "host_stall" not in daemon.disengages():
            break
        left_m = target - np.asarray(twin.state["robot"]["tcp"][:3])
        if np.linalg.norm(left_m) < 0.001:
            break
        start, step = handle, to_haptic @ left_m
        await haptic.play(lambda u, start=start, step=step: tuple(a + b * u for a, b in zip(start, step)), 0.5)
        handle = tuple(a + b for a, b in zip(start, step))
        await haptic.play(lambda u, end=handle: end, 0.5)
    return handle


async def _close_gripper(twin, haptic, handle, timeout_s=6.0):
    """Close the gripper where the handle is and hold the close, as an operator holds the
    trigger, until the twin shows the gripper half closed: only then has the session recorded
    the command (the gripper channel is written as the gripper moves). A host stall during the
    close disengages the operator, who carries on (re-engages) and keeps holding; bounded."""
    await haptic.play(lambda u: handle, 0.4, gripper=1.0)
    deadline = time.monotonic() + timeout_s
    while twin.state["robot"]["gripper"] < 0.5:
        assert time.monotonic() < deadline, f"the gripper did not close in {timeout_s} s: {twin.state['robot']}"
        await haptic.play(lambda u: handle, 0.2, gripper=1.0)


async def test_recorded_trial_analyses_into_tables_and_figures(tmp_path):
    daemon = start_daemon(tmp_path)
    try:
        delta = np.array([-0.03, 0.0, -0.02])
        target = expected_tcp(delta)
        async with TwinClient(daemon.twin_url) as twin:
            await twin.wait_for_state(lambda s: s["robot"]["program_ready"], timeout_s=15)
            reply = await twin.command("trial_start", participant="P01", mode="VR", attempt=1,
                                       target_m=[float(v) for v in target])
            assert reply["type"] == "ack", reply
            haptic = daemon.operator()
            await haptic.release()
            await haptic.play(lambda u: tuple(delta * u), 1.5)
            await haptic.play(lambda u: tuple(delta), 0.8)            # settle on the target
            handle = await _make_up_after_host_stalls(daemon, twin, haptic, target, delta)
            await _close_gripper(twin, haptic, handle)                 # the grasp
            haptic.close()
            assert (await twin.command("trial_stop", outcome="success"))["type"] == "ack"
        assert daemon.terminate() == 0
    finally:
        if daemon.process.poll() is None:
            daemon.process.kill()
    sessions = list((tmp_path / "sessions").iterdir())
    assert len(sessions) == 1
    result = analyze(sessions, tmp_path / "out")
    (trial,) = result.metrics
    assert trial.participant == "P01" and trial.mode == "VR" and trial.grasped and trial.outcome == "success"
    straight = float(np.linalg.norm(SETTINGS.mapping.scale * delta))
    assert trial.ideal_length_m == pytest.approx(straight, abs=0.005)
    assert straight - 0.005 <= trial.path_length_m <= straight * 1.15  # a smooth, nearly straight reach
    assert trial.grasp_error_mm < 3.0  # closed where the target was
    assert math.isfinite(trial.task_time_s) and trial.task_time_s > 2.0
    names = {p.name for p in result.outputs}
    assert {"table2.csv", "table3.csv"} <= names
    assert any(n.endswith(".png") for n in names) and any(n.endswith(".svg") for n in names)
