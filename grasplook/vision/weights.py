"""Training checkpoint -> inference weights file, and loading that file back.

The weights file is a plain dict that ``torch.load(path, weights_only=True)`` reads::

    {"format": "grasplook-maskrcnn-1",
     "arch": "mobilenet_v3_fpn",            # models.ARCHS
     "preset": "cpu",
     "class_names": ["cell_scraper", ...],  # label k (1-based) is class_names[k-1]
     "num_classes": 9,                      # background included
     "min_size": 256, "max_size": 342,      # the model's internal resize
     "score_threshold": 0.5,                # suggested for detections shown to users
     "mask_threshold": 0.5,                 # mask probability -> instance pixel (absent in older files: 0.5)
     "model_kwargs": {...},                 # everything models.build_model needs
     "dtype": "float16",                    # of the floating tensors in model_state
     "model_state": {name: tensor},         # MaskRCNN state_dict
     "trained": {"iterations": ..., "config": {...}, "dataset": ..., "train_images": ...}}

``load_inference_model(path)`` -> (model in eval mode, float32, on CPU; the dict without
``model_state``).
"""

from __future__ import annotations

from pathlib import Path

import torch

from grasplook.vision.errors import WeightsError

FORMAT = "grasplook-maskrcnn-1"
DEFAULT_SCORE_THRESHOLD = 0.5
DEFAULT_MASK_THRESHOLD = 0.5


def export_checkpoint(checkpoint_path, out_path, *, half: bool = True,
                      score_threshold: float = DEFAULT_SCORE_THRESHOLD,
                      mask_threshold: float = DEFAULT_MASK_THRESHOLD,
                      inference_settings: dict | None = None) -> dict:
    """Write the inference weights of a training checkpoint; returns the written dict.

    *inference_settings* (``training/inference_settings.py``: the RPN's proposal counts, detections
    per image, ...) replace the trained config's in ``model_kwargs``; ``trained`` keeps that config."""
    from grasplook.vision.training.presets import TrainConfig

    ckpt = _load(checkpoint_path)
    if "model" not in ckpt or "config" not in ckpt:
        raise WeightsError(f"{checkpoint_path}: not a grasplook training checkpoint (no model/config)")
    cfg = TrainConfig.from_dict(ckpt["config"])
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in ckpt["model"].items()}
    kwargs = cfg.model_kwargs()
    kwargs["pretrained_backbone"] = False  # the weights are all in model_state
    kwargs.update(inference_settings or {})
    kwargs = {k: (list(v) if isinstance(v, tuple) else v) for k, v in kwargs.items()}
    doc = {
        "format": FORMAT, "arch": cfg.arch, "preset": cfg.preset,
        "class_names": list(ckpt["class_names"]), "num_classes": len(ckpt["class_names"]) + 1,
        "min_size": cfg.min_size, "max_size": cfg.max_size, "score_threshold": float(score_threshold),
        "mask_threshold": float(mask_threshold), "model_kwargs": kwargs,
        "dtype": "float16" if half else "float32", "model_state": state,
        "trained": {"iterations": int(ckpt["iteration"]), "config": ckpt["config"],
                    "dataset": ckpt.get("dataset"), "train_images": ckpt.get("train_images")},
    }
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_suffix(".tmp")
    torch.save(doc, tmp)
    tmp.replace(out_path)
    return doc


def _load(path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: no such weights file")
    try:
        doc = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling errors come in many types
        raise WeightsError(f"{path}: cannot read ({exc.__class__.__name__}: {exc})") from None
    if not isinstance(doc, dict):
        raise WeightsError(f"{path}: expected a dict, got {type(doc).__name__}")
    return doc


def read_weights(path) -> dict:
    """The weights-file dict (checked); see the module docstring."""
    doc = _load(path)
    if doc.get("format") != FORMAT:
        raise WeightsError(f"{path}: format {doc.get('format')!r}, expected {FORMAT!r}")
    return doc


def build_from_weights(doc: dict, **overrides):
    """A float32 MaskRCNN from a weights dict; *overrides* replace model kwargs (e.g. box_score_thresh)."""
    from grasplook.vision.models import build_model, load_state

    kwargs = dict(doc["model_kwargs"])
    kwargs.update(overrides)
    for k in ("anchor_sizes", "aspect_ratios"):
        if k in kwargs:
            kwargs[k] = tuple(kwargs[k])
    model = build_model(doc["arch"], int(doc["num_classes"]), **kwargs)
    load_state(model, doc["model_state"])
    return model.eval()


def load_inference_model(path, device: str = "cpu", **overrides):
    """(model in eval mode on *device*, metadata dict without model_state)."""
    doc = read_weights(path)
    model = build_from_weights(doc, **overrides).to(device)
    meta = {k: v for k, v in doc.items() if k != "model_state"}
    return model, meta


def load_weights_into(model, path) -> None:
    """Load a weights file's or a checkpoint's model state into *model* (for fine-tuning).

    A model trained without the stride-4 mask level (``models.MaskLevelFPN``) loads into
    one with it: the level starts as P3 upsampled.
    """
    from grasplook.vision.models import load_state

    doc = _load(path)
    state = doc.get("model_state", doc.get("model"))
    if state is None:
        raise WeightsError(f"{path}: neither model_state nor model in it")
    try:
        load_state(model, state, allow_new_mask_level=True)
    except RuntimeError as exc:
        raise WeightsError(f"{path}: does not fit this model ({str(exc).splitlines()[0]})") from None
