"""Evaluation on hand-built predictions with known answers."""

import contextlib
import io
import json
import math

import numpy as np
import pytest

from grasplook.vision.classes import CLASS_NAMES
from grasplook.vision.training.coco import categories, encode_instance
from grasplook.vision.training.evaluate import (
    CocoEvaluator,
    comparison_markdown,
    table_rows,
    to_markdown,
    write_outputs,
)

H = W = 100
# image id -> [(category id, (y0, y1, x0, x1))]; all instances are medium-sized (32^2..96^2)
GT = {
    1: [(1, (10, 45, 10, 45)), (2, (50, 95, 50, 75)), (3, (5, 30, 55, 99))],
    2: [(1, (20, 65, 20, 50)), (4, (65, 95, 10, 60))],
}


def _mask(rect):
    y0, y1, x0, x1 = rect
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


@pytest.fixture()
def coco_gt():
    from pycocotools.coco import COCO

    images, anns = [], []
    for img_id, objs in GT.items():
        images.append({"id": img_id, "file_name": f"{img_id}.jpg", "width": W, "height": H})
        for cat, rect in objs:
            seg, area, bbox = encode_instance(_mask(rect))
            anns.append({"id": len(anns) + 1, "image_id": img_id, "category_id": cat, "segmentation": seg,
                         "area": area, "bbox": bbox, "iscrowd": 0})
    coco = COCO()
    coco.dataset = {"images": images, "annotations": anns, "categories": categories(CLASS_NAMES)}
    with contextlib.redirect_stdout(io.StringIO()):
        coco.createIndex()
    return coco


def _pred(dets):
    """[(label, rect, score)] -> the model's output dict."""
    boxes = [[r[2], r[0], r[3], r[1]] for _, r, _ in dets]
    return {"boxes": np.array(boxes, np.float32).reshape(-1, 4), "scores": np.array([s for *_, s in dets]),
            "labels": np.array([c for c, *_ in dets]),
            "masks": np.array([_mask(r) for _, r, _ in dets]).reshape(-1, H, W)}


def _run(coco_gt, preds):
    ev = CocoEvaluator(coco_gt, score_threshold=0.5)
    ev.update({i: _pred(d) for i, d in preds.items()})
    ev.accumulate()
    return ev.summarize()


def test_perfect_predictions(coco_gt):
    r = _run(coco_gt, {i: [(c, rect, 1.0) for c, rect in objs] for i, objs in GT.items()})
    for kind in ("segm", "bbox"):
        assert r["overall"][kind] == {"AP": 100.0, "AP50": 100.0, "AP75": 100.0, "APm": 100.0}
    assert (r["overall"]["TP"], r["overall"]["FP"], r["overall"]["FN"]) == (5, 0, 0)
    for name in CLASS_NAMES[:4]:
        assert r["per_class"][name]["segm"]["AP"] == 100.0
        assert r["per_class"][name]["FP"] == r["per_class"][name]["FN"] == 0
    assert math.isnan(r["per_class"]["swab"]["segm"]["AP"])  # no ground truth: not a number


def test_known_mix_of_misses_duplicates_and_low_iou(coco_gt):
    preds = {
        1: [(1, (10, 45, 10, 45), 0.9),    # TP
            (1, (10, 45, 10, 45), 0.8),    # duplicate of the same object: FP
            # class 2 (50..95, 50..75) missed entirely: FN
            (3, (5, 30, 80, 99), 0.9)],    # IoU ~0.43 with the class-3 object: FP, and it stays FN
        2: [(1, (20, 65, 20, 50), 0.3),    # right place, below the score threshold: the object is FN
            (4, (66, 95, 10, 60), 0.7),    # IoU 0.97: TP
            (5, (65, 95, 10, 60), 0.9)],   # wrong class on the class-4 object: FP for class 5
    }
    r = _run(coco_gt, preds)
    pc = r["per_class"]
    expect = {"cell_scraper": (1, 1, 1), "micro_tube": (0, 0, 1), "needle_holder": (0, 1, 1),
              "pasteur_pipette": (1, 0, 0), "pipettor": (0, 1, 0), "centrifuge_tube": (0, 0, 0)}
    for name, (tp, fp, fn) in expect.items():
        assert (pc[name]["TP"], pc[name]["FP"], pc[name]["FN"]) == (tp, fp, fn), name
    assert (r["overall"]["TP"], r["overall"]["FP"], r["overall"]["FN"]) == (2, 3, 3)
    assert r["overall"]["instances"] == 5
    assert pc["micro_tube"]["segm"]["AP"] == 0.0
    assert pc["pasteur_pipette"]["segm"]["AP50"] == 100.0
    # cell scraper, by score: TP (0.9), duplicate FP (0.8), TP (0.3) -> precision 1 up to
    # recall 0.5, then 2/3: 101-point AP50 = (51 * 1 + 50 * 2/3) / 101
    assert pc["cell_scraper"]["segm"]["AP50"] == pytest.approx(100 * (51 + 50 * 2 / 3) / 101, abs=0.01)


def test_no_detections_at_all(coco_gt):
    r = _run(coco_gt, {1: [], 2: []})
    assert r["overall"]["segm"]["AP"] == 0.0
    assert (r["overall"]["TP"], r["overall"]["FP"], r["overall"]["FN"]) == (0, 0, 5)


