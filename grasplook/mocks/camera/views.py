"""Mock video views for `serve --mock` (``mock:isometric``, ``mock:tool``): the mock scene
ray-cast (grasplook/mocks/camera/scene.py) in a child process, JPEG-encoded there.

- ``isometric``: a fixed camera at a corner of the cell (the paper's Logitech C930e),
  looking down at the table and the arm; the arm is drawn as its links from the measured
  joints, so the view follows the robot.
- ``tool``: the on-gripper camera, from the flange pose at capture time (the home pose
  until the robot has reported).

The scene is static, so it is ray-cast again only when the camera moved (the tool view while
the arm moves); the arm and the time are drawn on every frame. Each frame carries its capture
time as text in the corner, as many webcams do. The child is spawned on the first wanted
frame (an unwatched mock view costs nothing) at nice +10, never real-time (it renders and
encodes with a GIL of its own); the worker thread only waits on the pipe.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable, Sequence

import numpy as np

from grasplook.video.errors import VideoSourceError
from grasplook.video.jpeg import shrunk_size
from grasplook.video.priority import lower_thread_priority
from grasplook.video.sources import Capture, Pacer, VideoSource, now_pair
from grasplook.vision.runtime.child import ChildWorker, requests

#: The mock renderer is a CPU ray-caster: views are drawn at most this wide.
MOCK_MAX_WIDTH_PX = 640
ISOMETRIC_EYE_BASE_M = (0.75, 0.20, 0.62)
ISOMETRIC_TARGET_BASE_M = (-0.05, -0.48, 0.05)
ARM_BGR = (26, 140, 255)  # the viewer's arm orange


def look_at(eye_base_m: Sequence[float], target_base_m: Sequence[float]) -> np.ndarray:
    """cam2base (4×4) of an optical camera (x right, y down, z forward) at ``eye`` looking at ``target``."""
    eye, target = np.asarray(eye_base_m, float), np.asarray(target_base_m, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(np.array([0.0, 0.0, -1.0]), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    cam2base = np.eye(4)
    cam2base[:3, 0], cam2base[:3, 1], cam2base[:3, 2], cam2base[:3, 3] = x, y, z, eye
    return cam2base


def joint_origins_base_m(model, q_rad: Sequence[float]) -> np.ndarray:
    """Base origin and the origin of each DH frame (7×3, base frame, m): the arm as a polyline."""
    frame = np.eye(4)
    points = [frame[:3, 3].copy()]
    for a, d, alpha, theta in zip(model.dh_a_m, model.dh_d_m, model.dh_alpha_rad, q_rad):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        step = np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                         [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])
        frame = frame @ step
        points.append(frame[:3, 3].copy())
    return np.array(points)


def _serve(conn, view: str, width: int, height: int, quality: int, label: str) -> None:
    lower_thread_priority()  # nice +10, not perception's SCHED_IDLE: the operator watches it
    import cv2

    from grasplook.mocks.camera.scene import HOME_CAM2BASE, SceneRenderer, build_scene
    from grasplook.vision.deproject import project
    from grasplook.vision.frames import Intrinsics

    intrinsics = Intrinsics.d435_colour(width, height)
    renderer = SceneRenderer(build_scene(viewpoint_base_m=HOME_CAM2BASE[:3, 3].tolist()), intrinsics,
                             depth_noise_m_per_m2=0.0, hole_fraction=0.0, shadow=False)
    conn.send("ready")
    scale = width / 640.0
    scene_key, scene_bgr = b"", np.zeros((height, width, 3), np.uint8)
    for request in requests(conn):
        cam2base, arm_base_m, t_wall_s = request
        key = np.asarray(cam2base, np.float64).tobytes()
        if key != scene_key:  # the scene is static: ray-cast again only when the camera moved
            scene_bgr, scene_key = np.ascontiguousarray(renderer.render_colour(cam2base)[:, :, ::-1]), key
        image = scene_bgr.copy()
        if arm_base_m is not None:
            base2cam = np.linalg.inv(cam2base)
            cam = arm_base_m @ base2cam[:3, :3].T + base2cam[:3, 3]
            if np.all(cam[:, 2] > 0.05):
                px = np.rint(project(intrinsics, cam)).astype(int)
                for p, q in zip(px[:-1], px[1:]):
                    cv2.line(image, tuple(map(int, p)), tuple(map(int, q)), ARM_BGR, max(2, int(7 * scale)),
                             cv2.LINE_AA)
                cv2.circle(image, tuple(map(int, px[-1])), max(3, int(8 * scale)), (40, 40, 40), -1, cv2.LINE_AA)
        stamp = time.strftime("%H:%M:%S", time.localtime(t_wall_s)) + f".{int(t_wall_s * 1000) % 1000:03d}"
        text = f"{label}  {stamp}"
        font_scale = max(0.45, 0.5 * scale)  # legible (and visibly ticking) on small views too
        org = (int(6 * font_scale / 0.5), int(18 * font_scale / 0.5))
        (text_w, text_h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1)
        cv2.rectangle(image, (0, 0), (org[0] * 2 + text_w, org[1] + text_h // 2 + 2), (30, 30, 30), -1)
        cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, font_scale, (255, 255, 255), 1, cv2.LINE_AA)
        ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        conn.send(buffer.tobytes() if ok else None)


class MockViewSource(VideoSource):
    """``mock:isometric`` / ``mock:tool``. ``q_at()`` gives the arm's newest joints (None: unknown)."""

    passthrough = True  # the child hands over finished JPEGs

    def __init__(self, view: str, *, width: int, height: int, fps: float, jpeg_quality: int,
                 max_width_px: int | None, label: str, model, q_at: Callable[[], Sequence[float] | None],
                 cam2flange: np.ndarray, home_q_rad: Sequence[float], stop: threading.Event | None = None,
                 start_timeout_s: float = 60.0) -> None:
        if view not in ("isometric", "tool"):
            raise ValueError(f"unknown mock view {view!r}")
        self.view = view
        self.description = f"mock:{view}"
        self.size = shrunk_size(width, height, min(max_width_px or MOCK_MAX_WIDTH_PX, MOCK_MAX_WIDTH_PX))
        self.jpeg_quality = jpeg_quality
        self.label = label
        self.model = model
        self.q_at = q_at
        self.cam2flange = np.asarray(cam2flange, float)
        self.home_q_rad = tuple(home_q_rad)
        self.start_timeout_s = start_timeout_s
        self._pacer = Pacer(fps)
        self._stop = stop
        self._child: ChildWorker | None = None

    def open(self) -> None:
        pass  # the child starts with the first wanted frame

    def _request(self) -> tuple[np.ndarray, np.ndarray | None]:
        from grasplook.kinematics import flange2base

        q = self.q_at() or self.home_q_rad
        if self.view == "tool":
            return np.asarray(flange2base(self.model, q), float) @ self.cam2flange, None
        return look_at(ISOMETRIC_EYE_BASE_M, ISOMETRIC_TARGET_BASE_M), joint_origins_base_m(self.model, q)

    def read(self, timeout_s: float, want: bool = True) -> Capture | None:
        if not self._pacer.wait(timeout_s, self._stop):
            return None
        if not want:
            return Capture(*now_pair())
        if self._child is None:
            width, height = self.size or (MOCK_MAX_WIDTH_PX, MOCK_MAX_WIDTH_PX * 9 // 16)
            child = ChildWorker(_serve, (self.view, width, height, self.jpeg_quality, self.label),
                                f"grasplook-view-{self.view}")
            self._child = child
            try:
                if child.receive(self.start_timeout_s) != "ready":
                    raise VideoSourceError(f"{self.description}: the renderer process did not start")
            except (TimeoutError, EOFError, OSError) as exc:
                raise VideoSourceError(f"{self.description}: the renderer process did not start: {exc}") from None
        cam2base, arm = self._request()
        t_mono_s, t_wall_s = now_pair()
        try:
            jpeg = self._child.request((cam2base, arm, t_wall_s))
        except (EOFError, OSError) as exc:
            raise VideoSourceError(f"{self.description}: the renderer process ended ({exc or 'EOF'})") from None
        if jpeg is None:
            raise VideoSourceError(f"{self.description}: the renderer could not encode a frame")
        return Capture(t_mono_s, t_wall_s, jpeg=jpeg)

    def close(self) -> None:
        if self._child is not None:
            self._child.close()
            self._child = None
