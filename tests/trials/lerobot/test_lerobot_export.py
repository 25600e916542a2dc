"""`grasplook export lerobot` on recorded sessions: the dataset read back with pyarrow and PyAV
(tests/lerobot_reader.py) and checked against the recording; bad input refused cleanly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import frame_level, record

from grasplook.cli import main
from grasplook.trials.lerobot import export as export_module
from grasplook.trials.lerobot.export import ExportOptions, export_lerobot
from grasplook.trials.reader import read_recording
from tests import lerobot_reader as reader

FPS = 30


@pytest.fixture(scope="module")
def exported(session, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "ds"
    summary = export_lerobot([session.session_dir], out, ExportOptions(fps=FPS))
    return session, out, summary


def test_layout_index_columns_and_episode_ranges(exported):
    session, out, summary = exported
    info = reader.check_layout(out)
    data = reader.rows(out)
    episodes = reader.episodes(out)
    n = len(data["index"])
    assert info["total_frames"] == n == summary.frames and info["total_episodes"] == len(episodes) == 2
    assert info["robot_type"] == "ur3_robotiq_2f85"
    np.testing.assert_array_equal(data["index"], np.arange(n))
    assert data["timestamp"].dtype == np.float32
    np.testing.assert_array_equal(data["timestamp"], (data["frame_index"] / FPS).astype(np.float32))
    start = 0
    for k, ep in enumerate(episodes):
        assert ep["episode_index"] == k and ep["dataset_from_index"] == start
        assert ep["dataset_to_index"] == start + ep["length"]
        rows = slice(start, ep["dataset_to_index"])
        np.testing.assert_array_equal(data["episode_index"][rows], k)
        np.testing.assert_array_equal(data["frame_index"][rows], np.arange(ep["length"]))
        start = ep["dataset_to_index"]
    assert start == n
    (a, b, _), _ = session.trials
    assert episodes[0]["length"] == int((b - a) * FPS + 1e-9) + 1  # trial_start … trial_stop on the grid
    assert [ep["grasplook/outcome"] for ep in episodes] == ["success", "fail"]
    assert [ep["grasplook/success"] for ep in episodes] == [True, False]
    assert reader.tasks(out) == {0: "pick the tube"} and {ep["tasks"][0] for ep in episodes} == {"pick the tube"}


def test_state_and_action_are_the_recorded_values_at_the_grid_times(exported):
    session, out, _ = exported
    data, episodes = reader.rows(out), reader.episodes(out)
    rec = read_recording(session.session_dir)
    robot_t = np.array([t for t, _ in rec.channel("robot")])
    robot_q = np.array([m["q_rad"] for _, m in rec.channel("robot")], dtype=np.float32)
    target_t = np.array([t for t, _ in rec.channel("target")])
    target_q = np.array([m["q_rad"] for _, m in rec.channel("target")], dtype=np.float32)
    for ep, (start_s, _stop, _) in zip(episodes, session.trials):
        rows = slice(ep["dataset_from_index"], ep["dataset_to_index"])
        grid = start_s + np.arange(ep["length"]) / FPS
        newest = np.searchsorted(robot_t, grid, side="right") - 1
        np.testing.assert_array_equal(data["observation.state"][rows, :6], robot_q[newest])
        engaged = (grid >= start_s + 0.1) & (grid < _stop - 0.1)
        sent = np.searchsorted(target_t, grid, side="right") - 1
        fresh = engaged & (sent >= 0) & (target_t[np.clip(sent, 0, None)] >= start_s + 0.1)  # sent since engage
        action = data["action"][rows, :6]
        assert fresh.sum() > 0.9 * engaged.sum()
        np.testing.assert_array_equal(action[fresh], target_q[sent[fresh]])
        np.testing.assert_array_equal(action[~fresh], robot_q[newest[~fresh]])  # holding: where it is
        np.testing.assert_array_equal(data["teleop.flags"][rows, 0], engaged.astype(np.float32))
        grip = data["observation.state"][rows, 6]
        assert set(np.unique(grip)) <= {0.0, np.float32(0.8)} and grip[-1] == np.float32(0.8)


def test_each_video_has_one_frame_per_row_showing_the_nearest_recorded_frame(exported):
    session, out, _ = exported
    info, episodes = reader.info(out), reader.episodes(out)
    for camera, captures in session.frames.items():
        key = f"observation.images.{camera}"
        frames = reader.decode(out / info["video_path"].format(video_key=key, chunk_index=0, file_index=0))
        assert len(frames) == info["total_frames"]
        captures = np.array(captures)
        for ep, (start_s, _, _) in zip(episodes, session.trials):
            from_s = ep[f"videos/{key}/from_timestamp"]
            assert ep[f"videos/{key}/to_timestamp"] == pytest.approx(from_s + ep["length"] / FPS)
            for k in range(ep["length"]):
                pts_s, rgb = frames[ep["dataset_from_index"] + k]
                assert abs(pts_s - (from_s + k / FPS)) < 1e-4  # lerobot's tolerance
                ordinal = int(np.argmin(np.abs(captures - (start_s + k / FPS))))
                assert abs(float(rgb.mean()) - frame_level(ordinal)) < 4, (camera, k)  # levels 8 apart


def test_stats_match_the_columns(exported):
    _, out, _ = exported
    data = reader.rows(out)
    stats = json.loads((out / "meta" / "stats.json").read_text())
    for name in ("observation.state", "action", "teleop.force", "index", "timestamp"):
        values = data[name].reshape(len(data[name]), -1).astype(np.float64)
        np.testing.assert_allclose(stats[name]["min"], values.min(axis=0), rtol=1e-6)
        np.testing.assert_allclose(stats[name]["max"], values.max(axis=0), rtol=1e-6)
        np.testing.assert_allclose(stats[name]["mean"], values.mean(axis=0), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(stats[name]["std"], values.std(axis=0), rtol=1e-5, atol=1e-9)
        assert stats[name]["count"] == [len(values)]
    image = stats["observation.images.wrist"]
    assert np.array(image["mean"]).shape == (3, 1, 1) and 0.0 <= np.min(image["min"]) <= np.max(image["max"]) <= 1.0
    (ep0, ep1) = reader.episodes(out)
    assert ep0["stats/action/count"] == [ep0["length"]] and ep1["stats/action/count"] == [ep1["length"]]


def test_successful_only_leaves_the_failed_trial_out(session, tmp_path):
    summary = export_lerobot([session.session_dir], tmp_path / "ds", ExportOptions(successful_only=True))
    assert summary.episodes == 1 and any("outcome fail (--successful-only)" in n for n in summary.skipped)
    assert [ep["grasplook/outcome"] for ep in reader.episodes(tmp_path / "ds")] == ["success"]


def test_engaged_and_session_episodes(session, tmp_path):
    engaged = export_lerobot([session.session_dir], tmp_path / "e", ExportOptions(episodes="engaged", cameras=()))
    assert engaged.episodes == 2 and reader.info(tmp_path / "e")["video_path"] is None
    data = reader.rows(tmp_path / "e")
    last_rows = [ep["dataset_to_index"] - 1 for ep in reader.episodes(tmp_path / "e")]
    np.testing.assert_array_equal(np.delete(data["teleop.flags"][:, 0], last_rows), 1.0)  # the last: released
    np.testing.assert_array_equal(data["teleop.flags"][last_rows, 0], 0.0)
    whole = export_lerobot([session.session_dir], tmp_path / "s", ExportOptions(episodes="session", task="demo"))
    assert whole.episodes == 1 and reader.tasks(tmp_path / "s") == {0: "demo"}


# --- bad input: a message, an exit status, nothing named --out left behind ----------------------

def _cli(capsys, *args) -> tuple[int, str]:
    status = main(["export", "lerobot", *map(str, args), "--quiet"])
    captured = capsys.readouterr()
    return status, captured.out + captured.err


def test_no_trials_under_episodes_trials(tmp_path, capsys):
    rec = record(tmp_path / "sessions", trials=(), cameras=())
    status, text = _cli(capsys, rec.session_dir, "--out", tmp_path / "ds")
    assert status == 1 and "nothing to export: no finished trial" in text and "--episodes trials" in text
    assert not (tmp_path / "ds").exists()


def test_existing_out_is_refused_and_left_alone(session, tmp_path, capsys):
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "mine.txt").write_text("keep")
    status, text = _cli(capsys, session.session_dir, "--out", tmp_path / "ds")
    assert status == 1 and "exists already" in text
    assert [p.name for p in (tmp_path / "ds").iterdir()] == ["mine.txt"]


def test_truncated_recording_is_refused_unless_allowed(tmp_path, capsys):
    rec = record(tmp_path / "sessions", session_id="cut")
    (part,) = rec.files
    data = part.read_bytes()
    part.write_bytes(data[: int(len(data) * 0.6)])  # a daemon killed mid-write
    status, text = _cli(capsys, rec.session_dir, "--out", tmp_path / "ds")
    assert status == 1 and "cut off at byte" in text and "--allow-truncated" in text
    assert not (tmp_path / "ds").exists()
    status, text = _cli(capsys, rec.session_dir, "--out", tmp_path / "ds", "--allow-truncated")
    assert status == 0, text
    assert "trial cut-t002 skipped: it has no trial_stop" in text
    assert reader.info(tmp_path / "ds")["total_episodes"] == 1


def test_a_camera_missing_half_the_session(tmp_path, capsys):
    rec = record(tmp_path / "sessions", camera_missing=(1.0, 4.5), session_id="halfcam")
    status, text = _cli(capsys, rec.session_dir, "--out", tmp_path / "ds")
    assert status == 1 and not (tmp_path / "ds").exists()
    assert "camera 'wrist'" in text and "--max-gap-ms is 100" in text and "into the session" in text
    status, text = _cli(capsys, rec.session_dir, "--out", tmp_path / "ds", "--on-gap", "split")
    assert status == 0, text
    (ep,) = reader.episodes(tmp_path / "ds")  # trial 1 up to the gap; trial 2 has no wrist frames at all
    assert ep["grasplook/trial_id"] == "halfcam-t001" and ep["length"] == int((1.0 - 0.5) * FPS) + 1
    status, _ = _cli(capsys, rec.session_dir, "--out", tmp_path / "iso", "--cameras", "isometric")
    assert status == 0 and reader.info(tmp_path / "iso")["total_episodes"] == 2


def test_a_failure_while_writing_leaves_nothing_behind(session, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(export_module.DatasetWriter, "finish", broken)
    with pytest.raises(OSError):
        export_lerobot([session.session_dir], tmp_path / "ds", ExportOptions())
    assert list(tmp_path.iterdir()) == []


def test_usage_errors(session, tmp_path, capsys):
    status, text = _cli(capsys, session.session_dir, "--out", tmp_path / "ds", "--max-gap-ms", "10")
    assert status == 2 and "below one grid step" in text
    status, text = _cli(capsys, tmp_path / "nope", "--out", tmp_path / "ds")
    assert status == 2 and "no such file" in text
    assert main(["export", "--out", str(tmp_path / "w.pt")]) == 2  # the model export still wants --checkpoint
    assert "needs --checkpoint" in capsys.readouterr().err
