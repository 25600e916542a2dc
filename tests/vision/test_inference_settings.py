"""Test-time settings: `evaluate --set` and `export --set` change what the detector keeps, not its weights."""

import pytest

torch = pytest.importorskip("torch")

from grasplook.errors import UsageError  # noqa: E402
from grasplook.vision.classes import CLASS_NAMES  # noqa: E402
from grasplook.vision.training.inference_settings import parse_inference_settings  # noqa: E402
from tests.vision_cli import run_cli  # noqa: E402


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from grasplook.vision.models import build_model
    from grasplook.vision.training.presets import get_preset

    torch.manual_seed(0)
    cfg = get_preset("tiny")
    model = build_model(cfg.arch, len(CLASS_NAMES) + 1, **cfg.model_kwargs())
    path = tmp_path_factory.mktemp("ckpt") / "checkpoint.pt"
    torch.save({"model": model.state_dict(), "config": cfg.to_dict(), "class_names": list(CLASS_NAMES),
                "iteration": 0}, path)
    return path


def kept(model) -> tuple[int, int, int]:
    """(RPN proposals a level before NMS, after NMS, detections per image) of a model in eval mode."""
    return model.rpn.pre_nms_top_n(), model.rpn.post_nms_top_n(), model.roi_heads.detections_per_img


def test_parsed_to_their_types():
    assert parse_inference_settings(["rpn_post_nms_top_n_test=300", " box_score_thresh = 0.2 "]) == {
        "rpn_post_nms_top_n_test": 300, "box_score_thresh": 0.2}
    assert parse_inference_settings(None) == {}


@pytest.mark.parametrize("item, words", [
    ("min_size=300", ["'min_size' is not a test-time setting", "grasplook train --set"]),
    ("rpn_post_nms_top_n_test", ["expected KEY=VALUE"]),
    ("rpn_post_nms_top_n_test=", ["expected KEY=VALUE"]),
    ("rpn_post_nms_top_n_test=0", ["rpn_post_nms_top_n_test", ">= 1, got 0"]),
    ("rpn_post_nms_top_n_test=3.5", ["a whole number, got '3.5'"]),
    ("box_score_thresh=1", ["box_score_thresh", "0..1"]),
    ("box_nms_thresh=0", ["box_nms_thresh", "0 excluded"]),
])
def test_bad_settings_are_refused_by_name(item, words):
    with pytest.raises(UsageError) as err:
        parse_inference_settings([item])
    for w in words:
        assert w in str(err.value)


def test_export_stores_them_and_the_runtime_builds_with_them(checkpoint, tmp_path):
    from grasplook.vision.weights import load_inference_model, read_weights

    plain, tuned = tmp_path / "plain.pt", tmp_path / "tuned.pt"
    assert run_cli(["export", "--checkpoint", str(checkpoint), "--out", str(plain)]) == 0
    assert run_cli(["export", "--checkpoint", str(checkpoint), "--out", str(tuned),
                    "--set", "rpn_pre_nms_top_n_test=70", "--set", "rpn_post_nms_top_n_test=40",
                    "--set", "box_detections_per_img=7"]) == 0
    assert kept(load_inference_model(plain)[0]) == (50, 20, 30)  # the tiny preset's
    assert kept(load_inference_model(tuned)[0]) == (70, 40, 7)
    doc, before = read_weights(tuned), read_weights(plain)
    assert doc["trained"]["config"]["rpn_post_nms_top_n_test"] == 20  # what it was trained with, kept
    for name, tensor in before["model_state"].items():
        assert torch.equal(tensor, doc["model_state"][name]), name


def test_export_refuses_a_training_setting_and_writes_nothing(checkpoint, tmp_path):
    out = tmp_path / "model.pt"
    with pytest.raises(UsageError, match="'anchor_sizes' is not a test-time setting"):
        run_cli(["export", "--checkpoint", str(checkpoint), "--out", str(out), "--set", "anchor_sizes=8,16"])
    assert not out.exists()


def test_evaluate_builds_either_file_with_them(checkpoint, tmp_path):
    from grasplook.vision.training.evaluate import load_any_model
    from grasplook.vision.weights import export_checkpoint

    weights = tmp_path / "model.pt"
    export_checkpoint(checkpoint, weights)
    for path in (checkpoint, weights):
        assert kept(load_any_model(path)[0]) == (50, 20, 30)
        model, _ = load_any_model(path, rpn_post_nms_top_n_test=33, box_detections_per_img=5)
        assert kept(model) == (50, 33, 5)
