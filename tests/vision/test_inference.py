"""Mask R-CNN from an exported weights file (tiny untrained model), and weights errors."""

import asyncio

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from grasplook.vision.classes import CLASS_NAMES  # noqa: E402
from grasplook.vision.errors import WeightsError  # noqa: E402
from grasplook.vision.frames import Intrinsics, RGBDFrame  # noqa: E402
from grasplook.vision.runtime.centering import box_to_roi  # noqa: E402
from grasplook.vision.runtime.inference import MaskRCNNDetector, OracleDetector  # noqa: E402
from grasplook.vision.runtime.service import PerceptionService  # noqa: E402
from grasplook.vision.settings import PerceptionSettings  # noqa: E402


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    from grasplook.vision.models import build_model
    from grasplook.vision.training.presets import get_preset
    from grasplook.vision.weights import export_checkpoint

    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = get_preset("tiny")
    model = build_model(cfg.arch, len(CLASS_NAMES) + 1, **cfg.model_kwargs())
    d = tmp_path_factory.mktemp("w")
    torch.save({"model": model.state_dict(), "config": cfg.to_dict(), "class_names": list(CLASS_NAMES),
                "iteration": 0}, d / "ckpt.pt")
    export_checkpoint(d / "ckpt.pt", d / "model.pt")
    return d / "model.pt"


def frame(h=96, w=128):
    rng = np.random.default_rng(0)
    return RGBDFrame(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), np.full((h, w), 450, np.uint16), 0.001,
                     Intrinsics(w, h, 100.0, 100.0, w / 2, h / 2), 0.0)


def test_detections_have_the_runtime_shape(weights):
    det = MaskRCNNDetector(str(weights), min_size=64, max_size=96, score_threshold=0.0, detections_per_image=5,
                           rpn_post_nms_top_n=20, torch_threads=1)
    assert torch.get_num_threads() == 1
    assert det.input_size == (64, 96) and det.class_names == list(CLASS_NAMES)
    f = frame()
    out = det.detect(f)
    assert len(out) <= 5
    for d in out:
        assert d.class_name in CLASS_NAMES and 0.0 <= d.score <= 1.0
        x0, y0, x1, y1 = box_to_roi(d.box, 128, 96)
        assert d.mask_roi.dtype == bool and d.mask_roi.shape == (y1 - y0, x1 - x0)


def test_score_threshold_from_settings_and_file(weights):
    det = MaskRCNNDetector(str(weights), min_size=64, max_size=96, score_threshold=1.0, torch_threads=1)
    assert det.detect(frame()) == []
    det = MaskRCNNDetector.from_settings(PerceptionSettings(weights=str(weights), min_size=64, max_size=96))
    assert det.score_threshold == 0.5  # from the weights file


def test_mask_threshold_from_the_file_unless_configured(weights, tmp_path):
    from grasplook.vision.weights import export_checkpoint

    low = tmp_path / "low.pt"
    export_checkpoint(weights.parent / "ckpt.pt", low, mask_threshold=0.05)
    assert MaskRCNNDetector(str(weights), min_size=64, max_size=96).mask_threshold == 0.5  # the default
    pixels = {}
    for name, settings in (("file 0.05", PerceptionSettings(weights=str(low))),
                           ("configured 0.95", PerceptionSettings(weights=str(low), mask_threshold=0.95))):
        det = MaskRCNNDetector.from_settings(settings.model_copy(update={
            "min_size": 64, "max_size": 96, "score_threshold": 0.0, "detections_per_image": 5}))
        dets = det.detect(frame())
        assert dets, "the untrained tiny model still proposes boxes at score 0"
        pixels[name] = sum(int(d.mask_roi.sum()) for d in dets)
    assert pixels["file 0.05"] > pixels["configured 0.95"]


def test_bad_weights_file(tmp_path):
    p = tmp_path / "bad.pt"
    p.write_bytes(b"not a torch file")
    with pytest.raises(WeightsError):
        MaskRCNNDetector(str(p))


async def test_runtime_turns_off_on_malformed_weights(tmp_path):
    p = tmp_path / "bad.pt"
    torch.save({"format": "something-else"}, p)

    class Src:
        name = "s"

        def open(self):
            pass

        def read(self, timeout_s=1.0):
            return frame()

        def close(self):
            pass

    svc = PerceptionService(PerceptionSettings(weights=str(p)), Src(), pose_at=lambda t: np.eye(4))
    assert svc.enabled
    await asyncio.wait_for(svc.run(), 40.0)  # spawns the detector child (imports torch): slow on a busy host
    st = svc.status
    assert not st["enabled"] and st["state"] == "failed" and "format" in st["reason"]
    assert "grasplook export" in st["reason"]


def test_oracle_needs_ground_truth():
    from grasplook.vision.errors import VisionError

    with pytest.raises(VisionError, match="ground truth"):
        OracleDetector().detect(frame())
