"""VideoRecorderProcess: camera frames recorded by a child process, read back with the session."""

import base64
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from grasplook.trials.lerobot.streams import iter_jpegs
from grasplook.trials.reader import read_recording, session_groups
from grasplook.trials.recorder import SessionRecorder
from grasplook.trials.video_frames import pack_frame, unpack_frame
from grasplook.trials.video_recorder import VideoRecorderProcess


def jpeg(i: int, size: int = 2000) -> bytes:
    return b"\xff\xd8" + bytes([i % 256]) * size + b"\xff\xd9"


def recorder(tmp_path, session_id="s", **kwargs) -> VideoRecorderProcess:
    return VideoRecorderProcess(tmp_path, session_id, flush_interval_s=0.2, fsync=False, **kwargs)


def wait_for(predicate, timeout_s=15.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def summary_count(path) -> int:
    with open(path, "rb") as f:
        return make_reader(f).get_summary().statistics.message_count


def test_the_pipe_message_round_trips():
    assert unpack_frame(pack_frame("video/wrist", 12.5, b"\xff\xd8abc")) == ("video/wrist", 12.5, b"\xff\xd8abc")
    with pytest.raises(ValueError):
        unpack_frame(b"\x00" * 4)


def test_frames_read_back_with_channel_time_and_bytes(tmp_path):
    rec = recorder(tmp_path)
    for i in range(30):
        rec.write("video/wrist", 10.0 + i / 30, jpeg(i))
        rec.write("video/isometric", 10.01 + i / 30, jpeg(100 + i, 500))
    status = rec.close()
    assert status.frames == status.sent == 60 and status.dropped == 0 and status.error is None
    assert status.files == 1 and not status.recording and status.path is None
    (part,) = sorted(rec.session_dir.glob("*.mcap"))
    assert part.name == "s-video-0000.mcap"
    assert summary_count(part) == 60  # finished: summary and footer written
    recording = read_recording(rec.session_dir)
    assert recording.problems == [] and recording.metadata["series"] == "video"
    wrist = recording.channel("video/wrist")
    assert [t for t, _ in wrist] == pytest.approx([10.0 + i / 30 for i in range(30)], abs=1e-9)
    t_s, message = wrist[7]
    assert message["format"] == "jpeg" and message["frame_id"] == "wrist"
    assert message["timestamp"]["sec"] + message["timestamp"]["nsec"] * 1e-9 == pytest.approx(t_s, abs=1e-6)
    assert base64.b64decode(message["data"]) == jpeg(7)
    assert base64.b64decode(recording.channel("video/isometric")[3][1]["data"]) == jpeg(103, 500)


def test_camera_parts_read_back_with_the_daemons_parts(tmp_path):
    main = SessionRecorder(tmp_path, session_id="sess", flush_interval_s=0.2, fsync=False,
                           metadata={"robot_model": "ur3"})
    video = recorder(tmp_path, "sess")
    main.extra_bytes = video.bytes_written
    for i in range(60):
        t_s = 5.0 + i * 0.01
        main.write("robot", t_s, {"q_rad": [i] * 6})
        if i % 3 == 0:
            video.write("video/wrist", t_s + 0.001, jpeg(i))
    video.close()
    main.close()
    (group,) = session_groups(tmp_path)
    assert [p.name for p in group] == ["sess-0000.mcap", "sess-video-0000.mcap"]  # the daemon's part first
    recording = read_recording(main.session_dir)
    assert recording.problems == [] and recording.metadata["robot_model"] == "ur3"  # the daemon's metadata
    assert len(recording.channel("robot")) == 60
    frames = recording.channel("video/wrist")
    assert [t for t, _ in frames] == pytest.approx([5.001 + i * 0.03 for i in range(20)])
    # the LeRobot export's reader finds them too, each camera's frames in time order
    assert [data for _, _, data in iter_jpegs(group, {"wrist"})] == [jpeg(i) for i in range(0, 60, 3)]


def test_a_dead_child_drops_and_counts_frames_without_blocking(tmp_path):
    rec = recorder(tmp_path)
    rec.write("video/wrist", 1.0, jpeg(0))
    wait_for(lambda: rec.status.frames == 1)
    os.kill(rec.status.pid, signal.SIGKILL)
    wait_for(lambda: rec.status.error is not None)
    assert not rec.status.recording and "exited" in rec.status.error
    slowest_s = 0.0
    for i in range(20):
        started = time.perf_counter()
        rec.write("video/wrist", 2.0 + i, jpeg(i, 50_000))
        slowest_s = max(slowest_s, time.perf_counter() - started)
    wait_for(lambda: rec.status.dropped == 20)
    assert slowest_s < 0.05
    status = rec.close()
    assert status.dropped == 20 and status.frames == 1
    # the killed child's part is cut off, and readable up to its last flush
    recording = read_recording(rec.session_dir)
    assert len(recording.channel("video/wrist")) == 1 and recording.problems


def test_a_stalled_child_fills_the_queue_then_frames_are_dropped(tmp_path):
    rec = recorder(tmp_path, max_queued_bytes=200_000)
    rec.write("video/wrist", 0.5, jpeg(0))
    wait_for(lambda: rec.status.frames == 1)
    os.kill(rec.status.pid, signal.SIGSTOP)  # a child (or disk) that stops keeping up
    try:
        slowest_s = 0.0
        for i in range(80):  # 4 MB: more than the pipe and the queue hold
            started = time.perf_counter()
            rec.write("video/wrist", 1.0 + i * 0.01, jpeg(i, 50_000))
            slowest_s = max(slowest_s, time.perf_counter() - started)
        assert slowest_s < 0.05
        assert rec.status.dropped > 0 and rec.status.recording
    finally:
        os.kill(rec.status.pid, signal.SIGCONT)
    status = rec.close()
    assert status.error is None and status.frames == status.sent == 81 - status.dropped
    assert len(read_recording(rec.session_dir).channel("video/wrist")) == status.frames


def test_sigterm_to_the_child_finishes_its_file(tmp_path):
    rec = recorder(tmp_path)
    for i in range(10):
        rec.write("video/wrist", 1.0 + i * 0.1, jpeg(i))
    wait_for(lambda: rec.status.frames == 10)
    os.kill(rec.status.pid, signal.SIGTERM)
    wait_for(lambda: rec._process.exitcode is not None)
    (part,) = rec.session_dir.glob("*.mcap")
    assert summary_count(part) == 10
    assert rec.close().error is None


_DAEMON = textwrap.dedent("""
    import os, sys, time
    from grasplook.trials.video_recorder import VideoRecorderProcess

    if __name__ == "__main__":
        rec = VideoRecorderProcess(sys.argv[1], "killed", flush_interval_s=0.2, fsync=False)
        for i in range(15):
            rec.write("video/wrist", 1.0 + i * 0.1, b"\\xff\\xd8" + bytes([i]) * 1000)
        while rec.status.frames < 15:
            time.sleep(0.02)
        print(rec.status.pid, flush=True)
        os.kill(os.getpid(), 9)
""")


def test_a_killed_daemon_leaves_the_child_to_finish_its_file(tmp_path):
    script = tmp_path / "daemon.py"
    script.write_text(_DAEMON)
    root = str(Path(__file__).resolve().parents[2])  # this checkout's grasplook, in the subprocess too
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True, text=True,
                         timeout=60, env=env)
    assert run.returncode == -signal.SIGKILL, run.stderr
    child = int(run.stdout.split()[0])

    def gone() -> bool:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return True
        return False

    wait_for(gone)  # it saw the pipe close
    (part,) = (tmp_path / "killed").glob("*.mcap")
    assert summary_count(part) == 15


