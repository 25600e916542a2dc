"""The held-out curve: mask AP50 against iterations while a run trains.

Every ``eval_every`` iterations the training loop hands the model (in eval mode, at its test
input size) to a :class:`HeldOutCurve`, which runs pycocotools on the first ``max_images``
images of a held-out split and appends one JSON line to ``curve.jsonl`` in the run folder::

    {"iteration": 900, "images": 60, "mask_AP50": 41.2, "mask_AP": 17.9, "box_AP50": 55.0,
     "per_class_mask_AP50": {"cell_scraper": 60.1, ...}, "best": true, "wall_s": 31.4}

The best mask AP50 so far (read back from ``curve.jsonl`` on resume) keeps its inference
weights in ``best.pt``, exported from the checkpoint of that iteration: a run that flattens
or overfits still leaves its best model, and where the curve flattens is plain to see
(``curve.png``).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

CURVE = "curve.jsonl"
BEST = "best.pt"


def read_curve(path) -> list[dict]:
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


class HeldOutCurve:
    """Evaluates a model on a held-out ``CocoInstances`` split and logs the curve in *out_dir*."""

    def __init__(self, dataset, out_dir, *, max_images: int = 60, device: str = "cpu") -> None:
        if max_images <= 0:
            raise ValueError(f"max_images must be positive, got {max_images}")
        self.dataset = dataset
        self.out_dir = Path(out_dir)
        self.max_images = max_images
        self.device = device
        done = [r["mask_AP50"] for r in read_curve(self.out_dir / CURVE) if _finite(r.get("mask_AP50"))]
        self.best_mask_ap50 = max(done) if done else -math.inf

    def __call__(self, model, iteration: int, checkpoint_path) -> dict[str, Any]:
        """Evaluate *model* (already in eval mode); export ``best.pt`` from *checkpoint_path* if best."""
        from grasplook.vision.training.evaluate import evaluate_model
        from grasplook.vision.weights import export_checkpoint

        t0 = time.monotonic()
        res = evaluate_model(model, self.dataset, max_images=self.max_images, device=self.device, progress=False)
        overall = res["overall"]
        rec: dict[str, Any] = {
            "iteration": int(iteration), "images": res["images"],
            "mask_AP50": overall["segm"]["AP50"], "mask_AP": overall["segm"]["AP"],
            "box_AP50": overall["bbox"]["AP50"],
            "per_class_mask_AP50": {name: v["segm"]["AP50"] for name, v in res["per_class"].items()},
        }
        rec["best"] = _finite(rec["mask_AP50"]) and rec["mask_AP50"] > self.best_mask_ap50
        if rec["best"]:
            self.best_mask_ap50 = rec["mask_AP50"]
            export_checkpoint(checkpoint_path, self.out_dir / BEST)
        rec["wall_s"] = round(time.monotonic() - t0, 1)
        with open(self.out_dir / CURVE, "a") as f:
            f.write(json.dumps(rec) + "\n")
        return rec


def plot_curve(curve_path, png_path) -> None:
    """mask AP50 (overall and per class) against iterations, to a PNG."""
    recs = read_curve(curve_path)
    if not recs:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    its = [r["iteration"] for r in recs]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(its, [r["mask_AP50"] for r in recs], "k-o", lw=2, ms=3, label="mask AP50 (all)")
    for name in recs[-1]["per_class_mask_AP50"]:
        ax.plot(its, [r["per_class_mask_AP50"].get(name, math.nan) for r in recs], lw=0.8, label=name)
    ax.set_xlabel("iteration")
    ax.set_ylabel("mask AP50 on the held-out images (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)
