"""The detector on mock-camera frames of the lab scene: which classes it finds, per frame.

    nice -n 10 .venv/bin/python bench/bench_detector_scene.py --weights grasplook/data/models/cpu_mobilenet.pt \\
        --seeds 1 2 3 --frames 6

Scene seeds other than the default (0) rearrange the instruments and draw new cut-outs. Each
frame is rendered from the mock start pose moved along `make demo`'s `survey` motion. An
instrument counts as visible when at least half of it is unoccluded and the image border does
not cut it; it is *found* when a detection of its class with score >= --score-threshold has a
box IoU >= 0.5 with it. Prints per class "found / visible" frames and the classes found in
most of their visible frames (the issue's bar: at least 7 of the 8).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def box_iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", default="grasplook/data/models/cpu_mobilenet.pt")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--frames", type=int, default=6, help="frames per seed, spread over the survey motion")
    p.add_argument("--score-threshold", type=float, default=0.5)
    p.add_argument("--min-size", type=int, default=None, help="model input short side (default: the file's)")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()

    from bench._survey_frames import survey_frames
    from grasplook.vision.classes import CLASS_NAMES
    from grasplook.vision.runtime.inference import MaskRCNNDetector

    det = MaskRCNNDetector(args.weights, score_threshold=args.score_threshold, min_size=args.min_size,
                           torch_threads=args.threads)
    visible = {n: 0 for n in CLASS_NAMES}
    found = {n: 0 for n in CLASS_NAMES}
    t0 = time.perf_counter()
    for seed in args.seeds:
        for frame in survey_frames(seed, args.frames):
            dets = det.detect(frame)
            for g in frame.ground_truth:
                if g.truncated or g.visible_fraction < 0.5:
                    continue
                visible[g.class_name] += 1
                if any(d.class_name == g.class_name and box_iou(d.box, g.box) >= 0.5 for d in dets):
                    found[g.class_name] += 1
    n_frames = len(args.seeds) * args.frames
    print(f"weights {args.weights}, seeds {args.seeds}, {n_frames} frames, score >= {args.score_threshold}, "
          f"{(time.perf_counter() - t0) / n_frames:.2f} s/frame")
    most = 0
    for n in CLASS_NAMES:
        ok = visible[n] > 0 and found[n] > visible[n] / 2
        most += ok
        print(f"  {n:16s} found in {found[n]:3d} / {visible[n]:3d} frames where visible{'  (most)' if ok else ''}")
    print(f"classes found in most frames where visible: {most} / {len(CLASS_NAMES)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
