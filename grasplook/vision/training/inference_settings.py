"""Test-time settings of a trained detector, checked as the CLI takes them.

``--set KEY=VALUE`` of ``evaluate`` and ``export``: what the network keeps at inference (the RPN's
proposals, detections per image, ...), not its weights, so they can be tried on a held-out set
(``evaluate --set``) and stored in a weights file (``export --set``) without training again.
Anything else (anchors, input size, heads) needs training and is refused here. The checks of
the mask threshold (``--mask-threshold``, ``--mask-sweep``) live here too.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from grasplook.errors import UsageError


def _number(text: str, kind: type) -> Any:
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"expected {'a whole number' if kind is int else 'a number'}, got {text!r}") from None


def _count(text: str) -> int:
    value = _number(text, int)
    if value < 1:
        raise ValueError(f"expected a whole number >= 1, got {value}")
    return value


def _score(text: str) -> float:
    value = _number(text, float)
    if not 0.0 <= value < 1.0:
        raise ValueError(f"expected a score in 0..1 (1 excluded), got {value:g}")
    return value


def _iou(text: str) -> float:
    value = _number(text, float)
    if not 0.0 < value <= 1.0:
        raise ValueError(f"expected an IoU in 0..1 (0 excluded), got {value:g}")
    return value


# MaskRCNN keyword -> parser; the RPN's counts are per feature level before NMS, in all after it.
INFERENCE_SETTINGS: dict[str, Callable[[str], Any]] = {
    "rpn_pre_nms_top_n_test": _count,
    "rpn_post_nms_top_n_test": _count,
    "box_detections_per_img": _count,
    "box_score_thresh": _score,
    "box_nms_thresh": _iou,
}


def parse_inference_settings(items: Iterable[str] | None, flag: str = "--set") -> dict[str, Any]:
    """``["rpn_post_nms_top_n_test=300", ...]`` -> {keyword: value}; a UsageError naming the item
    for a malformed pair, a key that is not a test-time setting, or a value out of range."""
    from grasplook.vision.training.presets import parse_assignments

    settings: dict[str, Any] = {}
    for key, text in parse_assignments(items, flag).items():
        if not key or not text:
            raise UsageError(f"{flag}: expected KEY=VALUE, got {key + '=' + text!r}")
        parse = INFERENCE_SETTINGS.get(key)
        if parse is None:
            raise UsageError(f"{flag}: {key!r} is not a test-time setting; expected one of "
                             f"{', '.join(INFERENCE_SETTINGS)} (anything else needs `grasplook train --set`)")
        try:
            settings[key] = parse(text)
        except ValueError as exc:
            raise UsageError(f"{flag} {key}: {exc}") from None
    return settings


def parse_mask_thresholds(text: str, flag: str) -> tuple[float, ...]:
    """Comma-separated mask thresholds, e.g. ``0.4,0.5`` -> (0.4, 0.5); each strictly between
    0 and 1 (a UsageError naming *flag* otherwise)."""
    try:
        values = tuple(float(t) for t in text.replace(" ", "").split(",") if t)
    except ValueError:
        raise UsageError(f"{flag}: expected numbers separated by commas, got {text!r}") from None
    return tuple(check_mask_threshold(v, flag) for v in values)


def check_mask_threshold(value: float, flag: str) -> float:
    """*value* if it is a probability strictly between 0 and 1 (a UsageError naming *flag* otherwise)."""
    if not 0.0 < value < 1.0:
        raise UsageError(f"{flag}: a mask threshold is a probability strictly between 0 and 1, got {value:g}")
    return float(value)