def test_a_directory_it_cannot_create_shows_in_status(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    rec = recorder(blocker)
    try:
        assert rec.status.pid is None  # no child until the first frame
        rec.write("video/wrist", 1.0, jpeg(0))
        wait_for(lambda: rec.status.error is not None)
        assert "cannot create" in rec.status.error and not rec.status.recording
        wait_for(lambda: rec.status.dropped == 1)  # the frame the child never wrote
        rec.write("video/wrist", 2.0, jpeg(1))
        wait_for(lambda: rec.status.dropped == 2)
    finally:
        status = rec.close()
    assert status.dropped == 2 and status.frames == 0


def test_closing_before_any_frame_starts_no_child(tmp_path):
    rec = recorder(tmp_path)
    status = rec.close()
    assert status.pid is None and status.error is None and status.files == 0
    assert not (tmp_path / "s").exists()


def test_a_channel_in_two_series_is_merged_by_time(tmp_path):
    # e.g. a session whose first frames went into the daemon's parts: one channel, two series
    with SessionRecorder(tmp_path, session_id="m", fsync=False) as main, \
            SessionRecorder(tmp_path, session_id="m", fsync=False, series="video") as video:
        for i in range(10):
            (main if i % 2 else video).write("events", 1.0 + i, {"event": "tick", "i": i})
    assert sorted(p.name for p in main.session_dir.iterdir()) == ["m-0000.mcap", "m-video-0000.mcap"]
    recording = read_recording(main.session_dir)
    assert [m["i"] for _, m in recording.channel("events")] == list(range(10))
    assert "series" not in recording.metadata  # the daemon's part comes first
