"""The synthetic dataset generator: occlusion, annotation validity, determinism, resume."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from vision_cli import run_cli

from grasplook.vision.classes import CLASS_NAMES
from grasplook.vision.training.coco import decode, encode_instance
from grasplook.vision.training.dataset import DatasetParams, build_bank, generate, render_image

PARAMS = DatasetParams(images=8, seed=11, width=160, height=120, cutouts_per_class=2,
                       backgrounds=2, sprite_height_px=96)


@pytest.fixture(scope="module")
def bank():
    return build_bank(PARAMS)


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    generate(out, PARAMS, workers=1, progress=False)
    return out


def _tree_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_masks_are_disjoint_after_subtraction(bank):
    cutouts, bgs = bank
    for i in range(PARAMS.images):
        img, instances = render_image(i, PARAMS, cutouts, bgs)
        assert img.shape == (120, 160, 3) and img.dtype == np.uint8
        assert 1 <= len(instances) <= len(CLASS_NAMES)
        names = [n for n, _ in instances]
        assert len(set(names)) == len(names)  # one instance per class at most
        cover = np.zeros((120, 160), int)
        for _, m in instances:
            assert m.dtype == bool and m.sum() >= 40
            cover += m
        assert cover.max() <= 1


def test_every_polygon_valid_and_area_is_decoded_pixel_count(dataset_dir):
    n_poly = 0
    for split in ("train", "test"):
        doc = json.loads((dataset_dir / "annotations" / f"instances_{split}.json").read_text())
        sizes = {im["id"]: (im["height"], im["width"]) for im in doc["images"]}
        for a in doc["annotations"]:
            h, w = sizes[a["image_id"]]
            seg = a["segmentation"]
            if isinstance(seg, list):
                n_poly += 1
                assert seg, "empty polygon list"
                for poly in seg:
                    assert len(poly) >= 6 and len(poly) % 2 == 0
                    pts = np.asarray(poly).reshape(-1, 2)
                    assert np.all(pts >= -0.01) and np.all(pts[:, 0] <= w + 0.01) and np.all(pts[:, 1] <= h + 0.01)
            else:
                assert isinstance(seg["counts"], str) and seg["size"] == [h, w]
            m = decode(seg, h, w)
            assert a["area"] == int(m.sum()) > 0
            ys, xs = np.nonzero(m)
            assert a["bbox"] == [xs.min(), ys.min(), xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min()]
            assert a["iscrowd"] == 0
    assert n_poly > 0


def test_loads_in_pycocotools_with_the_split(dataset_dir):
    from pycocotools.coco import COCO

    train = COCO(str(dataset_dir / "annotations" / "instances_train.json"))
    test = COCO(str(dataset_dir / "annotations" / "instances_test.json"))
    assert len(train.getImgIds()) == 6 and len(test.getImgIds()) == 2  # the paper's 3:1
    assert [c["name"] for c in train.loadCats(train.getCatIds())] == list(CLASS_NAMES)
    assert not set(train.getImgIds()) & set(test.getImgIds())
    for a in train.loadAnns(train.getAnnIds()):
        assert train.annToMask(a).sum() == a["area"]
    for im in train.loadImgs(train.getImgIds()):
        assert (dataset_dir / im["file_name"]).is_file()


def test_mask_polygon_mask_iou_on_the_generated_set(bank):
    cutouts, bgs = bank
    ious = []
    for i in range(PARAMS.images):
        _, instances = render_image(i, PARAMS, cutouts, bgs)
        for _, m in instances:
            seg, area, _ = encode_instance(m)
            d = decode(seg, *m.shape).astype(bool)
            ious.append(np.logical_and(d, m).sum() / np.logical_or(d, m).sum())
    assert min(ious) >= 0.98


def test_same_seed_same_output_any_worker_count(dataset_dir, tmp_path):
    generate(tmp_path / "b", PARAMS, workers=2, progress=False)
    assert _tree_digest(dataset_dir) == _tree_digest(tmp_path / "b")
    other = DatasetParams(**{**PARAMS.__dict__, "seed": 12})
    generate(tmp_path / "c", other, workers=1, progress=False)
    a = (dataset_dir / "train" / "000000.jpg").read_bytes()
    assert a != (tmp_path / "c" / "train" / "000000.jpg").read_bytes()


def test_resume_finishes_an_interrupted_run_identically(dataset_dir, tmp_path):
    out = tmp_path / "r"
    generate(out, PARAMS, workers=1, progress=False)
    for i in (2, 7):  # as if killed before these were written
        os.remove(out / "parts" / f"{i:06d}.json")
    (out / "annotations" / "instances_train.json").unlink()
    counts = generate(out, PARAMS, workers=1, progress=False)
    assert counts["generated"] == 2
    assert _tree_digest(out) == _tree_digest(dataset_dir)


def test_refuses_to_mix_parameters(dataset_dir):
    from grasplook.vision.errors import DatasetError

    with pytest.raises(DatasetError, match="different parameters"):
        generate(dataset_dir, DatasetParams(**{**PARAMS.__dict__, "seed": 99}), progress=False)


def test_cli_generate_and_usage_errors(tmp_path, capsys):
    from grasplook.errors import UsageError

    assert run_cli(["dataset", "generate", "--out", str(tmp_path / "d"), "--images", "4", "--size", "96x64",
                 "--cutouts-per-class", "1", "--quiet"]) == 0
    assert "3 train + 1 test images" in capsys.readouterr().out
    with pytest.raises(UsageError, match="--images"):
        run_cli(["dataset", "generate", "--out", str(tmp_path), "--images", "0"])
    with pytest.raises(UsageError, match="--size"):
        run_cli(["dataset", "generate", "--out", str(tmp_path), "--size", "big"])
    with pytest.raises(UsageError, match="--cutouts"):
        run_cli(["dataset", "generate", "--out", str(tmp_path), "--cutouts", str(tmp_path / "none")])


def test_user_cutouts_folder(tmp_path):
    import cv2

    from grasplook.vision.training.sprites import render_cutout

    rng = np.random.default_rng(0)
    for name in CLASS_NAMES:
        (tmp_path / "cut" / name).mkdir(parents=True)
        im = render_cutout(name, rng, 64)
        cv2.imwrite(str(tmp_path / "cut" / name / "a.png"), cv2.cvtColor(im, cv2.COLOR_RGBA2BGRA))
    params = DatasetParams(images=2, seed=1, width=96, height=64, cutouts_dir=str(tmp_path / "cut"))
    counts = generate(tmp_path / "out", params, progress=False)
    assert counts == {"train": 2, "test": 0, "generated": 2}


def test_cli_module_imports_no_heavy_packages():
    import subprocess
    import sys

    code = ("import argparse, sys; from grasplook.vision.training.cli import add_commands; "
            "add_commands(argparse.ArgumentParser().add_subparsers()); "
            "print(sorted(m for m in ('torch', 'cv2', 'numpy', 'pycocotools') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.timeout(180)
def test_parallel_generation_at_full_size_finishes(tmp_path):
    """At the default sizes, building the cut-out bank runs OpenCV's thread pool in the parent;
    workers forked after it waited forever on that pool's lock (a 3500-image run made no image
    in minutes). Spawned workers do not inherit it."""
    out = tmp_path / "full"
    try:
        run = subprocess.run([sys.executable, "-m", "grasplook", "dataset", "generate", "--out", str(out),
                              "--images", "4", "--seed", "3", "--workers", "2", "--quiet"],
                             capture_output=True, text=True, timeout=150)
    except subprocess.TimeoutExpired:
        made = len(list((out / "parts").glob("*.json")))
        raise AssertionError(f"two workers made {made} of 4 images in 150 s") from None
    assert run.returncode == 0, run.stderr
    assert len(list((out / "parts").glob("*.json"))) == 4
