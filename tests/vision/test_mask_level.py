"""The stride-4 mask level (models.MaskLevelFPN, ``mask_fine_level``)."""

import dataclasses

import pytest
import torch
from vision_cli import run_cli

from grasplook.vision.models import MASK_LEVEL, MaskLevelFPN, build_model, load_state
from grasplook.vision.training.presets import PRESETS

torch.set_num_threads(1)

TINY = PRESETS["tiny"]
FINE = dataclasses.replace(TINY, mask_fine_level=True)


def _pair():
    """A tiny model without the level and one with it that loaded the first's state."""
    torch.manual_seed(0)
    base = build_model(TINY.arch, 9, **TINY.model_kwargs()).eval()
    fine = build_model(FINE.arch, 9, **FINE.model_kwargs())
    load_state(fine, base.state_dict(), allow_new_mask_level=True)
    return base, fine.eval()


def test_the_level_is_stride_4_and_starts_as_p3_upsampled():
    base, fine = _pair()
    assert isinstance(fine.backbone, MaskLevelFPN) and not isinstance(base.backbone, MaskLevelFPN)
    x = torch.rand(1, 3, 64, 96)
    with torch.no_grad():
        feats = fine.backbone(x)
        plain = base.backbone(x)
    assert tuple(feats[MASK_LEVEL].shape[-2:]) == (16, 24)  # 64x96 / 4
    assert tuple(feats["0"].shape[-2:]) == (8, 12)          # P3, stride 8
    for k in plain:  # the box levels are the plain FPN's, unchanged
        assert torch.equal(feats[k], plain[k])
    up = torch.nn.functional.interpolate(plain["0"], size=(16, 24), mode="bilinear", align_corners=False)
    assert torch.allclose(feats[MASK_LEVEL], up, atol=1e-5)


def test_only_the_mask_head_reads_the_level():
    base, fine = _pair()
    torch.manual_seed(1)
    img = torch.rand(3, 64, 96)
    with torch.no_grad():
        # make the level differ from P3 upsampled: boxes must not change, masks must
        fine.backbone.mask_lateral.weight.normal_(0, 0.5)
        a = base([img])[0]
        b = fine([img])[0]
    assert len(a["boxes"]) > 0
    assert torch.equal(a["boxes"], b["boxes"]) and torch.equal(a["labels"], b["labels"])
    assert not torch.allclose(a["masks"], b["masks"])
    assert fine.roi_heads.mask_roi_pool.featmap_names == [MASK_LEVEL]
    assert MASK_LEVEL not in fine.roi_heads.box_roi_pool.featmap_names


def test_a_training_step_reaches_the_level():
    _, fine = _pair()
    fine.train()
    img = torch.rand(3, 64, 96)
    masks = torch.zeros(1, 64, 96, dtype=torch.uint8)
    masks[0, 20:44, 30:34] = 1  # a thin stick
    target = {"boxes": torch.tensor([[30.0, 20.0, 34.0, 44.0]]), "labels": torch.tensor([8]), "masks": masks}
    losses = fine([img], [target])
    assert all(torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()
    assert fine.backbone.mask_lateral.weight.grad is not None
    assert fine.backbone.mask_lateral.weight.grad.abs().sum() > 0


def test_loading_rules():
    base, fine = _pair()
    with pytest.raises(RuntimeError, match="mask_lateral"):  # strict unless asked
        load_state(build_model(FINE.arch, 9, **FINE.model_kwargs()), base.state_dict())
    with pytest.raises(RuntimeError, match="Unexpected"):  # a fine state does not fit a plain model
        load_state(build_model(TINY.arch, 9, **TINY.model_kwargs()), fine.state_dict(), allow_new_mask_level=True)
    partial = {k: v for k, v in fine.state_dict().items() if not k.startswith("backbone.mask_smooth")}
    with pytest.raises(RuntimeError, match="mask_smooth"):  # half a level is a broken file, not a new level
        load_state(build_model(FINE.arch, 9, **FINE.model_kwargs()), partial, allow_new_mask_level=True)


def test_the_resnet_fpns_refuse_it():
    with pytest.raises(ValueError, match="stride-4 level already"):
        build_model("resnet50_fpn", 9, mask_fine_level=True, min_size=64, max_size=64)


def test_train_from_a_plain_model_export_and_load(tmp_path):
    from grasplook.vision.training.dataset import DatasetParams, generate
    from grasplook.vision.weights import load_inference_model

    data = tmp_path / "ds"
    generate(data, DatasetParams(images=4, seed=6, width=128, height=96, cutouts_per_class=1,
                                 backgrounds=1, sprite_height_px=96), workers=1, progress=False)

    common = ["train", "--data", str(data), "--preset", "tiny", "--quiet", "--iterations", "2"]
    assert run_cli([*common, "--out", str(tmp_path / "plain")]) == 0
    plain_ckpt = tmp_path / "plain" / "checkpoint.pt"
    assert run_cli(["export", "--checkpoint", str(plain_ckpt), "--out", str(tmp_path / "p.pt")]) == 0
    assert run_cli([*common, "--out", str(tmp_path / "fine"), "--set", "mask_fine_level=true",
                    "--init-weights", str(tmp_path / "p.pt")]) == 0
    fine_ckpt = tmp_path / "fine" / "checkpoint.pt"
    assert run_cli(["export", "--checkpoint", str(fine_ckpt), "--out", str(tmp_path / "f.pt")]) == 0
    model, meta = load_inference_model(tmp_path / "f.pt", box_score_thresh=0.0)
    assert meta["model_kwargs"]["mask_fine_level"] is True and isinstance(model.backbone, MaskLevelFPN)
    with torch.inference_mode():
        out = model([torch.rand(3, 96, 128)])[0]
    assert out["masks"].shape[1:] == (1, 96, 128)
    # the plain file still loads as it was written (older files have no mask_fine_level at all)
    plain, _ = load_inference_model(tmp_path / "p.pt")
    assert not isinstance(plain.backbone, MaskLevelFPN)
