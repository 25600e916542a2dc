"""Export speed of `grasplook export lerobot`: minutes of recording exported per minute.

Writes a synthetic session through SessionRecorder (robot state at 125 Hz, joint targets and
haptic packets at 500 Hz while engaged, two cameras at 30 fps of --width × --height JPEGs with
a moving pattern, one trial per 20 s), then times ``export_lerobot`` on it (H.264, 30 fps).

    nice -n 19 .venv/bin/python bench/bench_lerobot_export.py [--minutes 1] [--width 640 --height 480]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from grasplook.trials.lerobot.export import ExportOptions, export_lerobot
from grasplook.trials.recorder import SessionRecorder
from grasplook.video.worker import compressed_image


def write_session(directory: Path, seconds: float, width: int, height: int) -> Path:
    rec = SessionRecorder(directory, session_id="bench", queue_max=10**9, fsync=False, metadata={"robot_model": "ur3"})
    base = np.zeros((height, width, 3), np.uint8)
    cv2.putText(base, "GraspLook", (width // 8, height // 2), cv2.FONT_HERSHEY_SIMPLEX, width / 320, (200, 220, 90), 3)
    t0 = 1000.0
    for k in range(int(seconds / 20)):
        start = t0 + 20 * k + 1
        rec.write("events", start, {"event": "trial_start", "trial_id": f"bench-t{k:03d}", "attempt": 1})
        rec.write("events", start + 0.5, {"event": "engage"})
        rec.write("events", start + 17.5, {"event": "disengage"})
        rec.write("events", start + 18, {"event": "trial_stop", "trial_id": f"bench-t{k:03d}", "outcome": "success"})
    next_frame = {0: 0.0, 1: 0.0}
    for i in range(int(seconds * 500)):
        t = t0 + i / 500
        u = t - t0
        q = [0.1 * np.sin(u), -1.2, 1.1, -1.5, -1.57, 0.0]
        if i % 4 == 0:
            rec.write("robot", t, {"q_rad": q, "tcp_pose": [0.3, 0.1, 0.2, 0, 3.14, 0], "qd_rad_s": [0.0] * 6})
        rec.write("target", t, {"position_m": [0.3, 0.1, 0.2], "q_rad": q, "engaged": True})
        rec.write("haptic", t, {"seq": i, "t": t, "position_m": [0.0, 0.0, 0.0], "gripper": 0.0, "buttons": 1,
                                "force_n": [0.0, 0.0, 0.0], "gripper_force_n": 0.0, "engaged": True,
                                "following": True})
        for c, camera in enumerate(("wrist", "isometric")):
            if u >= next_frame[c]:
                next_frame[c] += 1 / 30
                image = np.roll(base, int(40 * u) * (c + 1), axis=1)
                ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 80])
                rec.write(f"video/{camera}", t, compressed_image(camera, t, jpeg.tobytes()))
        if i % 2000 == 0:
            while rec.status.queue_len > 20000:
                time.sleep(0.01)
    while rec.status.queue_len:
        time.sleep(0.01)
    rec.close()
    return rec.session_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=1.0)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--vcodec", default="h264", choices=("h264", "av1"))
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="grasplook-bench-export-"))
    try:
        session = write_session(work / "sessions", args.minutes * 60, args.width, args.height)
        mcap_mb = sum(p.stat().st_size for p in session.glob("*.mcap")) / 1e6
        started = time.monotonic()
        summary = export_lerobot([session], work / "ds", ExportOptions(vcodec=args.vcodec))
        elapsed = time.monotonic() - started
        out_mb = sum(p.stat().st_size for p in (work / "ds").rglob("*") if p.is_file()) / 1e6
        recorded_min = args.minutes
        print("| recording | cameras | codec | episodes, frames | MCAP | dataset | export time | min of recording per min |")
        print("|---|---|---|---|---|---|---|---|")
        print(f"| {recorded_min:g} min | 2 × {args.width}×{args.height} @ 30 fps | {args.vcodec} | "
              f"{summary.episodes}, {summary.frames} | {mcap_mb:.0f} MB | {out_mb:.1f} MB | {elapsed:.1f} s | "
              f"{recorded_min / (elapsed / 60):.2f} |")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
