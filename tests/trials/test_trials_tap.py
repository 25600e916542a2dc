"""RecordingTap: a no-op while recording is off; each channel written with its fields when on."""

from types import SimpleNamespace

from grasplook.config import RecordingSettings
from grasplook.teleop.control import TeleopEvent
from grasplook.trials.reader import read_recording
from grasplook.trials.tap import RecordingTap

IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def robot_state(t_s):
    return SimpleNamespace(received_s=t_s, timestamp_s=t_s, q_rad=(0.1,) * 6, qd_rad_s=(0.0,) * 6, robot_mode=7,
                           safety_mode=1, program_ready=True)


def test_disabled_tap_writes_nothing(tmp_path):
    tap = RecordingTap(RecordingSettings(enabled=False, directory=str(tmp_path)), "s", lambda q: (0.0,) * 6)
    tap.open({"robot_model": "ur5e"})
    tap.robot(robot_state(1.0))
    tap.event(1.0, {"event": "engage"})
    tap.close()
    assert tap.recorder is None and tap.status == {"recording": False} and list(tmp_path.iterdir()) == []


def test_channels_round_trip(tmp_path):
    tap = RecordingTap(RecordingSettings(directory=str(tmp_path)), "sess", lambda q: (0.3, 0.1, 0.2, 0.0, 3.1, 0.0))
    tap.open({"robot_model": "ur5e"})
    assert tap.status["recording"] is True
    tap.robot(robot_state(1.0))
    tap.teleop_event(TeleopEvent(1.1, "engage", "button"), IDENTITY)
    tap.target(1.2, (0.3, 0.1, 0.2), (0.0,) * 6)
    tap.teleop_event(TeleopEvent(1.3, "scale", "3"), None)
    tap.detections(1.4, [{"id": 1}])
    tap.close()
    rec = read_recording(tap.recorder.session_dir)
    (t_s, robot), = rec.channel("robot")
    assert t_s == 1.0 and robot["tcp_pose"] == [0.3, 0.1, 0.2, 0.0, 3.1, 0.0] and robot["robot_mode"] == 7
    assert robot["program_ready"] is True
    (_, target), = rec.channel("target")
    assert target["rotvec"] == [0.0, 0.0, 0.0] and target["engaged"] is True  # the rotation held at engage
    assert target["q_rad"] == [0.0] * 6  # the joint target sent (the LeRobot export's action)
    assert [e for _, e in rec.channel("events")] == [{"event": "engage", "reason": "button"},
                                                     {"event": "scale", "value": "3"}]
    assert rec.channel("detections")[0][1] == {"objects": [{"id": 1}]}


def test_camera_frames_go_to_the_video_child_and_read_back_with_the_session(tmp_path):
    import base64

    tap = RecordingTap(RecordingSettings(directory=str(tmp_path), flush_interval_s=0.2), "cams",
                       lambda q: (0.0,) * 6)
    tap.open({"robot_model": "ur5e"}, video=True)
    assert tap.video is not None and tap.status["video"]["recording"] is True
    tap.robot(robot_state(1.0))
    tap.video_frame("video/wrist", 1.01, b"\xff\xd8frame")
    tap.close()
    assert tap.status["video"]["frames"] == 1 and tap.status["video"]["dropped"] == 0
    rec = read_recording(tap.recorder.session_dir)
    assert rec.problems == [] and len(rec.channel("robot")) == 1
    ((t_s, frame),) = rec.channel("video/wrist")
    assert t_s == 1.01 and base64.b64decode(frame["data"]) == b"\xff\xd8frame" and frame["frame_id"] == "wrist"


def test_no_video_child_unless_a_camera_records(tmp_path):
    tap = RecordingTap(RecordingSettings(directory=str(tmp_path)), "nocams", lambda q: (0.0,) * 6)
    tap.open({"robot_model": "ur5e"})
    tap.video_frame("video/wrist", 1.0, b"\xff\xd8")  # ignored: nothing records video
    tap.close()
    assert tap.video is None and "video" not in tap.status
    assert [p.name for p in tap.recorder.session_dir.iterdir()] == ["nocams-0000.mcap"]
