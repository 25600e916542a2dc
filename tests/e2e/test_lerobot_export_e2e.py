"""`serve --mock` records two trials with two cameras at 30 fps; `grasplook export lerobot` turns
the session into a dataset, read back by pyarrow and PyAV (tests/lerobot_reader.py) and checked
column by column against the MCAP: state and action at the grid times, one video frame per row
showing the recorded JPEG's picture, timestamps, contiguous ranges, stats from the columns."""

import asyncio
import base64
import json
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from grasplook.trials.reader import read_recording
from grasplook.twin.client import TwinClient
from tests import lerobot_reader as reader
from tests.e2e.daemon import start_daemon

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

FPS = 30
CAMERAS = ("wrist", "isometric")
# Small frames so that two mock renderers keep 30 fps on a loaded 2-core machine.
COMMON = "width = 160, height = 120, fps = 30.0, max_width_px = 160, record_rate_hz = 30.0"
VIDEO = ('[{id = "wrist", source = "mock:tool", ' + COMMON + '}, '
         '{id = "isometric", source = "mock:isometric", ' + COMMON + '}]')


async def _record_two_trials(tmp_path):
    daemon = start_daemon(tmp_path, {"GRASPLOOK_VIDEO": VIDEO})
    try:
        async with TwinClient(daemon.twin_url) as twin:
            await twin.wait_for_state(lambda s: s["robot"]["program_ready"], timeout_s=30)
            deadline = time.monotonic() + 30
            while not all(c["recorded"] > 0 for c in daemon.health()["video"]):  # both cameras recording
                assert time.monotonic() < deadline, daemon.health()["video"]
                await asyncio.sleep(0.1)
            haptic = daemon.operator()
            for attempt, outcome in ((1, "success"), (2, "fail")):
                reply = await twin.command("trial_start", participant="P01", mode="VR", attempt=attempt)
                assert reply["type"] == "ack", reply
                await haptic.release()
                delta = np.array([-0.02, 0.01 * attempt, -0.01])
                await haptic.play(lambda u, d=delta: tuple(d * u), 1.2)
                await haptic.play(lambda u, d=delta: tuple(d), 0.4, gripper=1.0)
                await haptic.release(tuple(delta), 0.1)
                assert (await twin.command("trial_stop", outcome=outcome))["type"] == "ack"
            haptic.close()
        assert daemon.terminate() == 0
    finally:
        if daemon.process.poll() is None:
            daemon.process.kill()
    (session,) = (tmp_path / "sessions").iterdir()
    return session


async def test_a_recorded_session_exports_to_a_dataset_that_matches_the_recording(tmp_path):
    session = await _record_two_trials(tmp_path)
    out = tmp_path / "dataset"
    run = subprocess.run([sys.executable, "-m", "grasplook", "export", "lerobot", str(session), "--out", str(out),
                          "--fps", str(FPS), "--max-gap-ms", "400", "--quiet"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "2 episodes" in run.stdout and "cameras: isometric, wrist" in run.stdout

    info = reader.check_layout(out)
    data, episodes = reader.rows(out), reader.episodes(out)
    assert info["total_episodes"] == 2 and info["robot_type"] == "ur3_robotiq_2f85"
    assert [ep["grasplook/outcome"] for ep in episodes] == ["success", "fail"]
    n = info["total_frames"]
    np.testing.assert_array_equal(data["index"], np.arange(n))
    np.testing.assert_array_equal(data["timestamp"], (data["frame_index"] / FPS).astype(np.float32))

    rec = read_recording(session)
    robot_t = np.array([t for t, _ in rec.channel("robot")])
    robot_q = np.array([m["q_rad"] for _, m in rec.channel("robot")], dtype=np.float32)
    target_t = np.array([t for t, _ in rec.channel("target")])
    target_q = np.array([m["q_rad"] for _, m in rec.channel("target")], dtype=np.float32)
    engages = [t for t, e in rec.channel("events") if e["event"] == "engage"]
    disengages = [t for t, e in rec.channel("events") if e["event"] == "disengage"]
    starts = [t for t, e in rec.channel("events") if e["event"] == "trial_start"]
    frames = {c: reader.decode(out / info["video_path"].format(video_key=f"observation.images.{c}",
                                                               chunk_index=0, file_index=0)) for c in CAMERAS}
    captures = {c: np.array([t for t, _ in rec.channel(f"video/{c}")]) for c in CAMERAS}
    jpegs = {c: [m["data"] for _, m in rec.channel(f"video/{c}")] for c in CAMERAS}
    start = 0
    for ep, start_s in zip(episodes, starts):
        assert ep["dataset_from_index"] == start and ep["grasplook/start_s"] == pytest.approx(start_s, abs=1e-9)
        rows = slice(start, ep["dataset_to_index"])
        grid = start_s + np.arange(ep["length"]) / FPS
        newest = np.searchsorted(robot_t, grid, side="right") - 1
        assert (newest >= 0).all()
        np.testing.assert_array_equal(data["observation.state"][rows, :6], robot_q[newest])
        since = np.array([max([e for e in engages if e <= g], default=-np.inf) for g in grid])
        engaged = np.array([any(a <= g < b for a, b in zip(engages, disengages + [np.inf])) for g in grid])
        sent = np.searchsorted(target_t, grid, side="right") - 1
        fresh = engaged & (sent >= 0) & (target_t[np.clip(sent, 0, None)] >= since)
        assert fresh.sum() > 0.5 * ep["length"], "the operator moved the arm for most of each trial"
        action = data["action"][rows, :6]
        np.testing.assert_array_equal(action[fresh], target_q[sent[fresh]])
        np.testing.assert_array_equal(action[~fresh], robot_q[newest[~fresh]])
        np.testing.assert_array_equal(data["teleop.flags"][rows, 0], engaged.astype(np.float32))
        for camera in CAMERAS:
            key = f"observation.images.{camera}"
            from_s = ep[f"videos/{key}/from_timestamp"]
            for k in range(ep["length"]):
                pts_s, rgb = frames[camera][start + k]
                assert abs(pts_s - (from_s + k / FPS)) < 1e-4
                ordinal = int(np.argmin(np.abs(captures[camera] - grid[k])))
                recorded = cv2.imdecode(np.frombuffer(base64.b64decode(jpegs[camera][ordinal]), np.uint8),
                                        cv2.IMREAD_COLOR)[:, :, ::-1]
                assert reader.psnr_db(rgb, recorded[: rgb.shape[0], : rgb.shape[1]]) > 30.0, (camera, k)
        start = ep["dataset_to_index"]
    assert start == n and all(len(f) == n for f in frames.values())  # one frame per row

    stats = json.loads((out / "meta" / "stats.json").read_text())
    for name in ("observation.state", "action", "teleop.tcp_pose"):
        np.testing.assert_allclose(stats[name]["min"], data[name].min(axis=0), rtol=1e-6)
        np.testing.assert_allclose(stats[name]["max"], data[name].max(axis=0), rtol=1e-6)
        np.testing.assert_allclose(stats[name]["mean"], data[name].astype(np.float64).mean(axis=0),
                                   rtol=1e-5, atol=1e-7)
        assert stats[name]["count"] == [n]
