"""`grasplook dataset scene`: mock-camera frames of the lab scene as a COCO training set."""

import json

import numpy as np
import pytest
from vision_cli import run_cli

from grasplook.errors import UsageError
from grasplook.mocks.camera.dataset import SceneFrameParams
from grasplook.vision.classes import CLASS_NAMES
from grasplook.vision.errors import DatasetError
from grasplook.vision.training.dataset import annotation_file, generate

PARAMS = SceneFrameParams(images=6, seed=3, width=212, height=120, frames_per_scene=2)


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("scene_ds")
    generate(out, PARAMS, workers=1, progress=False)
    return out


def test_frames_are_coco_instances_of_what_the_camera_drew(scene_dir):
    from pycocotools.coco import COCO

    coco = COCO(str(annotation_file(scene_dir, "train")))
    assert [c["name"] for c in coco.loadCats(coco.getCatIds())] == list(CLASS_NAMES)
    assert len(coco.getImgIds()) == 6
    seen = set()
    for image_id in coco.getImgIds():
        info = coco.loadImgs(image_id)[0]
        assert (info["width"], info["height"]) == (212, 120)
        anns = coco.loadAnns(coco.getAnnIds(imgIds=image_id))
        assert anns, f"frame {info['file_name']} has no instance"
        # the same frame rendered again: its ground truth is what the file says
        _, instances = PARAMS.render(image_id - 1, None)
        assert [CLASS_NAMES[a["category_id"] - 1] for a in anns] == [c for c, _ in instances]
        for a, (_, mask) in zip(anns, instances):
            assert np.array_equal(coco.annToMask(a), mask)
            ys, xs = np.nonzero(mask)
            assert a["bbox"] == [float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1),
                                 float(ys.max() - ys.min() + 1)]
            seen.add(a["category_id"])
    assert len(seen) >= 6, "the views should show most of the eight classes"


def test_scenes_are_new_layouts_never_the_demo_or_benchmark_seeds():
    seeds = {PARAMS.scene_seed(i) for i in range(PARAMS.images)}
    assert len(seeds) == 3 and not seeds & {0, 1, 2, 3}
    a0, _ = PARAMS.render(0, None)
    a1, _ = PARAMS.render(1, None)
    a2, _ = PARAMS.render(2, None)
    assert not np.array_equal(a0, a1), "two frames of one scene come from different camera poses"
    assert not np.array_equal(a1, a2)


def test_workers_and_resume_do_not_change_the_frames(scene_dir, tmp_path):
    generate(tmp_path, PARAMS, workers=2, progress=False)
    for i in range(PARAMS.images):
        name = f"parts/{i:06d}.json"
        assert json.loads((tmp_path / name).read_text()) == json.loads((scene_dir / name).read_text())
    # an interrupted run that left only frame 3 (the second of its scene) to do
    (tmp_path / "parts" / "000003.json").unlink()
    (tmp_path / "train" / "000003.jpg").unlink()
    assert generate(tmp_path, PARAMS, workers=1, progress=False)["generated"] == 1
    assert (tmp_path / "train" / "000003.jpg").read_bytes() == (scene_dir / "train" / "000003.jpg").read_bytes()


def test_cli_scene_then_train_on_composites_and_frames(scene_dir, tmp_path):
    from grasplook.vision.training.dataset import DatasetParams

    comp = tmp_path / "comp"
    generate(comp, DatasetParams(images=4, seed=5, width=128, height=96, train_fraction=1.0, cutouts_per_class=2,
                                 backgrounds=2, sprite_height_px=96), progress=False)
    run = tmp_path / "run"
    assert run_cli(["train", "--data", str(comp), "--data", str(scene_dir), "--out", str(run), "--preset", "tiny",
                 "--quiet", "--iterations", "2"]) == 0
    from grasplook.vision.training.engine import load_checkpoint

    ckpt = load_checkpoint(run / "checkpoint.pt")
    assert ckpt["train_images"] == 4 + 6 and ckpt["dataset"] == f"{comp} + {scene_dir}"


def test_cli_scene_rejects_bad_values_and_a_changed_dataset(tmp_path, capsys):
    with pytest.raises(UsageError, match="--frames-per-scene"):
        run_cli(["dataset", "scene", "--out", str(tmp_path / "a"), "--frames-per-scene", "0"])
    with pytest.raises(UsageError, match="--size"):
        run_cli(["dataset", "scene", "--out", str(tmp_path / "a"), "--size", "big"])
    assert run_cli(["dataset", "scene", "--out", str(tmp_path / "b"), "--images", "2", "--size", "106x60",
                 "--quiet"]) == 0
    assert "2 train + 0 test images" in capsys.readouterr().out
    with pytest.raises(DatasetError, match="different parameters"):
        run_cli(["dataset", "scene", "--out", str(tmp_path / "b"), "--images", "2", "--size", "106x60",
              "--seed", "4", "--quiet"])
