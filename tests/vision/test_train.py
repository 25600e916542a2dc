"""Training: a tiny run lowers the loss, checkpoints resume exactly, export round-trips."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from vision_cli import run_cli

from grasplook.vision.models import build_model
from grasplook.vision.training import engine
from grasplook.vision.training.dataset import DatasetParams, annotation_file, generate
from grasplook.vision.training.presets import PRESETS, apply_overrides

torch.set_num_threads(1)

PARAMS = DatasetParams(images=8, seed=5, width=128, height=96, cutouts_per_class=2,
                       backgrounds=2, sprite_height_px=96)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("train_ds")
    generate(out, PARAMS, workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def dataset(data_dir):
    return engine.CocoInstances(annotation_file(data_dir, "train"), data_dir)


def _model(cfg):
    torch.manual_seed(cfg.seed)
    return build_model(cfg.arch, 9, **cfg.model_kwargs())


def test_dataset_targets(dataset):
    img, t = dataset[0]
    assert img.shape == (3, 96, 128) and img.dtype == torch.float32 and 0 <= img.min() and img.max() <= 1
    n = len(t["labels"])
    assert t["boxes"].shape == (n, 4) and t["masks"].shape == (n, 96, 128) and t["masks"].dtype == torch.uint8
    assert (t["labels"] >= 1).all() and (t["labels"] <= 8).all()
    assert (t["boxes"][:, 2] > t["boxes"][:, 0]).all()


def test_batch_indices_cover_each_epoch_once():
    idx = [i for it in range(5) for i in engine.batch_indices(it, 2, 10, seed=3)]
    assert sorted(idx) == list(range(10))
    assert engine.batch_indices(7, 4, 10, 3) == engine.batch_indices(7, 4, 10, 3)


def test_tiny_training_lowers_the_loss(dataset, tmp_path):
    cfg = apply_overrides(PRESETS["tiny"], {"iterations": 24, "lr": 0.02, "warmup_iters": 2, "lr_steps": (),
                                            "checkpoint_every": 100, "log_every": 4})
    result = engine.train(_model(cfg), dataset, cfg, tmp_path, progress=False)
    losses = result["losses"]
    assert len(losses) == 24 and all(np.isfinite(losses))
    assert np.mean(losses[-6:]) < 0.8 * np.mean(losses[:6])
    assert (tmp_path / engine.LOG).read_text().count("\n") == 6


def test_checkpoint_resumes_exactly(dataset, tmp_path):
    cfg = dataclasses.replace(PRESETS["tiny"], iterations=6, checkpoint_every=3)
    full = engine.train(_model(cfg), dataset, cfg, tmp_path / "a", progress=False)

    first = engine.train(_model(cfg), dataset, cfg, tmp_path / "b", stop_at=3, progress=False)
    assert first["iteration"] == 3 and first["stopped"] == "stop_at"
    ckpt = engine.load_checkpoint(tmp_path / "b" / engine.CHECKPOINT)
    assert ckpt["iteration"] == 3 and ckpt["config"]["preset"] == "tiny"
    assert {"model", "optimizer", "scheduler", "iteration", "config"} <= set(ckpt)
    fresh = build_model(cfg.arch, 9, **cfg.model_kwargs())  # different init: must not matter
    second = engine.train(fresh, dataset, cfg, tmp_path / "b", resume=ckpt, progress=False)
    assert first["losses"] + second["losses"] == full["losses"]
    a = engine.load_checkpoint(tmp_path / "a" / engine.CHECKPOINT)["model"]
    b = engine.load_checkpoint(tmp_path / "b" / engine.CHECKPOINT)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_cli_train_export_and_inference_weights(data_dir, tmp_path):
    run = tmp_path / "run"
    assert run_cli(["train", "--data", str(data_dir), "--out", str(run), "--preset", "tiny", "--quiet",
                 "--iterations", "2"]) == 0
    for name in ("checkpoint.pt", "log.jsonl", "config.json", "loss.png", "model.pt"):
        assert (run / name).is_file(), name
    w = tmp_path / "w.pt"
    assert run_cli(["export", "--checkpoint", str(run / "checkpoint.pt"), "--out", str(w)]) == 0
    doc = torch.load(str(w), weights_only=True)
    assert doc["format"] == "grasplook-maskrcnn-1" and doc["arch"] == "mobilenet_v3_fpn"
    assert doc["class_names"][0] == "cell_scraper" and doc["num_classes"] == 9
    assert doc["min_size"] == 64 and doc["score_threshold"] == 0.5 and doc["dtype"] == "float16"
    assert doc["mask_threshold"] == 0.5
    from grasplook.vision.weights import load_inference_model

    model, meta = load_inference_model(w, box_score_thresh=0.0)
    assert "model_state" not in meta
    with torch.inference_mode():
        out = model([torch.rand(3, 96, 128)])[0]
    assert set(out) == {"boxes", "labels", "scores", "masks"}
    assert out["masks"].shape[1:] == (1, 96, 128)
    ev = tmp_path / "ev"
    assert run_cli(["evaluate", "--data", str(data_dir), "--weights", str(w), "--out", str(ev), "--quiet"]) == 0
    for name in ("table.md", "table.csv", "metrics.json", "comparison.md"):
        assert (ev / name).is_file(), name
    # a training checkpoint is accepted too
    assert run_cli(["evaluate", "--data", str(data_dir), "--weights", str(run / "checkpoint.pt"),
                 "--max-images", "1", "--quiet"]) == 0
    # the stored mask threshold is the one evaluate uses; a sweep scores others from the same pass
    w4 = tmp_path / "w4.pt"
    assert run_cli(["export", "--checkpoint", str(run / "checkpoint.pt"), "--out", str(w4),
                 "--mask-threshold", "0.4"]) == 0
    assert torch.load(str(w4), weights_only=True)["mask_threshold"] == 0.4
    assert run_cli(["evaluate", "--data", str(data_dir), "--weights", str(w4), "--out", str(ev), "--quiet",
                 "--max-images", "2", "--mask-sweep", "0.3,0.6"]) == 0
    metrics = json.loads((ev / "metrics.json").read_text())
    assert metrics["mask_threshold"] == 0.4 and list(metrics["mask_threshold_sweep"]) == ["0.3", "0.6"]
    assert "Mask AP at other mask thresholds" in (ev / "table.md").read_text()


def test_cli_train_usage_errors(data_dir, tmp_path):
    from grasplook.errors import UsageError

    with pytest.raises(UsageError, match="--preset"):
        run_cli(["train", "--data", str(data_dir), "--out", str(tmp_path), "--preset", "huge"])
    with pytest.raises(UsageError, match="unknown training option"):
        run_cli(["train", "--data", str(data_dir), "--out", str(tmp_path), "--set", "wings=2"])
    with pytest.raises(UsageError, match="--data"):
        run_cli(["train", "--data", str(tmp_path / "nope"), "--out", str(tmp_path), "--preset", "tiny"])
    for flag, value in (("--mask-threshold", "1.0"), ("--mask-sweep", "0.4,0"), ("--mask-sweep", "0.4,x")):
        with pytest.raises(UsageError, match=flag):
            run_cli(["evaluate", "--data", str(data_dir), "--weights", str(tmp_path / "none.pt"), flag, value])
    with pytest.raises(UsageError, match="strictly between 0 and 1"):
        run_cli(["export", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path / "w.pt"),
              "--mask-threshold", "0"])
    if not torch.cuda.is_available():  # `make model-gpu` on a machine without CUDA: a clear error
        with pytest.raises(UsageError, match="no CUDA device"):
            run_cli(["train", "--data", str(data_dir), "--out", str(tmp_path / "gpu"), "--preset", "tiny",
                  "--device", "cuda"])


@pytest.mark.parametrize("arch", ["resnet50_fpn", "resnet101_fpn"])
def test_resnet_builders_offline(arch):
    m = build_model(arch, 9, min_size=64, max_size=64)
    assert m.roi_heads.box_predictor.cls_score.out_features == 9
    assert m.roi_heads.mask_predictor.mask_fcn_logits.out_channels == 9
    assert any(isinstance(x, torch.nn.BatchNorm2d) for x in m.backbone.body.modules())


def test_full_recipe_resumes_exactly_with_bfloat16_autocast(dataset, tmp_path):
    """Augmentation, scale jitter, cosine decay and the mixed-precision path (bfloat16 on CPU)."""
    cfg = apply_overrides(PRESETS["tiny"], {
        "iterations": 4, "checkpoint_every": 2, "lr_schedule": "cosine", "vflip_prob": 0.5,
        "colour_jitter": 0.3, "blur_prob": 0.5, "train_min_sizes": "56,64,72", "amp_dtype": "bfloat16"})
    assert engine.amp_settings(cfg, "cpu") == (True, torch.bfloat16, False)
    full = engine.train(_model(cfg), dataset, cfg, tmp_path / "a", progress=False)
    assert all(np.isfinite(full["losses"]))
    first = engine.train(_model(cfg), dataset, cfg, tmp_path / "b", stop_at=2, progress=False)
    ckpt = engine.load_checkpoint(tmp_path / "b" / engine.CHECKPOINT)
    model = _model(cfg)
    second = engine.train(model, dataset, cfg, tmp_path / "b", resume=ckpt, progress=False)
    assert first["losses"] + second["losses"] == full["losses"]
    assert model.transform.min_size == (cfg.min_size,)  # the test size is back after training


def test_the_held_out_curve_logs_keeps_the_best_and_does_not_change_the_training(dataset, data_dir, tmp_path):
    from grasplook.vision.training.curve import BEST, CURVE, HeldOutCurve, read_curve
    from grasplook.vision.weights import read_weights

    cfg = dataclasses.replace(PRESETS["tiny"], iterations=6, checkpoint_every=100,
                              train_min_sizes=(56, 72))   # scale jitter: the evaluation must not see it
    plain = engine.train(_model(cfg), dataset, cfg, tmp_path / "plain", progress=False)
    seen = []

    class Spy(HeldOutCurve):
        def __call__(self, model, iteration, checkpoint_path):
            seen.append((iteration, model.training, model.transform.min_size))
            return super().__call__(model, iteration, checkpoint_path)

    run = tmp_path / "curve"
    spy = Spy(dataset, run, max_images=3)
    spy.best_mask_ap50 = -1.0                         # the first evaluation is the best so far
    curved = engine.train(_model(cfg), dataset, cfg, run, progress=False, evaluator=spy, eval_every=4)
    assert curved["losses"] == plain["losses"]
    assert seen == [(4, False, (64,)), (6, False, (64,))]
    recs = read_curve(run / CURVE)
    assert [r["iteration"] for r in recs] == [4, 6] and recs == curved["curve"]
    assert all(r["images"] == 3 and set(r["per_class_mask_AP50"]) == set(dataset.class_names) for r in recs)
    assert recs[0]["best"]
    best_iteration = max((r for r in recs if r["best"]), key=lambda r: r["iteration"])["iteration"]
    assert read_weights(run / BEST)["trained"]["iterations"] == best_iteration
    again = HeldOutCurve(dataset, run, max_images=3)  # a resumed run knows the best so far
    assert again.best_mask_ap50 == max(r["mask_AP50"] for r in recs if r["best"])


def test_cli_train_with_a_held_out_set(data_dir, tmp_path):
    from grasplook.errors import UsageError

    run = tmp_path / "run"
    assert run_cli(["train", "--data", str(data_dir), "--out", str(run), "--preset", "tiny", "--quiet",
                 "--iterations", "2", "--eval-data", str(data_dir), "--eval-every", "1", "--eval-images", "2"]) == 0
    assert (run / "curve.jsonl").read_text().count("\n") == 2 and (run / "curve.png").is_file()
    with pytest.raises(UsageError, match="--eval-every"):
        run_cli(["train", "--data", str(data_dir), "--out", str(run), "--preset", "tiny", "--eval-data", str(data_dir),
              "--eval-every", "0"])
    with pytest.raises(UsageError, match="--eval-data"):
        run_cli(["train", "--data", str(data_dir), "--out", str(run), "--preset", "tiny", "--eval-data",
              str(tmp_path / "nope")])
