#!/usr/bin/env python
"""Load a `grasplook export lerobot` dataset with lerobot itself, check what it reads, print a summary.

    python scripts/check_lerobot_load.py DATASET_DIR [--backend torchcodec|pyav] [--every-row]
                                         [--save-frames DIR]

Run it with the Python of an environment that has lerobot (0.4 or later; this script does not
import GraspLook), e.g. `~/lerobot-env/bin/python scripts/check_lerobot_load.py datasets/ur3-pick`.
docs/datasets.md, "Checking an export with lerobot itself", says which version it was run with
and what that needed.

What it checks, all through lerobot's own classes (`LeRobotDataset`, `LeRobotDatasetMetadata`):

- the dataset opens from DATASET_DIR (offline: `HF_HUB_OFFLINE=1` unless already set, so a missing
  file fails at once instead of trying the Hub); its length, episodes, fps, features, tasks;
- `meta.stats` has every feature with min, max, mean, std, count and the quantiles, of the feature's
  shape (3×1×1 for a camera), and lerobot's `compute_episode_stats` + `aggregate_stats` on the rows
  give the same min, max, mean and std (the quantiles to within lerobot's histogram estimate);
- items at the start, middle and end of every episode (every row with `--every-row`, through a
  torch DataLoader): indices, `timestamp = frame_index / fps`, the task text, vector shapes, and a
  decoded frame of each camera (lerobot raises if the frame's timestamp is more than its
  `tolerance_s`, 1e-4 s, from the one asked for); `validate_frame` accepts a row;
- the same with `delta_timestamps` as ACT / Diffusion Policy ask (state and cameras one step back,
  an action chunk ahead): shapes, and the `_is_pad` flags at episode edges;
- `dataset_to_policy_features`: the state, action and camera inputs a policy would be built with.

Exit status 0 and the summary; 1 and the error (lerobot's traceback) when loading or a check fails.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import os
import sys
import traceback
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

INDEX_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
QUANTILES = ("q01", "q10", "q50", "q90", "q99")
STATS_KEYS = ("min", "max", "mean", "std", "count", *QUANTILES)


class CheckFailed(AssertionError):
    """lerobot loaded the dataset but read something other than what the export means."""


def _expect(condition: bool, message: str) -> None:
    if not condition:
        raise CheckFailed(message)


def lerobot_version() -> str:
    try:
        return importlib.metadata.version("lerobot")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def default_backend() -> str:
    from lerobot.datasets.video_utils import get_safe_default_codec

    return get_safe_default_codec()


def open_dataset(root: Path, backend: str, delta_timestamps: dict | None = None, repo_id: str = "local/check"):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if backend == "pyav":
        import torchvision.io

        # lerobot 0.4's pyav path is torchvision's VideoReader, which newer torchvision releases dropped.
        if not hasattr(torchvision.io, "VideoReader"):
            raise RuntimeError(f"video_backend='pyav' needs torchvision.io.VideoReader, which torchvision "
                               f"{importlib.metadata.version('torchvision')} does not have (lerobot "
                               f"{lerobot_version()} pins an older torchvision); use --backend torchcodec")
    return LeRobotDataset(repo_id=repo_id, root=root, video_backend=backend, delta_timestamps=delta_timestamps)


def _rows_to_check(meta, every_row: bool) -> list[tuple[int, int]]:
    """(episode, absolute row) pairs: start, middle and end of each episode, or every row."""
    rows = []
    for ep in range(meta.total_episodes):
        start, stop = meta.episodes[ep]["dataset_from_index"], meta.episodes[ep]["dataset_to_index"]
        picks = range(start, stop) if every_row else sorted({start, (start + stop - 1) // 2, stop - 1})
        rows.extend((ep, i) for i in picks)
    return rows


def _check_item(ds, ep: int, i: int, item: dict) -> None:
    meta, fps = ds.meta, ds.fps
    start = meta.episodes[ep]["dataset_from_index"]
    where = f"row {i} (episode {ep})"
    _expect(int(item["episode_index"]) == ep, f"{where}: episode_index {int(item['episode_index'])}")
    _expect(int(item["index"]) == i, f"{where}: index {int(item['index'])}")
    _expect(int(item["frame_index"]) == i - start, f"{where}: frame_index {int(item['frame_index'])}")
    _expect(abs(float(item["timestamp"]) - (i - start) / fps) < 1e-5,
            f"{where}: timestamp {float(item['timestamp'])} is not frame_index / fps")
    _expect(item["task"] in meta.episodes[ep]["tasks"], f"{where}: task {item['task']!r} is not the episode's")
    for name, feature in ds.features.items():
        if name in INDEX_KEYS:
            continue
        shape = tuple(feature["shape"])
        if feature["dtype"] == "video":
            h, w, c = shape
            shape = (c, h, w)
        got = tuple(item[name].shape)
        _expect(got == shape, f"{where}: {name} has shape {got}, features say {shape}")
        if feature["dtype"] == "video":
            lo, hi = float(item[name].min()), float(item[name].max())
            _expect(0.0 <= lo <= hi <= 1.0, f"{where}: {name} pixels outside 0 … 1 ({lo} … {hi})")


def _check_validate_frame(ds, item: dict) -> None:
    from lerobot.datasets.utils import validate_frame

    frame = {name: item[name].numpy() for name in ds.features if name not in INDEX_KEYS}
    for key in ds.meta.video_keys:  # as a camera hands it to add_frame: H×W×3 (the loader gives 3×H×W)
        frame[key] = frame[key].transpose(1, 2, 0)
    frame["task"] = item["task"]
    validate_frame(frame, ds.features)  # raises ValueError naming the feature


def _check_stats(ds) -> None:
    import numpy as np
    from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats

    stats, features = ds.meta.stats, ds.features
    _expect(stats is not None, "meta/stats.json is missing")
    for name, feature in features.items():
        _expect(name in stats, f"meta.stats has no {name}")
        _expect(set(STATS_KEYS) <= set(stats[name]), f"meta.stats[{name}] lacks {set(STATS_KEYS) - set(stats[name])}")
        shape = (3, 1, 1) if feature["dtype"] == "video" else tuple(feature["shape"])
        for key in STATS_KEYS:
            want = (1,) if key == "count" else shape
            _expect(np.shape(stats[name][key]) == want, f"meta.stats[{name}][{key}] shape {np.shape(stats[name][key])}")
        if feature["dtype"] != "video":
            _expect(int(stats[name]["count"][0]) == ds.meta.total_frames, f"meta.stats[{name}] count")
    numeric = {name: ft for name, ft in features.items() if ft["dtype"] not in ("video", "image", "string")}
    columns = ds.hf_dataset.with_format("numpy", columns=list(numeric))[:]
    per_episode = []
    for ep in range(ds.meta.total_episodes):
        rows = slice(ds.meta.episodes[ep]["dataset_from_index"], ds.meta.episodes[ep]["dataset_to_index"])
        # float64: lerobot's std is sqrt(E[x²] - E[x]²), which in float32 gives ~1e-4 for a constant column.
        data = {name: np.asarray(columns[name][rows], np.float64).reshape(rows.stop - rows.start, -1)
                for name in numeric}
        per_episode.append(compute_episode_stats(data, numeric))
    ours = aggregate_stats(per_episode)
    for name in numeric:
        span = np.asarray(stats[name]["max"], np.float64) - np.asarray(stats[name]["min"], np.float64)
        for key in STATS_KEYS:
            got, want = np.asarray(stats[name][key], np.float64), np.asarray(ours[name][key], np.float64)
            # lerobot estimates quantiles from 5000-bin histograms per episode; the export's are exact.
            atol = 1e-6 + (0.01 * span if key in QUANTILES else 1e-6 * np.abs(want))
            _expect(bool(np.all(np.abs(got - want.reshape(got.shape)) <= atol)),
                    f"meta.stats[{name}][{key}] = {got.tolist()}, lerobot computes {want.tolist()} from the rows")


def _check_delta_timestamps(root: Path, backend: str, repo_id: str) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    fps, chunk = meta.fps, 5
    delta = {"observation.state": [-1 / fps, 0.0], "action": [k / fps for k in range(chunk)],
             **{key: [-1 / fps, 0.0] for key in meta.camera_keys}}
    ds = open_dataset(root, backend, delta_timestamps=delta, repo_id=repo_id)
    for ep in range(ds.num_episodes):
        start, stop = ds.meta.episodes[ep]["dataset_from_index"], ds.meta.episodes[ep]["dataset_to_index"]
        for i in (start, stop - 1):
            item = ds[i]
            where = f"delta_timestamps, row {i} (episode {ep})"
            _expect(tuple(item["observation.state"].shape) == (2, meta.shapes["observation.state"][0]), where)
            _expect(tuple(item["action"].shape) == (chunk, meta.shapes["action"][0]), where)
            _expect(item["observation.state_is_pad"].tolist() == [i == start, False], f"{where}: state_is_pad")
            want = [i + k >= stop for k in range(chunk)]
            _expect(item["action_is_pad"].tolist() == want, f"{where}: action_is_pad")
            for key in meta.camera_keys:
                h, w, c = meta.shapes[key]
                _expect(tuple(item[key].shape) == (2, c, h, w), f"{where}: {key} shape {tuple(item[key].shape)}")
    return delta


def check(root: str | Path, backend: str | None = None, every_row: bool = False,
          repo_id: str = "local/check") -> dict:
    """Open `root` with lerobot and run the checks; returns a summary, raises on the first failure."""
    import torch
    from lerobot.datasets.utils import dataset_to_policy_features

    root = Path(root)
    backend = backend or default_backend()
    ds = open_dataset(root, backend, repo_id=repo_id)
    meta = ds.meta
    lengths = [meta.episodes[ep]["length"] for ep in range(meta.total_episodes)]
    _expect(len(ds) == meta.total_frames == sum(lengths), f"len {len(ds)}, total_frames {meta.total_frames}, "
                                                          f"episode lengths add to {sum(lengths)}")
    _expect(ds.num_episodes == meta.total_episodes == len(meta.episodes), "episode count")
    _expect(meta.video_keys == [k for k, f in ds.features.items() if f["dtype"] == "video"], "video keys")
    _check_stats(ds)
    rows = _rows_to_check(meta, every_row)
    if every_row:
        loader = torch.utils.data.DataLoader(ds, batch_size=16, num_workers=0)
        _expect(sum(len(batch["index"]) for batch in loader) == len(ds), "a DataLoader pass over every row")
    first_items = {}
    for ep, i in rows:
        item = ds[i]
        _check_item(ds, ep, i, item)
        first_items.setdefault(ep, item)
    for item in first_items.values():
        _check_validate_frame(ds, item)
    delta = _check_delta_timestamps(root, backend, repo_id)
    policy = dataset_to_policy_features(ds.features)
    frame0 = first_items[0] if first_items else {}
    return {
        "lerobot": lerobot_version(), "backend": backend, "root": str(root),
        "episodes": ds.num_episodes, "frames": len(ds), "fps": ds.fps, "robot_type": meta.robot_type,
        "episode_lengths": lengths, "tasks": list(meta.tasks.index),
        "features": {name: (f["dtype"], tuple(f["shape"])) for name, f in ds.features.items()},
        "policy_features": {name: (f.type.name, tuple(f.shape)) for name, f in policy.items()},
        "rows_checked": len(rows), "delta_timestamps": delta,
        "cameras": {key: {"shape": tuple(frame0[key].shape),
                          "channel_means": [round(float(v), 4) for v in frame0[key].mean(dim=(1, 2))]}
                    for key in meta.video_keys},
        "first_item": frame0,
    }


def print_summary(summary: dict) -> None:
    print(f"lerobot {summary['lerobot']} loaded {summary['root']} (video_backend={summary['backend']})")
    print(f"  {summary['episodes']} episodes, {summary['frames']} frames at {summary['fps']} fps, "
          f"robot_type {summary['robot_type']}; lengths {summary['episode_lengths']}")
    print(f"  tasks: {summary['tasks']}")
    print("  features:")
    for name, (dtype, shape) in summary["features"].items():
        role = summary["policy_features"].get(name, ("-",))[0]
        print(f"    {name:32} {dtype:8} {str(shape):14} policy: {role}")
    for key, cam in summary["cameras"].items():
        print(f"  {key}: row 0 decodes to {cam['shape']} float, channel means {cam['channel_means']}")
    print(f"  checked {summary['rows_checked']} rows, stats, validate_frame, delta_timestamps "
          f"({', '.join(summary['delta_timestamps'])}): OK")


def save_frames(summary: dict, directory: Path) -> list[Path]:
    import numpy as np
    from PIL import Image

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for key in summary["cameras"]:
        chw = summary["first_item"][key].numpy()
        path = directory / f"{key}.png"
        Image.fromarray((np.transpose(chw, (1, 2, 0)) * 255).round().astype(np.uint8)).save(path)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="the exported dataset directory (has meta/info.json)")
    parser.add_argument("--backend", choices=("torchcodec", "pyav"), default=None,
                        help="lerobot's video_backend (default: lerobot's own, torchcodec where it imports)")
    parser.add_argument("--every-row", action="store_true", help="decode every row, not 3 per episode")
    parser.add_argument("--save-frames", type=Path, metavar="DIR", help="write row 0 of each camera as a PNG")
    parser.add_argument("--repo-id", default="local/check", help="the repo_id to open it as (default local/check)")
    args = parser.parse_args(argv)
    if importlib.util.find_spec("lerobot") is None:
        print(f"error: lerobot is not importable from {sys.executable}; run this with lerobot's Python",
              file=sys.stderr)
        return 1
    if not (args.dataset / "meta" / "info.json").is_file():
        print(f"error: {args.dataset} has no meta/info.json", file=sys.stderr)
        return 1
    try:
        summary = check(args.dataset, args.backend, args.every_row, args.repo_id)
    except Exception as e:  # lerobot's own errors are what the user needs to see
        traceback.print_exc()
        print(f"FAILED: lerobot {lerobot_version()} could not load or read {args.dataset}: "
              f"{type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print_summary(summary)
    if args.save_frames:
        for path in save_frames(summary, args.save_frames):
            print(f"  wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
