"""PerceptionService end to end on the mock camera (oracle detector), and its failure policy."""

import asyncio
import time

import numpy as np
import pytest

from grasplook.daemon.sources import make_frame_source
from grasplook.kinematics import get_model, solve_all
from grasplook.mocks.camera.scene import HOME_CAM2BASE
from grasplook.vision.frames import FrameSource, Intrinsics, RGBDFrame
from grasplook.vision.runtime.handeye import JointHistory, cam2flange_from_pose
from grasplook.vision.runtime.inference import Detection
from grasplook.vision.runtime.recording import RecordingSource, RecordingWriter
from grasplook.vision.runtime.service import PerceptionService, positions_error_m
from grasplook.vision.settings import CameraSettings, PerceptionSettings

MODEL = get_model("ur3")
CAMERA = CameraSettings(source="mock")
CAM2FLANGE = cam2flange_from_pose(CAMERA.cam2flange)
Q_HOME = solve_all(MODEL, HOME_CAM2BASE @ np.linalg.inv(CAM2FLANGE))[0]


async def wait_for(cond, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        await asyncio.sleep(0.02)
    return True


def test_off_without_weights_and_says_how_to_get_them():
    svc = PerceptionService(PerceptionSettings(), _NeverSource(), pose_at=lambda t: np.eye(4))
    st = svc.status
    assert st["enabled"] is False and st["state"] == "off"
    assert "no weights configured" in st["reason"] and "grasplook train" in st["reason"]
    assert svc.objects(0.0) == []
    asyncio.run(asyncio.wait_for(svc.run(), 1.0))  # returns at once


def test_off_when_weights_file_missing_or_camera_none(tmp_path):
    svc = PerceptionService(PerceptionSettings(weights=str(tmp_path / "nope.pt")), _NeverSource())
    assert not svc.enabled and "not found" in svc.status["reason"]
    svc = PerceptionService(PerceptionSettings(detector="oracle"), None)
    assert not svc.enabled and "no camera" in svc.status["reason"]
    svc = PerceptionService(PerceptionSettings(enabled=False, detector="oracle"), _NeverSource())
    assert not svc.enabled and "disabled" in svc.status["reason"]


async def test_mock_camera_objects_reach_the_twin_in_base_frame():
    history = JointHistory(MODEL)
    stop = asyncio.Event()

    async def rtde():  # the lead's driver does this from each RTDE package
        while not stop.is_set():
            history.add(time.monotonic(), Q_HOME)
            await asyncio.sleep(0.008)

    feeder = asyncio.create_task(rtde())
    await asyncio.sleep(0.05)
    settings = PerceptionSettings(detector="oracle", max_rate_hz=20.0,
                                  workspace_min_base_m=(-1.0, -1.5, 0.005), workspace_max_base_m=(1.0, 0.5, 1.0))
    svc = PerceptionService.from_config(settings, CAMERA, source=make_frame_source(CAMERA, history.pose_at),
                                        pose_at=history.pose_at)
    assert svc.enabled and svc.status["detector"] == "oracle"
    task = asyncio.create_task(svc.run())
    try:
        assert await wait_for(lambda: len(svc.objects()) >= 8 and svc.status["frames"] >= 3, 20.0)
        objs = svc.objects()
        st = svc.status
        assert st["state"] == "running" and st["fps"] > 0 and st["latency_ms"] is not None
        truth = [(o.class_name, o.centre_base_m) for o in svc.source.objects]
        err = positions_error_m(objs, truth)
        assert len(err) == 8
        assert np.percentile(err, 95) < 0.008 or sorted(err)[-2] < 0.008  # oblique view: see test_mock_camera
        assert all(o["age"] < 1.0 and o["distance_mask"] > 0.3 for o in objs)
        assert len({o["id"] for o in objs}) == len(objs)
    finally:
        task.cancel()
        stop.set()
        await asyncio.wait({task, feeder}, timeout=5.0)  # bounded teardown
    assert svc.status["state"] == "idle"


class _NeverSource(FrameSource):
    name = "never"

    def open(self):
        pass

    def read(self, timeout_s=1.0):
        time.sleep(min(timeout_s, 0.01))
        return None


class _FlakySource(FrameSource):
    """Raises on the first reads, then delivers tiny frames."""

    name = "flaky"

    def __init__(self, failures):
        self.failures = failures
        self.opens = 0
        self.closes = 0

    def open(self):
        self.opens += 1

    def read(self, timeout_s=1.0):
        if self.failures > 0:
            self.failures -= 1
            raise OSError("USB reset")
        time.sleep(0.005)
        return RGBDFrame(np.zeros((48, 64, 3), np.uint8), np.full((48, 64), 500, np.uint16), 0.001,
                         Intrinsics(64, 48, 60.0, 60.0, 32.0, 24.0), time.monotonic(), cam2base=np.eye(4))

    def close(self):
        self.closes += 1


class _BoxDetector:
    name = "fixed"

    def __init__(self, delay_s=0.0):
        self.delay_s = delay_s
        self.seen = []

    def detect(self, frame):
        self.seen.append(frame.frame_number)
        time.sleep(self.delay_s)
        return [Detection("swab", 0.9, (20.0, 10.0, 40.0, 30.0), np.ones((20, 20), bool))]


async def test_restarts_with_backoff_after_source_errors():
    src = _FlakySource(failures=3)
    settings = PerceptionSettings(restart_initial_s=0.01, restart_max_s=0.04, max_rate_hz=100.0)
    svc = PerceptionService(settings, src, pose_at=None, detector=_BoxDetector())
    task = asyncio.create_task(svc.run())
    try:
        assert await wait_for(lambda: svc.status["frames"] >= 2, 5.0)
        st = svc.status
        assert st["restarts"] == 3 and "USB reset" in st["last_error"] and st["state"] == "running"
        assert src.opens == 4 and src.closes == 3
        (obj,) = svc.objects()
        assert obj["class"] == "swab" and obj["position"][2] == pytest.approx(0.5, abs=1e-3)
    finally:
        task.cancel()
        await asyncio.wait({task}, timeout=5.0)  # bounded teardown


async def test_newest_frame_wins_with_a_slow_detector(tmp_path):
    with RecordingWriter(tmp_path / "r") as w:
        for k in range(60):
            w.write(RGBDFrame(np.zeros((48, 64, 3), np.uint8), np.full((48, 64), 500, np.uint16), 0.001,
                              Intrinsics(64, 48, 60.0, 60.0, 32.0, 24.0), k / 100.0, k, cam2base=np.eye(4)))
    det = _BoxDetector(delay_s=0.05)  # 5 frame periods per detection
    svc = PerceptionService(PerceptionSettings(max_rate_hz=100.0), RecordingSource(tmp_path / "r", loop=False),
                            detector=det)
    task = asyncio.create_task(svc.run())
    try:
        assert await wait_for(lambda: len(det.seen) >= 6, 5.0)
    finally:
        task.cancel()
        await asyncio.wait({task}, timeout=5.0)  # bounded teardown
    gaps = np.diff(det.seen)
    assert (gaps >= 1).all() and np.median(gaps) >= 4  # stale frames skipped, never queued


async def test_frames_without_a_pose_are_counted_not_placed():
    svc = PerceptionService(PerceptionSettings(max_rate_hz=100.0), _FlakySource(0), pose_at=lambda t: None,
                            detector=_BoxDetector())
    task = asyncio.create_task(svc.run())
    try:
        assert await wait_for(lambda: svc.status["frames_without_pose"] >= 2, 5.0)
        assert svc.objects() == []
    finally:
        task.cancel()
        await asyncio.wait({task}, timeout=5.0)  # bounded teardown


def test_serve_mock_runs_the_shipped_model_at_the_thresholds_its_file_stores():
    from grasplook.config import Settings
    from grasplook.daemon.sources import SHIPPED_WEIGHTS, perception_and_camera

    perception, camera = perception_and_camera(Settings(), mock=True)
    assert camera.source == "mock"
    if SHIPPED_WEIGHTS.is_file():
        assert perception.weights == str(SHIPPED_WEIGHTS)
        assert perception.score_threshold is None and perception.mask_threshold is None  # the file's
    own = Settings(perception=PerceptionSettings(weights="mine.pt", score_threshold=0.3))
    assert perception_and_camera(own, mock=True)[0] == own.perception  # configured weights: untouched
