"""Mask R-CNN in a child process gives the same detections as in this process."""

from pathlib import Path

import numpy as np
import pytest

from grasplook.vision.errors import VisionError
from grasplook.vision.runtime.detector_process import ProcessDetector
from grasplook.vision.runtime.inference import MaskRCNNDetector
from grasplook.vision.settings import PerceptionSettings

SHIPPED = Path(__file__).resolve().parents[2] / "grasplook" / "data" / "models" / "cpu_mobilenet.pt"


class Frame:
    def __init__(self, colour):
        self.colour = colour
        self.shape = colour.shape[:2]


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped model (make model)")
def test_child_process_matches_in_process():
    settings = PerceptionSettings(weights=str(SHIPPED), score_threshold=0.05)
    rng = np.random.default_rng(0)
    frame = Frame(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8))
    local = MaskRCNNDetector.from_settings(settings).detect(frame)
    remote = ProcessDetector(settings)
    try:
        got = remote.detect(frame)
        assert remote.arch == "mobilenet_v3_fpn"
    finally:
        remote.close()
    assert [(d.class_name, round(d.score, 4)) for d in got] == [(d.class_name, round(d.score, 4)) for d in local]


def test_a_bad_weights_file_is_reported(tmp_path):
    bogus = tmp_path / "bogus.pt"
    bogus.write_bytes(b"not a checkpoint")
    with pytest.raises(VisionError, match="detector process"):
        ProcessDetector(PerceptionSettings(weights=str(bogus)), start_timeout_s=60)


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped model (make model)")
def test_located_in_the_child_as_in_this_process():
    """The frame work (depth, centring, camera → base) in the child gives the observations this
    process would compute from the same detections, on a mock-camera frame of the lab scene."""
    from grasplook.mocks.camera.scene import HOME_CAM2BASE
    from grasplook.mocks.camera.source import MockCamera
    from grasplook.vision.runtime.centering import CenteringParams
    from grasplook.vision.runtime.locate import locate

    settings = PerceptionSettings(weights=str(SHIPPED), score_threshold=0.05)
    camera = MockCamera(lambda t: None, np.eye(4), width=424, height=240)
    frame = camera.render_at(1.0, flange2base=HOME_CAM2BASE)
    cam2base = frame.cam2base
    detections = MaskRCNNDetector.from_settings(settings).detect(frame)
    local = locate(detections, frame, cam2base, settings, CenteringParams.from_settings(settings))
    remote = ProcessDetector(settings)
    try:
        n, got, inference_s, locate_s = remote.detect_and_locate(frame, cam2base)
    finally:
        remote.close()
    assert n == len(detections) and inference_s > 0 and locate_s >= 0
    assert local, "nothing located in the mock scene: the comparison would be empty"
    assert [(o.class_name, round(o.score, 4)) for o in got] == [(o.class_name, round(o.score, 4)) for o in local]
    for a, b in zip(got, local):
        assert a.position_base_m == pytest.approx(b.position_base_m, abs=1e-9) and a.t_s == b.t_s
