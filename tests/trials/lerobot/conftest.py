"""Small recorded sessions for the LeRobot export tests, written through SessionRecorder.

``record(...)`` writes a session with known streams: robot state at 125 Hz (q_rad[0] is the
time since the start, so a row's value says which sample it took), joint targets while
engaged (q_rad[0] = the time + 10), gripper changes, haptic packets at 100 Hz with their
force replies, trial and engage events, and cameras whose frame k is a flat grey of level
``16 + 8 * (k % 28)`` (which frame a video row shows is readable from its pixels).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from grasplook.trials.recorder import SessionRecorder
from grasplook.video.worker import compressed_image

T0 = 1000.0
ROBOT_HZ = 125.0
HAPTIC_HZ = 100.0
SIZE = (64, 48)  # camera width, height px


def frame_level(k: int) -> int:
    return 16 + 8 * (k % 28)


def jpeg(level: int) -> bytes:
    ok, data = cv2.imencode(".jpg", np.full((SIZE[1], SIZE[0], 3), level, np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return data.tobytes()


@dataclasses.dataclass
class Recorded:
    session_dir: Path
    files: list[Path]
    trials: list[tuple[float, float, str]]   # (start, stop, outcome)
    frames: dict[str, list[float]]           # camera → capture times


def record(directory: Path, *, duration_s: float = 4.0, trials=((0.5, 1.7, "success"), (2.0, 3.5, "fail")),
           cameras=("wrist", "isometric"), camera_hz: float = 30.0, camera_jitter_s: float = 0.004,
           camera_missing: tuple[float, float] | None = None, session_id: str = "sess-a",
           seed: int = 0, note: str = "pick the tube") -> Recorded:
    """A session of ``duration_s``; ``camera_missing`` (from, to) s: the first camera records no frames then;
    ``note``: every trial's note (the episodes' task text)."""
    rng = np.random.default_rng(seed)
    rec = SessionRecorder(directory, session_id=session_id, queue_max=10**8, fsync=False,
                          metadata={"robot_model": "ur3"})
    events: list[tuple[float, dict]] = []
    for k, (a, b, outcome) in enumerate(trials):
        trial_id = f"{session_id}-t{k + 1:03d}"
        events.append((T0 + a, {"event": "trial_start", "trial_id": trial_id, "participant": "P01", "mode": "vr",
                                "attempt": k + 1, "note": note}))
        events.append((T0 + a + 0.1, {"event": "engage", "reason": "udp"}))
        events.append((T0 + b - 0.1, {"event": "disengage", "reason": "released"}))
        events.append((T0 + b, {"event": "trial_stop", "trial_id": trial_id, "outcome": outcome}))
    messages: list[tuple[float, str, dict]] = [(t, "events", e) for t, e in events]

    def engaged(t: float) -> bool:
        return any(T0 + a + 0.1 <= t < T0 + b - 0.1 for a, b, _ in trials)

    for i in range(int(duration_s * ROBOT_HZ) + 1):
        t = T0 + i / ROBOT_HZ + rng.uniform(0, 0.001)
        u = t - T0
        q = [u, -1.0 + 0.1 * u, 1.5, -0.5, 0.2 * u, 0.0]
        messages.append((t, "robot", {"q_rad": q, "tcp_pose": [0.3 + 0.01 * u, 0.1, 0.2, 0.0, 3.1, 0.0],
                                      "qd_rad_s": [0.0] * 6, "robot_mode": 7, "safety_mode": 1}))
        if engaged(t):
            messages.append((t + 0.0005, "target", {"position_m": [0.3, 0.1, 0.2], "rotvec": [0.0, 3.1, 0.0],
                                                    "q_rad": [u + 10.0, *q[1:]], "engaged": True}))
    for i in range(int(duration_s * HAPTIC_HZ) + 1):
        t = T0 + i / HAPTIC_HZ + 0.0003
        on = engaged(t)
        messages.append((t, "haptic", {"seq": i, "t": t, "position_m": [0.01 * (t - T0), 0.0, 0.0], "gripper": 0.5,
                                       "buttons": 1 if on else 0, "force_n": [0.1 * (t - T0), 0.0, -1.0],
                                       "gripper_force_n": 0.5, "engaged": on, "following": on}))
    for a, _b, _ in trials:
        messages.append((T0 + a + 0.6, "gripper", {"command": 1.0, "position": 0.0, "connected": True}))
        messages.append((T0 + a + 0.8, "gripper", {"command": 1.0, "position": 0.8, "connected": True}))
    messages.append((T0, "gripper", {"command": 0.0, "position": 0.0, "connected": True}))
    frames: dict[str, list[float]] = {}
    for c, camera in enumerate(cameras):
        frames[camera] = []
        for k in range(int(duration_s * camera_hz) + 1):
            t = T0 + k / camera_hz + rng.uniform(-camera_jitter_s, camera_jitter_s) + 0.002 * c
            if c == 0 and camera_missing is not None and camera_missing[0] <= t - T0 < camera_missing[1]:
                continue
            frames[camera].append(t)
    for camera, times in frames.items():
        for k, t in enumerate(times):
            messages.append((t, f"video/{camera}", compressed_image(camera, t, jpeg(frame_level(k)))))
    messages.sort(key=lambda m: m[0])
    for t, channel, message in messages:
        rec.write(channel, t, message)
    rec.close()
    return Recorded(rec.session_dir, list(rec.files), [(T0 + a, T0 + b, o) for a, b, o in trials], frames)


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Recorded:
    return record(tmp_path_factory.mktemp("sessions"))
