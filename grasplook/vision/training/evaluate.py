"""Evaluation: COCO AP/AP50/AP75/APm (masks and boxes) and TP/FP/FN per class -> Table I.

``CocoEvaluator(coco_gt)`` follows torchvision's references: ``update(predictions)``
with ``{image_id: {"boxes": (N,4) x1y1x2y2, "scores": (N,), "labels": (N,) 1-based,
"masks": (N,H,W) or (N,1,H,W), bool or probabilities}}`` (numpy or torch), then
``accumulate()``, then ``summarize()`` -> a results dict::

    {"images": n, "score_threshold": 0.5, "mask_threshold": 0.5,
     "overall": {"segm": {"AP", "AP50", "AP75", "APm"}, "bbox": {...}, "TP", "FP", "FN"},
     "per_class": {class_name: {"segm": {...}, "bbox": {...}, "TP", "FP", "FN", "instances"}}}

AP values are percentages (NaN where a class has no ground truth in the bin, e.g. APm
when no instance is medium-sized). Object metrics use the mask IoU at 0.5 from
pycocotools' own greedy matching (by score): a detection with score >= threshold is a TP
if it is matched to a ground truth, else an FP; a ground truth not matched by any such
detection is an FN. Beside them, ``"coverage"`` holds the paper's TP/FP/FN (a TP covers
>= 50 % of its object, see ``coverage.py``). AP itself uses every detection.

Soft masks (probabilities) become instance pixels at ``mask_threshold`` (the weights file's,
0.5 where it names none). ``evaluate_model(..., mask_sweep=(0.4, 0.5))`` scores mask AP at
other thresholds from the same inference pass (``"mask_threshold_sweep"``), to choose the
one ``grasplook export --mask-threshold`` stores, on a held-out set.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from grasplook.vision.classes import CLASS_NAMES, CLASS_TITLES

#: The paper's Table I (ResNet-101-FPN, 2000 test images): AP, AP50, AP75, APm, TP, FP, FN.
PAPER_TABLE_I: dict[str, tuple[float, float, float, float, int, int, int]] = {
    "cell_scraper": (75.4, 87.3, 79.5, 83.5, 1784, 35, 216),
    "micro_tube": (87.4, 97.2, 92.1, 92.7, 1927, 23, 73),
    "needle_holder": (86.8, 96.9, 90.2, 91.1, 1902, 21, 98),
    "pasteur_pipette": (76.3, 88.1, 84.9, 83.7, 1801, 34, 199),
    "pipettor": (81.4, 93.6, 88.4, 89.5, 1847, 28, 153),
    "centrifuge_tube": (88.2, 97.5, 93.2, 93.8, 1939, 17, 61),
    "vacuum_tube": (85.5, 94.8, 89.1, 89.9, 1893, 29, 107),
    "swab": (77.0, 86.3, 82.1, 84.6, 1808, 38, 192),
}

_METRICS = ("AP", "AP50", "AP75", "APm")


def _quiet():
    return contextlib.redirect_stdout(io.StringIO())


class CocoEvaluator:
    def __init__(self, coco_gt, iou_types=("segm", "bbox"), score_threshold: float = 0.5,
                 mask_threshold: float = 0.5) -> None:
        self.coco_gt = coco_gt
        self.iou_types = tuple(iou_types)
        self.score_threshold = float(score_threshold)
        self.mask_threshold = float(mask_threshold)
        self.cat_ids = sorted(coco_gt.getCatIds())
        self.class_names = [coco_gt.loadCats(c)[0]["name"] for c in self.cat_ids]
        self.results: list[dict] = []
        self.img_ids: list[int] = []
        self.evals: dict = {}

    def update(self, predictions: dict) -> None:
        from pycocotools import mask as mask_utils

        for image_id, p in predictions.items():
            self.img_ids.append(int(image_id))
            boxes = _np(p["boxes"]).reshape(-1, 4)
            scores = _np(p["scores"]).reshape(-1)
            labels = _np(p["labels"]).reshape(-1).astype(int)
            masks = p.get("masks")
            if masks is not None:
                masks = _np(masks)
                if masks.ndim == 4:
                    masks = masks[:, 0]
                masks = masks > self.mask_threshold if masks.dtype != bool else masks
            for j in range(len(scores)):
                x0, y0, x1, y1 = (float(v) for v in boxes[j])
                r = {"image_id": int(image_id), "category_id": self.cat_ids[labels[j] - 1],
                     "score": float(scores[j]), "bbox": [x0, y0, x1 - x0, y1 - y0]}
                if masks is not None:
                    rle = mask_utils.encode(np.asfortranarray(masks[j].astype(np.uint8)))
                    rle["counts"] = rle["counts"].decode("ascii")
                    r["segmentation"] = rle
                self.results.append(r)

    def accumulate(self) -> None:
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval

        img_ids = sorted(set(self.img_ids))
        for iou_type in self.iou_types:
            res = [dict(r) for r in self.results if iou_type == "bbox" or "segmentation" in r]
            if iou_type == "bbox":
                for r in res:
                    r.pop("segmentation", None)
            with _quiet():
                if res:
                    coco_dt = self.coco_gt.loadRes(res)
                else:  # loadRes cannot take an empty list
                    coco_dt = COCO()
                    coco_dt.dataset = {"images": self.coco_gt.dataset["images"],
                                       "categories": self.coco_gt.dataset["categories"], "annotations": []}
                    coco_dt.createIndex()
                e = COCOeval(self.coco_gt, coco_dt, iou_type)
                e.params.imgIds = img_ids
                e.evaluate()
                e.accumulate()
                e.summarize()
            self.evals[iou_type] = e

    def summarize(self) -> dict:
        out: dict[str, Any] = {"images": len(set(self.img_ids)), "score_threshold": self.score_threshold,
                               "mask_threshold": self.mask_threshold, "overall": {},
                               "per_class": {n: {} for n in self.class_names}}
        for iou_type in self.evals:
            overall, per_class = self.ap_figures(iou_type)
            out["overall"][iou_type] = overall
            for name, figures in per_class.items():
                out["per_class"][name][iou_type] = figures
        counts = self.object_counts()
        for name in self.class_names:
            out["per_class"][name].update(counts[name])
        for key in ("TP", "FP", "FN", "instances"):
            out["overall"][key] = sum(counts[n][key] for n in self.class_names)
        if "segm" in self.evals:  # the paper's definition: coverage of the object >= 50 %
            from grasplook.vision.training.coverage import coverage_counts

            cov = coverage_counts(self.coco_gt, self.results, self.img_ids, self.cat_ids, self.class_names,
                                  self.score_threshold)
            for name in self.class_names:
                out["per_class"][name]["coverage"] = cov[name]
            out["overall"]["coverage"] = {k: sum(cov[n][k] for n in self.class_names) for k in ("TP", "FP", "FN")}
        return out

    def ap_figures(self, iou_type: str) -> tuple[dict, dict[str, dict]]:
        """(overall, per class) AP, AP50, AP75, APm in % for an accumulated *iou_type*."""
        e = self.evals[iou_type]
        s = e.stats
        overall = {"AP": _pct(s[0]), "AP50": _pct(s[1]), "AP75": _pct(s[2]), "APm": _pct(s[4])}
        prec = e.eval["precision"]  # [T, R, K, A, M]
        per_class = {name: {"AP": _mean(prec[:, :, k, 0, -1]), "AP50": _mean(prec[0, :, k, 0, -1]),
                            "AP75": _mean(prec[5, :, k, 0, -1]), "APm": _mean(prec[:, :, k, 2, -1])}
                     for k, name in enumerate(self.class_names)}
        return overall, per_class

    def object_counts(self) -> dict[str, dict[str, int]]:
        """TP/FP/FN per class at IoU >= 0.5 (masks if evaluated, else boxes)."""
        e = self.evals["segm" if "segm" in self.evals else "bbox"]
        thr = self.score_threshold
        counts = {n: {"TP": 0, "FP": 0, "FN": 0, "instances": 0} for n in self.class_names}
        name_of = dict(zip(self.cat_ids, self.class_names))
        all_rng = e.params.areaRng[0]
        max_det = e.params.maxDets[-1]
        for ev in e.evalImgs:
            if ev is None or ev["aRng"] != all_rng or ev["maxDet"] != max_det:
                continue
            c = counts[name_of[ev["category_id"]]]
            scores = dict(zip(ev["dtIds"], ev["dtScores"]))
            dt_m, dt_ig = ev["dtMatches"][0], ev["dtIgnore"][0]
            for d, s in enumerate(ev["dtScores"]):
                if s < thr or dt_ig[d]:
                    continue
                if dt_m[d] > 0:
                    c["TP"] += 1
                else:
                    c["FP"] += 1
            gt_ig = np.asarray(ev["gtIgnore"]).astype(bool)
            for g, m in enumerate(ev["gtMatches"][0]):
                if gt_ig[g]:
                    continue
                c["instances"] += 1
                if m == 0 or scores.get(int(m), -1.0) < thr:
                    c["FN"] += 1
        return counts


def _np(x):
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _pct(v: float) -> float:
    return float("nan") if v < 0 else round(100.0 * float(v), 2)


def _mean(a: np.ndarray) -> float:
    a = a[a > -1]
    return float("nan") if a.size == 0 else round(100.0 * float(a.mean()), 2)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "–" if math.isnan(v) else f"{v:.1f}"
    return str(v)


def _cov(r: dict) -> list:
    c = r.get("coverage")
    return [c["TP"], c["FP"], c["FN"]] if c else ["", "", ""]


def table_rows(results: dict) -> list[list]:
    """Table I rows: class title, AP, AP50, AP75, APm (masks), TP, FP, FN (IoU >= 0.5), then
    TP, FP, FN (coverage >= 50 %, the paper's definition); last row all classes."""
    rows = []
    for name, r in results["per_class"].items():
        m = r.get("segm", r.get("bbox"))
        rows.append([CLASS_TITLES.get(name, name), *(m[k] for k in _METRICS), r["TP"], r["FP"], r["FN"], *_cov(r)])
    o = results["overall"]
    m = o.get("segm", o.get("bbox"))
    rows.append(["All classes", *(m[k] for k in _METRICS), o["TP"], o["FP"], o["FN"], *_cov(o)])
    return rows


def to_markdown(results: dict) -> str:
    n = results["images"]
    head = ("| Object class | AP | AP50 | AP75 | APm | TP | FP | FN | TP cov | FP cov | FN cov |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n")
    body = "".join("| " + " | ".join(_fmt(v) for v in row) + " |\n" for row in table_rows(results))
    text = (f"Pixel metrics (mask AP, %, masks at probability > {results.get('mask_threshold', 0.5):g}) and "
            f"object metrics at score >= {results['score_threshold']}, "
            f"counts out of {n} images: TP/FP/FN by mask IoU >= 0.5, and TP/FP/FN cov as the paper "
            f"defines them (a TP covers >= 50 % of its object)\n\n" + head + body)
    if "bbox" in results["overall"]:
        b = results["overall"]["bbox"]
        text += ("\nBox AP (all classes): " + ", ".join(f"{k} {_fmt(b[k])}" for k in _METRICS) + "\n")
    return text + sweep_markdown(results)


def comparison_markdown(results: dict) -> str:
    """Ours next to the paper's Table I, one row per class."""
    lines = ["| Object class | AP ours / paper | AP50 | AP75 | APm | TP cov | FP cov | FN cov |",
             "|---|---|---|---|---|---|---|---|"]
    n = results["images"]
    for name, r in results["per_class"].items():
        m = r.get("segm", r.get("bbox"))
        p = PAPER_TABLE_I.get(name)
        c = r.get("coverage", r)  # the paper's TP/FP/FN definition where evaluated
        ours = [m[k] for k in _METRICS] + [c["TP"], c["FP"], c["FN"]]
        cells = [f"{_fmt(a)} / {_fmt(b)}" for a, b in zip(ours, p)] if p else [_fmt(a) for a in ours]
        lines.append(f"| {CLASS_TITLES.get(name, name)} | " + " | ".join(cells) + " |")
    lines.append(f"\nOurs: {n} test images; paper: 2000 test images.")
    return "\n".join(lines) + "\n"


def write_outputs(results: dict, out_dir) -> None:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(results, indent=2, allow_nan=True))
    (out / "table.md").write_text(to_markdown(results))
    (out / "comparison.md").write_text(comparison_markdown(results))
    with open(out / "table.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["class", "AP", "AP50", "AP75", "APm", "TP", "FP", "FN", "TP_cov", "FP_cov", "FN_cov"])
        for row in table_rows(results):
            w.writerow(["" if isinstance(v, float) and math.isnan(v) else v for v in row])


def load_any_model(path, **inference_settings):
    """(model, metadata) from an inference weights file or a training checkpoint;
    *inference_settings* (``inference_settings.py``) replace the stored ones."""
    from grasplook.vision.weights import _load, build_from_weights, read_weights

    doc = _load(path)
    if "model_state" in doc:
        doc = read_weights(path)
        return (build_from_weights(doc, **inference_settings),
                {k: v for k, v in doc.items() if k != "model_state"})
    if "model" in doc and "config" in doc:
        from grasplook.vision.models import build_model
        from grasplook.vision.training.presets import TrainConfig

        cfg = TrainConfig.from_dict(doc["config"])
        kw = cfg.model_kwargs()
        kw["pretrained_backbone"] = False
        kw.update(inference_settings)
        model = build_model(cfg.arch, len(doc["class_names"]) + 1, **kw)
        model.load_state_dict(doc["model"])
        return model.eval(), {"arch": cfg.arch, "class_names": doc["class_names"], "preset": cfg.preset}
    from grasplook.vision.errors import WeightsError

    raise WeightsError(f"{path}: neither an inference weights file nor a training checkpoint")


def evaluate_model(model, dataset, *, score_threshold: float = 0.5, mask_threshold: float = 0.5,
                   mask_sweep: tuple[float, ...] = (), max_images: int | None = None,
                   device: str = "cpu", progress: bool = True) -> dict:
    """Run *model* (eval mode) over a CocoInstances *dataset*; returns ``summarize()``'s dict,
    and, where *mask_sweep* names thresholds to score besides *mask_threshold*,
    ``"mask_threshold_sweep"``: {threshold: {"segm": overall, "per_class_AP50": {name: AP50}}}."""
    import torch
    from tqdm import tqdm

    ev = CocoEvaluator(dataset.coco, score_threshold=score_threshold, mask_threshold=mask_threshold)
    sweep = {float(t): CocoEvaluator(dataset.coco, ("segm",), score_threshold, float(t)) for t in mask_sweep}
    n = len(dataset) if max_images is None else min(max_images, len(dataset))
    model.eval().to(device)
    with torch.inference_mode():
        for idx in tqdm(range(n), desc="evaluate", unit="img", disable=not progress, dynamic_ncols=True):
            image_id = dataset.ids[idx]
            img = torch.from_numpy(dataset.load_image(image_id)).permute(2, 0, 1).float().div_(255.0)
            out = model([img.to(device)])[0]
            prediction = {image_id: {k: v.cpu() for k, v in out.items()}}
            for e in (ev, *sweep.values()):
                e.update(prediction)
    ev.accumulate()
    results = ev.summarize()
    if sweep:
        results["mask_threshold_sweep"] = {}
        for t, e in sorted(sweep.items()):
            e.accumulate()
            overall, per_class = e.ap_figures("segm")
            results["mask_threshold_sweep"][t] = {
                "segm": overall, "per_class_AP50": {name: f["AP50"] for name, f in per_class.items()}}
    return results


def sweep_markdown(results: dict) -> str:
    """Mask AP at each swept mask threshold, one row each ("" when none was swept)."""
    sweep = results.get("mask_threshold_sweep")
    if not sweep:
        return ""
    names = list(results["per_class"])
    lines = ["| mask threshold | mask AP | AP50 | AP75 | " + " | ".join(CLASS_TITLES.get(n, n) for n in names) + " |",
             "|---" * (4 + len(names)) + "|"]
    for t, r in sweep.items():
        m = r["segm"]
        lines.append(f"| {t:g} | {_fmt(m['AP'])} | {_fmt(m['AP50'])} | {_fmt(m['AP75'])} | "
                     + " | ".join(_fmt(r["per_class_AP50"][n]) for n in names) + " |")
    return ("\nMask AP at other mask thresholds (same detections; per class: mask AP50)\n\n"
            + "\n".join(lines) + "\n")


def main(args) -> int:
    import torch

    from grasplook.errors import UsageError
    from grasplook.vision.errors import DatasetError
    from grasplook.vision.training.dataset import annotation_file
    from grasplook.vision.training.engine import CocoInstances
    from grasplook.vision.training.inference_settings import (
        check_mask_threshold,
        parse_inference_settings,
        parse_mask_thresholds,
    )
    from grasplook.vision.weights import DEFAULT_MASK_THRESHOLD

    if args.split not in ("train", "test"):
        raise UsageError(f"--split: expected train or test, got {args.split!r}")
    if not 0.0 <= args.score_threshold <= 1.0:
        raise UsageError(f"--score-threshold: must be within 0..1, got {args.score_threshold}")
    sweep = parse_mask_thresholds(args.mask_sweep or "", "--mask-sweep")
    if args.mask_threshold is not None:
        check_mask_threshold(args.mask_threshold, "--mask-threshold")
    settings = parse_inference_settings(args.set)
    torch.set_num_threads(max(1, args.threads))
    model, meta = load_any_model(args.weights, **settings)
    mask_threshold = (args.mask_threshold if args.mask_threshold is not None
                      else meta.get("mask_threshold", DEFAULT_MASK_THRESHOLD))
    dataset = CocoInstances(annotation_file(args.data, args.split), args.data)
    if list(meta.get("class_names", dataset.class_names)) != list(dataset.class_names):
        raise DatasetError(f"{args.data}: classes {list(dataset.class_names)} differ from the weights' "
                           f"{list(meta['class_names'])}")
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    results = evaluate_model(model, dataset, score_threshold=args.score_threshold, mask_threshold=mask_threshold,
                             mask_sweep=sweep, max_images=args.max_images, device=device,
                             progress=not args.quiet)
    results["weights"] = str(args.weights)
    if settings:
        results["inference_settings"] = settings
    results["data"] = str(args.data)
    print(to_markdown(results))
    if args.out:
        write_outputs(results, args.out)
        print(f"wrote {Path(args.out) / 'table.md'}, table.csv, metrics.json, comparison.md")
    return 0


assert tuple(PAPER_TABLE_I) == CLASS_NAMES