def test_tables_written(coco_gt, tmp_path):
    r = _run(coco_gt, {i: [(c, rect, 1.0) for c, rect in objs] for i, objs in GT.items()})
    rows = table_rows(r)
    assert rows[0][0] == "Cell scraper" and rows[-1][0] == "All classes" and len(rows) == 9
    md = to_markdown(r)
    assert "| Cell scraper | 100.0 | 100.0 | 100.0 | 100.0 | 2 | 0 | 0 |" in md
    assert "75.4" in comparison_markdown(r)  # the paper's cell-scraper AP alongside
    write_outputs(r, tmp_path)
    assert json.loads((tmp_path / "metrics.json").read_text())["overall"]["TP"] == 5
    csv_lines = (tmp_path / "table.csv").read_text().splitlines()
    assert csv_lines[0] == "class,AP,AP50,AP75,APm,TP,FP,FN,TP_cov,FP_cov,FN_cov" and len(csv_lines) == 10


def test_coverage_counts_follow_the_papers_definition(coco_gt):
    """TP/FP/FN by coverage (|det ∩ gt| >= 50 % of gt) beside the IoU >= 0.5 counts."""
    preds = {
        1: [(1, (0, 70, 0, 70), 0.9),     # covers all of the 35x35 class-1 object, IoU 0.25
            (1, (10, 45, 10, 45), 0.8),    # exact copy, but the object is claimed: FP (cov) / TP (IoU)
            (2, (50, 95, 50, 61), 0.9),    # 11 of 25 columns: 44 % covered -> FP both ways
            (3, (5, 30, 55, 80), 0.9)],    # 25 of 44 columns: 57 % covered, IoU 0.57 -> TP both ways
        2: [(4, (65, 95, 10, 36), 0.6)],   # 26 of 50 columns: 52 % covered, IoU 0.52 -> TP both ways
    }
    r = _run(coco_gt, preds)
    pc = r["per_class"]
    cov = {n: (pc[n]["coverage"]["TP"], pc[n]["coverage"]["FP"], pc[n]["coverage"]["FN"]) for n in CLASS_NAMES[:4]}
    assert cov == {"cell_scraper": (1, 1, 1), "micro_tube": (0, 1, 1), "needle_holder": (1, 0, 0),
                   "pasteur_pipette": (1, 0, 0)}
    iou = {n: (pc[n]["TP"], pc[n]["FP"], pc[n]["FN"]) for n in CLASS_NAMES[:4]}
    assert iou == {"cell_scraper": (1, 1, 1), "micro_tube": (0, 1, 1), "needle_holder": (1, 0, 0),
                   "pasteur_pipette": (1, 0, 0)}
    # the big detection claims the object under coverage, the exact copy under IoU
    assert r["overall"]["coverage"] == {"TP": 3, "FP": 2, "FN": 2}
    md = to_markdown(r)
    assert "| Cell scraper |" in md and "TP cov" in md


def test_coverage_big_mask_over_thin_object_is_a_tp_only_by_coverage(coco_gt):
    preds = {1: [(1, (0, 90, 0, 90), 0.9)], 2: [(1, (20, 65, 20, 50), 0.9)]}
    r = _run(coco_gt, preds)
    c = r["per_class"]["cell_scraper"]
    assert (c["TP"], c["FP"], c["FN"]) == (1, 1, 1)           # IoU 0.15: a miss plus an FP
    assert c["coverage"] == {"TP": 2, "FP": 0, "FN": 0}        # it covers the whole object


def test_soft_masks_become_pixels_above_the_mask_threshold(coco_gt):
    """A soft mask of 0.45 on exactly the object: no pixel at 0.5, the object itself at 0.4."""
    preds = {i: _pred([(c, rect, 0.9) for c, rect in objs]) for i, objs in GT.items()}
    for p in preds.values():
        p["masks"] = p["masks"].astype(np.float32) * 0.45
    ap = {}
    for t in (0.5, 0.4):
        ev = CocoEvaluator(coco_gt, score_threshold=0.5, mask_threshold=t)
        ev.update(preds)
        ev.accumulate()
        r = ev.summarize()
        assert r["mask_threshold"] == t and r["overall"]["bbox"]["AP50"] == 100.0
        ap[t] = r["overall"]["segm"]["AP50"]
    assert ap == {0.5: 0.0, 0.4: 100.0}


def test_evaluate_model_sweeps_mask_thresholds_in_one_pass(coco_gt):
    torch = pytest.importorskip("torch")
    from grasplook.vision.training.evaluate import evaluate_model, sweep_markdown

    class Fixed(torch.nn.Module):  # the soft masks above, one image after the other
        def __init__(self):
            super().__init__()
            self.calls = 0

        def forward(self, images):
            p = _pred([(c, rect, 0.9) for c, rect in GT[1 + self.calls]])
            self.calls += 1
            masks = torch.from_numpy(p["masks"]).float()[:, None] * 0.45
            return [{"boxes": torch.from_numpy(p["boxes"]), "scores": torch.from_numpy(p["scores"]).float(),
                     "labels": torch.from_numpy(p["labels"]), "masks": masks}]

    class Images:
        coco, ids = coco_gt, sorted(GT)

        def __len__(self):
            return len(self.ids)

        def load_image(self, image_id):
            return np.zeros((H, W, 3), np.uint8)

    model = Fixed()
    r = evaluate_model(model, Images(), mask_threshold=0.5, mask_sweep=(0.6, 0.4), progress=False)
    assert model.calls == 2  # one inference pass for all thresholds
    assert r["overall"]["segm"]["AP50"] == 0.0
    assert list(r["mask_threshold_sweep"]) == [0.4, 0.6]
    assert r["mask_threshold_sweep"][0.4]["segm"]["AP50"] == 100.0
    assert r["mask_threshold_sweep"][0.4]["per_class_AP50"]["cell_scraper"] == 100.0
    assert r["mask_threshold_sweep"][0.6]["segm"]["AP50"] == 0.0
    assert "| 0.4 | 100.0 | 100.0 |" in sweep_markdown(r)
