"""Detectors: torchvision Mask R-CNN from an inference weights file, and the ground-truth oracle.

A detector turns an :class:`RGBDFrame` into :class:`Detection` s (class, score, box, mask
cropped to the box). ``MaskRCNNDetector`` loads ``grasplook export``'s weights file
(``torch.load(weights_only=True)``, see ``grasplook.vision.weights``) and runs under
``torch.inference_mode`` with a bounded number of torch threads; input size, score threshold
and device come from the settings (or the weights file). ``OracleDetector`` returns the
mock camera's ground truth (tests and benchmarks; score 1.0).

torch is imported only when a Mask R-CNN detector is built.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from grasplook.vision.frames import RGBDFrame
from grasplook.vision.runtime.centering import box_to_roi

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Detection:
    class_name: str
    score: float
    box: tuple[float, float, float, float]   # continuous x1, y1, x2, y2, pixels
    mask_roi: np.ndarray | None              # bool, cropped to centering.box_to_roi(box)


class Detector(Protocol):
    name: str

    def detect(self, frame: RGBDFrame) -> list[Detection]: ...


def set_torch_threads(n: int) -> None:
    """Bound torch's intra-op pool (process-wide) and, if still possible, its inter-op pool."""
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # can only be set once, before any inter-op work
        pass


class OracleDetector:
    """Ground truth from frames that carry it (the mock camera, recordings of it)."""

    name = "oracle"

    def __init__(self, min_visible_fraction: float = 0.0) -> None:
        self.min_visible_fraction = min_visible_fraction

    def detect(self, frame: RGBDFrame) -> list[Detection]:
        if frame.ground_truth is None:
            from grasplook.vision.errors import VisionError

            raise VisionError("oracle detector: this frame source publishes no ground truth (use the mock camera)")
        return [Detection(g.class_name, 1.0, tuple(float(b) for b in g.box), g.mask_roi)  # type: ignore[arg-type]
                for g in frame.ground_truth if g.visible_fraction >= self.min_visible_fraction]


class MaskRCNNDetector:
    """torchvision Mask R-CNN from a weights file. Build it in the thread that will use it."""

    name = "maskrcnn"

    def __init__(self, weights_path: str, device: str = "cpu", min_size: int | None = None,
                 max_size: int | None = None, score_threshold: float | None = None,
                 detections_per_image: int = 20, rpn_post_nms_top_n: int | None = 300,
                 torch_threads: int = 1, mask_threshold: float | None = None) -> None:
        import torch

        from grasplook.vision.weights import DEFAULT_MASK_THRESHOLD, load_inference_model, read_weights

        set_torch_threads(torch_threads)
        meta = {k: v for k, v in read_weights(weights_path).items() if k != "model_state"}
        if score_threshold is None:
            score_threshold = meta.get("score_threshold", 0.5)
        self.score_threshold = float(score_threshold)
        overrides = {"min_size": int(min_size or meta["min_size"]), "max_size": int(max_size or meta["max_size"]),
                     "box_score_thresh": self.score_threshold, "box_detections_per_img": int(detections_per_image)}
        if rpn_post_nms_top_n is not None:
            overrides["rpn_post_nms_top_n_test"] = int(rpn_post_nms_top_n)
            pre_nms = int(meta.get("model_kwargs", {}).get("rpn_pre_nms_top_n_test", 0))
            overrides["rpn_pre_nms_top_n_test"] = max(int(rpn_post_nms_top_n), pre_nms)
        if device == "cuda" and not torch.cuda.is_available():
            from grasplook.vision.errors import VisionError

            raise VisionError("perception.device = cuda but torch sees no CUDA device")
        self.device = torch.device(device)
        self.model, self.meta = load_inference_model(weights_path, device=device, **overrides)
        self.class_names: list[str] = list(self.meta["class_names"])
        self.arch = self.meta["arch"]
        self.mask_threshold = float(mask_threshold if mask_threshold is not None
                                    else self.meta.get("mask_threshold", DEFAULT_MASK_THRESHOLD))
        self.input_size = (overrides["min_size"], overrides["max_size"])
        log.info("perception: %s (%s) from %s on %s, input %s, score >= %.2f, masks > %.2f", self.arch,
                 self.meta.get("preset"), weights_path, device, self.input_size, self.score_threshold,
                 self.mask_threshold)

    @classmethod
    def from_settings(cls, s) -> "MaskRCNNDetector":
        return cls(s.weights, s.device, s.min_size, s.max_size, s.score_threshold, s.detections_per_image,
                   s.rpn_post_nms_top_n, s.torch_threads, s.mask_threshold)

    def detect(self, frame: RGBDFrame) -> list[Detection]:
        import torch

        h, w = frame.shape
        with torch.inference_mode():
            img = torch.from_numpy(frame.colour).to(self.device).permute(2, 0, 1).float().div_(255.0)
            out = self.model([img])[0]
            keep = out["scores"] >= self.score_threshold
            boxes = out["boxes"][keep].cpu().numpy()
            scores = out["scores"][keep].cpu().numpy()
            labels = out["labels"][keep].cpu().numpy()
            masks = out["masks"][keep] if "masks" in out else None
            dets = []
            for k in range(boxes.shape[0]):
                label = int(labels[k])
                if not 1 <= label <= len(self.class_names):
                    continue
                box = tuple(float(b) for b in boxes[k])
                x0, y0, x1, y1 = box_to_roi(box, w, h)
                mask_roi = None
                if masks is not None:
                    mask_roi = (masks[k, 0, y0:y1, x0:x1] > self.mask_threshold).cpu().numpy()
                dets.append(Detection(self.class_names[label - 1], float(scores[k]), box, mask_roi))  # type: ignore[arg-type]
        return dets
