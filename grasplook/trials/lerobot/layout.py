"""The files of a LeRobot v3.0 dataset and what is in them, as lerobot 0.4's
``LeRobotDatasetMetadata`` and ``LeRobotDataset`` read them (lerobot/datasets/utils.py,
lerobot_dataset.py at v0.4.4; unchanged in the v3.0 layout through 0.6)::

    meta/info.json                                  codebase_version "v3.0", fps, features, totals, path templates
    meta/stats.json                                 {feature: {min, max, mean, std, count, q01 … q99}}
    meta/tasks.parquet                              one row per task: index "task" (the text), task_index
    meta/episodes/chunk-000/file-000.parquet        one row per episode: ranges, tasks, video segments, stats
    data/chunk-000/file-000.parquet                 one row per frame: the features and the five index columns
    videos/observation.images.<camera>/chunk-000/file-000.mp4

Files roll over (file-001, …; 1000 files per chunk) at episode boundaries once one reaches
``data_files_size_in_mb`` / ``video_files_size_in_mb``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE + ".parquet"
TASKS_PATH = "meta/tasks.parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
ROBOT_TYPE = "{model}_robotiq_2f85"


def info_json(*, fps: int, features: dict, total_episodes: int, total_frames: int, total_tasks: int,
              robot_type: str, has_videos: bool) -> dict:
    """meta/info.json, keys in the order lerobot's ``create_empty_dataset_info`` writes them."""
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": total_episodes,
        "total_frames": total_frames,
        "total_tasks": total_tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": int(fps),
        "splits": {"train": f"0:{total_episodes}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if has_videos else None,
        "features": features,
    }


def write_json(path: Path, document: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=4, ensure_ascii=False) + "\n")


def write_tasks(root: Path, tasks: list[str]) -> None:
    """meta/tasks.parquet as pandas writes ``DataFrame({"task_index": ...}, index=tasks)`` with the
    index named "task": lerobot reads it with ``pd.read_parquet`` and looks tasks up by index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    schema = pa.schema([("task_index", pa.int64()), ("task", pa.string())],
                       metadata={b"pandas": json.dumps(pandas_meta).encode()})
    table = pa.Table.from_pydict({"task_index": list(range(len(tasks))), "task": list(tasks)}, schema=schema)
    path = root / TASKS_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


def data_schema(vector_widths: dict[str, int]):
    """The data files' arrow schema: each vector a fixed-size list of float32 (datasets'
    ``Sequence(length=D)``), then lerobot's index columns."""
    import pyarrow as pa

    fields = [(name, pa.list_(pa.float32(), width)) for name, width in vector_widths.items()]
    fields += [("timestamp", pa.float32()), ("frame_index", pa.int64()), ("episode_index", pa.int64()),
               ("index", pa.int64()), ("task_index", pa.int64())]
    return pa.schema(fields)


def episode_table(vectors: dict[str, np.ndarray], index_columns: dict[str, np.ndarray], schema):
    """One episode's rows as an arrow table of ``schema``."""
    import pyarrow as pa

    arrays = []
    for field in schema:
        if field.name in vectors:
            values = np.ascontiguousarray(vectors[field.name], dtype=np.float32)
            arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1]))
        else:
            arrays.append(pa.array(index_columns[field.name], type=field.type))
    return pa.Table.from_arrays(arrays, schema=schema)


class DataFiles:
    """data/chunk-*/file-*.parquet, written one episode (one row group) at a time."""

    def __init__(self, root: Path, schema, max_file_mb: float = DATA_FILES_SIZE_IN_MB) -> None:
        self.root = root
        self.schema = schema
        self.max_bytes = max_file_mb * 1e6
        self.chunk_index = 0
        self.file_index = 0
        self._writer: Any = None
        self._path: Path | None = None

    def write(self, table) -> tuple[int, int]:
        """Append one episode; returns its (chunk_index, file_index)."""
        import pyarrow.parquet as pq

        if self._writer is None:
            self._path = self.root / DATA_PATH.format(chunk_index=self.chunk_index, file_index=self.file_index)
            self._path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(self._path, self.schema, compression="snappy", use_dictionary=True)
        self._writer.write_table(table)
        where = (self.chunk_index, self.file_index)
        assert self._path is not None
        if self._path.stat().st_size >= self.max_bytes:
            self.close()
            self.file_index += 1
            if self.file_index >= CHUNKS_SIZE:
                self.chunk_index, self.file_index = self.chunk_index + 1, 0
        return where

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def write_episodes(root: Path, rows: list[dict]) -> None:
    """meta/episodes/chunk-000/file-000.parquet: one row per episode (the columns: export.py)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: dict[str, list] = {}
    for row in rows:
        for key in row:
            columns.setdefault(key, [])
    for row in rows:
        for key, values in columns.items():
            values.append(row.get(key))
    path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pydict(columns), path, compression="snappy")
