"""meta/stats.json and the per-episode ``stats/...`` columns, computed as lerobot computes them
(lerobot/datasets/compute_stats.py, v0.4.4):

- a vector column (N, D): min, max, mean, std (population), and the quantiles q01 q10 q50
  q90 q99, each (D,); ``count`` [N]. A scalar column (N,) gives shape (1,) throughout.
  Fewer than two rows: every quantile is the mean (lerobot's rule).
- a video column: a sample of the episode's frames (``sample_indices``), each shrunk by an
  integer stride once its longer side reaches 300 px, per colour channel (RGB), divided by
  255, shape (3, 1, 1); ``count`` [frames sampled].
- the dataset's stats: the episodes' aggregated — min of mins, max of maxes, the count-weighted
  mean, the pooled std (parallel variance), and the count-weighted mean of each quantile.

Quantiles: lerobot estimates them from 5000-bin histograms (``RunningQuantileStats``), which
gives the ⌈qN⌉-th smallest value to within a bin; these are that value exactly (numpy's
``inverted_cdf``), so they agree with lerobot's to within a bin width (1/5000 of the range).
numpy's default, linear interpolation, does not: on a column with a gap (the action jumping
from the held pose to the first target) it can differ by up to half the range. Checked by loading an
export with lerobot 0.4.4 (tests/trials/lerobot/test_loads_in_lerobot.py).
"""

from __future__ import annotations

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(round(q * 100)):02d}" for q in QUANTILES)


def estimate_num_samples(length: int, min_samples: int = 100, max_samples: int = 10_000, power: float = 0.75) -> int:
    """How many frames of an episode of ``length`` rows the image stats look at (lerobot's heuristic)."""
    if length < min_samples:
        min_samples = length
    return max(min_samples, min(int(length**power), max_samples))


def sample_indices(length: int) -> np.ndarray:
    """The rows whose frames the image stats sample: evenly spread, first and last included."""
    return np.round(np.linspace(0, length - 1, estimate_num_samples(length))).astype(np.int64)


def shrink_for_stats(rgb: np.ndarray, target_px: int = 150, threshold_px: int = 300) -> np.ndarray:
    """(H, W, 3) → every k-th pixel, k = longer side // 150, once the longer side is 300 px or more."""
    height, width = rgb.shape[:2]
    if max(height, width) < threshold_px:
        return rgb
    stride = int(width / target_px) if width > height else int(height / target_px)
    return rgb[::stride, ::stride]


def vector_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Stats of one column: ``values`` (N, D) or (N,) for a scalar column."""
    data = values.reshape(len(values), -1).astype(np.float64)
    out = {"min": data.min(axis=0), "max": data.max(axis=0), "mean": data.mean(axis=0), "std": data.std(axis=0)}
    if len(data) < 2:
        out.update({key: out["mean"].copy() for key in QUANTILE_KEYS})
    else:
        for key, q in zip(QUANTILE_KEYS, np.quantile(data, QUANTILES, axis=0, method="inverted_cdf")):
            out[key] = q
    out["count"] = np.array([len(data)], dtype=np.int64)
    return out


def image_stats(frames_rgb: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Stats of a video column from its sampled frames (each (H, W, 3) uint8 RGB, shrunk)."""
    pixels = np.concatenate([f.reshape(-1, 3) for f in frames_rgb]).astype(np.float64) / 255.0
    out = vector_stats(pixels)
    out = {key: value.reshape(3, 1, 1) for key, value in out.items() if key != "count"}
    out["count"] = np.array([len(frames_rgb)], dtype=np.int64)
    return out


def aggregate(episodes: list[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, np.ndarray]]:
    """The dataset's stats from every episode's (lerobot's ``aggregate_stats``)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for key in sorted({k for stats in episodes for k in stats}):
        parts = [stats[key] for stats in episodes if key in stats]
        counts = np.array([float(p["count"][0]) for p in parts])
        total = counts.sum()
        means = np.stack([p["mean"] for p in parts])
        weights = counts.reshape((-1,) + (1,) * (means.ndim - 1))
        mean = (means * weights).sum(axis=0) / total
        pooled = ((np.stack([p["std"] for p in parts]) ** 2 + (means - mean) ** 2) * weights).sum(axis=0) / total
        agg = {"min": np.min(np.stack([p["min"] for p in parts]), axis=0),
               "max": np.max(np.stack([p["max"] for p in parts]), axis=0),
               "mean": mean, "std": np.sqrt(pooled), "count": np.array([int(total)], dtype=np.int64)}
        for q in QUANTILE_KEYS:
            if all(q in p for p in parts):
                agg[q] = (np.stack([p[q] for p in parts]) * weights).sum(axis=0) / total
        out[key] = agg
    return out


def as_json(stats: dict[str, dict[str, np.ndarray]]) -> dict:
    """Nested lists and numbers, the layout of meta/stats.json."""
    return {key: {name: value.tolist() for name, value in feature.items()} for key, feature in sorted(stats.items())}


def flat_columns(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, list]:
    """``stats/<feature>/<stat>`` → value as lists: an episode's row in meta/episodes."""
    return {f"stats/{key}/{name}": value.tolist() for key, feature in stats.items() for name, value in feature.items()}
