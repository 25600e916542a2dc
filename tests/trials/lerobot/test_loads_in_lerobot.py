"""`grasplook export lerobot` opened by lerobot itself: `LeRobotDataset(root=...)` (lerobot 0.4.4
when written), every row decoded (lerobot raises if a video frame is more than 1e-4 s from the
timestamp it asks for), the values compared with the recording, and scripts/check_lerobot_load.py's
checks (stats as lerobot computes them, validate_frame, delta_timestamps, policy features).

Skipped where lerobot is not importable, as in CI: lerobot pins torch and torchvision older than
the project's. docs/datasets.md, "Checking an export with lerobot itself", says how to run it.
"""

from __future__ import annotations

import functools
import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("lerobot.datasets.lerobot_dataset",
                    reason="lerobot is not installed (its torch/torchvision pins conflict with the project's); "
                           "see docs/datasets.md, 'Checking an export with lerobot itself'")

import torchvision.io  # noqa: E402  (lerobot brings torchvision)
from conftest import frame_level, record  # noqa: E402

from grasplook.trials.lerobot import layout  # noqa: E402
from grasplook.trials.lerobot.export import ExportOptions, export_lerobot  # noqa: E402
from tests import lerobot_reader as reader  # noqa: E402

FPS = 30
ROOT = Path(__file__).resolve().parents[3]
_spec = importlib.util.spec_from_file_location("check_lerobot_load", ROOT / "scripts" / "check_lerobot_load.py")
assert _spec is not None and _spec.loader is not None
checker = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(checker)

WORKING = {"torchcodec": importlib.util.find_spec("torchcodec") is not None,
           # lerobot 0.4's "pyav" backend is torchvision.io.VideoReader, gone from newer torchvision releases.
           "pyav": hasattr(torchvision.io, "VideoReader")}
WHY_NOT = {"torchcodec": "torchcodec is not installed",
           "pyav": "this torchvision has no io.VideoReader, which lerobot's video_backend='pyav' needs"}
BACKENDS = [pytest.param(name, marks=pytest.mark.skipif(not ok, reason=WHY_NOT[name])) for name, ok in WORKING.items()]


