"""An independent reader of LeRobot v3.0 datasets for the export tests: pyarrow for the parquet
files, PyAV for the videos, the layout as lerobot 0.4's LeRobotDatasetMetadata expects it
(lerobot/datasets/utils.py and lerobot_dataset.py at v0.4.4). No GraspLook code."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

INDEX_COLUMNS = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64",
                 "task_index": "int64"}


def info(root: Path) -> dict:
    return json.loads((root / "meta" / "info.json").read_text())


def check_layout(root: Path) -> dict:
    """The info.json keys, path templates and features lerobot reads; returns info."""
    doc = info(root)
    assert doc["codebase_version"] == "v3.0"
    assert isinstance(doc["fps"], int)
    assert doc["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert doc["video_path"] in (None, "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4")
    assert {"chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "total_episodes", "total_frames",
            "total_tasks", "robot_type", "splits", "features"} <= set(doc)
    assert doc["splits"] == {"train": f"0:{doc['total_episodes']}"}
    for name, dtype in INDEX_COLUMNS.items():
        assert doc["features"][name] == {"dtype": dtype, "shape": [1], "names": None}
    for name, feature in doc["features"].items():
        assert "/" not in name
        assert {"dtype", "shape", "names"} <= set(feature), name
        if feature["dtype"] == "video":
            assert name.startswith("observation.images.")
            assert feature["names"] == ["height", "width", "channels"] and feature["shape"][2] == 3
            vinfo = feature["info"]
            assert vinfo["video.pix_fmt"] == "yuv420p" and vinfo["video.fps"] == doc["fps"]
            assert (vinfo["video.height"], vinfo["video.width"]) == tuple(feature["shape"][:2])
        elif name not in INDEX_COLUMNS:
            assert feature["dtype"] == "float32" and len(feature["names"]) == feature["shape"][0]
    for path in ("meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet"):
        assert (root / path).is_file(), path
    return doc


def rows(root: Path) -> dict[str, np.ndarray]:
    """Every data file's columns, concatenated; vectors as (N, D)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [pq.read_table(p) for p in sorted((root / "data").glob("chunk-*/file-*.parquet"))]
    table = pa.concat_tables(tables)
    out = {}
    for name in table.column_names:
        column = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(column.type):
            out[name] = column.flatten().to_numpy().reshape(len(column), column.type.list_size)
        else:
            out[name] = column.to_numpy()
    return out


def episodes(root: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()


def tasks(root: Path) -> dict[int, str]:
    import pyarrow.parquet as pq

    table = pq.read_table(root / "meta" / "tasks.parquet")
    meta = json.loads(table.schema.metadata[b"pandas"])
    index_column = meta["index_columns"][0]  # pandas restores this as the index: the task text
    return dict(zip(table.column("task_index").to_pylist(), table.column(index_column).to_pylist()))


def decode(path: Path) -> list[tuple[float, np.ndarray]]:
    """(presentation time s, (H, W, 3) uint8 RGB) of every frame, in order."""
    import av

    with av.open(str(path)) as container:
        return [(float(frame.pts * frame.time_base), frame.to_ndarray(format="rgb24"))
                for frame in container.decode(video=0)]


def psnr_db(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)
