"""Inference cost of detector weights files, alternated on the same mock-camera frames.

    .venv/bin/python bench/bench_detector_cost.py --weights OLD.pt grasplook/data/models/cpu_mobilenet.pt

Renders --frames frames of the lab scene once (scene seed --seed, along `make demo`'s `survey`
motion, as bench/bench_detector_scene.py does), then runs each file's detector over all of them,
the files taking turns for --rounds rounds, so that the host's drift falls on every file alike.
Prints ms per frame for each round, the medians, and each file's median over the first's:
the figure to compare on a shared machine (a ratio within one run, not an absolute time).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", nargs="+", default=["grasplook/data/models/cpu_mobilenet.pt"])
    p.add_argument("--seed", type=int, default=1, help="scene seed")
    p.add_argument("--frames", type=int, default=6)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()

    from bench._survey_frames import survey_frames
    from grasplook.vision.runtime.inference import MaskRCNNDetector

    frames = survey_frames(args.seed, args.frames)
    detectors = [MaskRCNNDetector(w, torch_threads=args.threads) for w in args.weights]
    for det in detectors:
        det.detect(frames[0])  # first call: allocations, not the steady state
    ms: list[list[float]] = [[] for _ in detectors]
    for _ in range(args.rounds):
        for i, det in enumerate(detectors):
            t0 = time.perf_counter()
            for frame in frames:
                det.detect(frame)
            ms[i].append(1000.0 * (time.perf_counter() - t0) / len(frames))
    base = statistics.median(ms[0])
    print(f"{len(frames)} frames of scene seed {args.seed}, {args.rounds} rounds alternated, {args.threads} threads")
    for w, m in zip(args.weights, ms):
        med = statistics.median(m)
        print(f"  {w}: {' / '.join(f'{v:.0f}' for v in m)} ms a frame, median {med:.0f}, {med / base:.2f}x the first")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