@pytest.fixture(scope="module")
def exported(session, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "ds"
    export_lerobot([session.session_dir], out, ExportOptions(fps=FPS))
    return session, out


@pytest.fixture(scope="module")
def two_sessions(session, tmp_path_factory):
    """A second session with another task: 4 episodes, 2 tasks, each camera's mp4 holding both sessions."""
    other = record(tmp_path_factory.mktemp("sessions-b"), session_id="sess-b", seed=1, note="place the tube")
    out = tmp_path_factory.mktemp("export2") / "ds"
    export_lerobot([session.session_dir, other.session_dir], out, ExportOptions(fps=FPS))
    return out


def _every_row(ds):
    for ep in range(ds.num_episodes):
        start, stop = ds.meta.episodes[ep]["dataset_from_index"], ds.meta.episodes[ep]["dataset_to_index"]
        yield from ((ep, i) for i in range(start, stop))


@pytest.mark.parametrize("backend", BACKENDS)
def test_lerobot_opens_the_export_and_its_checks_pass(exported, backend):
    session, out = exported
    summary = checker.check(out, backend, every_row=True)
    info = reader.info(out)
    assert summary["episodes"] == info["total_episodes"] == 2
    assert summary["frames"] == info["total_frames"] == sum(summary["episode_lengths"])
    assert summary["fps"] == FPS and summary["robot_type"] == "ur3_robotiq_2f85"
    assert summary["tasks"] == ["pick the tube"]
    assert summary["features"].keys() == info["features"].keys()
    cameras = [f"observation.images.{c}" for c in sorted(session.frames)]
    assert summary["policy_features"] == {
        "observation.state": ("STATE", (7,)), "action": ("ACTION", (7,)),
        **{key: ("VISUAL", (3, 48, 64)) for key in cameras}}  # the teleop.* extras are no policy input


def _assert_items_are_the_rows_and_the_nearest_recorded_frames(session, out, backend) -> None:
    ds = checker.open_dataset(out, backend)
    data = reader.rows(out)
    vectors = [name for name, f in ds.features.items() if f["dtype"] == "float32" and name != "timestamp"]
    for ep, i in _every_row(ds):
        item = ds[i]
        for name in vectors:
            np.testing.assert_array_equal(item[name].numpy(), data[name][i], err_msg=f"{name}, row {i}")
        assert item["task"] == "pick the tube"
        start_s = session.trials[ep][0]
        k = i - ds.meta.episodes[ep]["dataset_from_index"]
        for camera, captures in session.frames.items():
            ordinal = int(np.argmin(np.abs(np.array(captures) - (start_s + k / FPS))))
            level = float(item[f"observation.images.{camera}"].mean()) * 255
            assert abs(level - frame_level(ordinal)) < 4, (camera, i)  # levels 8 apart


@pytest.mark.parametrize("backend", BACKENDS)
def test_items_are_the_exported_rows_and_the_nearest_recorded_frames(exported, backend):
    _assert_items_are_the_rows_and_the_nearest_recorded_frames(*exported, backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_files_rolled_over_at_an_episode_and_av1_video(session, tmp_path, monkeypatch, backend):
    with monkeypatch.context() as patch:  # every episode past the size limits: file-001 for the second
        patch.setattr(layout, "VIDEO_FILES_SIZE_IN_MB", 1e-6)
        patch.setattr(layout, "DataFiles", functools.partial(layout.DataFiles, max_file_mb=1e-6))
        export_lerobot([session.session_dir], tmp_path / "roll", ExportOptions(fps=FPS))
    assert (tmp_path / "roll" / "data" / "chunk-000" / "file-001.parquet").is_file()
    assert (tmp_path / "roll" / "videos" / "observation.images.wrist" / "chunk-000" / "file-001.mp4").is_file()
    checker.check(tmp_path / "roll", backend, every_row=True)
    _assert_items_are_the_rows_and_the_nearest_recorded_frames(session, tmp_path / "roll", backend)
    export_lerobot([session.session_dir], tmp_path / "av1", ExportOptions(fps=FPS, vcodec="av1"))
    checker.check(tmp_path / "av1", backend, every_row=True)
    _assert_items_are_the_rows_and_the_nearest_recorded_frames(session, tmp_path / "av1", backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_sessions_and_two_tasks(two_sessions, backend):
    summary = checker.check(two_sessions, backend, every_row=True)
    assert summary["episodes"] == 4 and summary["tasks"] == ["pick the tube", "place the tube"]
    ds = checker.open_dataset(two_sessions, backend)
    assert [ds[ds.meta.episodes[ep]["dataset_from_index"]]["task"] for ep in range(4)] == \
        ["pick the tube", "pick the tube", "place the tube", "place the tube"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_export_without_cameras_or_with_one_episode_per_session(session, tmp_path, backend):
    export_lerobot([session.session_dir], tmp_path / "none", ExportOptions(fps=FPS, cameras=(), episodes="engaged"))
    summary = checker.check(tmp_path / "none", backend, every_row=True)
    assert summary["cameras"] == {} and summary["episodes"] == 2
    export_lerobot([session.session_dir], tmp_path / "one", ExportOptions(fps=FPS, episodes="session", task="demo"))
    summary = checker.check(tmp_path / "one", backend)
    assert summary["episodes"] == 1 and summary["tasks"] == ["demo"]


def test_the_script_prints_a_summary_and_exits_1_when_lerobot_cannot_read_a_frame(exported, tmp_path, capsys):
    available = [name for name, ok in WORKING.items() if ok]
    if not available:
        pytest.skip("no lerobot video backend works here: " + "; ".join(WHY_NOT.values()))
    _, out = exported
    assert checker.main([str(out), "--backend", available[0]]) == 0
    printed = capsys.readouterr().out
    assert "2 episodes" in printed and "observation.images.wrist: row 0 decodes to (3, 48, 64)" in printed

    import pyarrow as pa
    import pyarrow.parquet as pq

    broken = tmp_path / "broken"
    shutil.copytree(out, broken)
    path = broken / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(path)
    column = "videos/observation.images.wrist/from_timestamp"
    shifted = pa.array(np.asarray(table.column(column)) + 0.5 / FPS, type=table.schema.field(column).type)
    pq.write_table(table.set_column(table.schema.get_field_index(column), column, shifted), path)
    assert checker.main([str(broken), "--backend", available[0]]) == 1
    assert "FrameTimestampError" in capsys.readouterr().err  # half a frame off: past lerobot's 1e-4 s
