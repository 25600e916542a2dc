"""PerceptionService: frames in, tracked instruments (base frame) out, off the event loop.

One worker thread (a single-thread pool) loops: read the newest frame (the source drops
stale ones), detect, measure depth per detection, transform camera -> base with the arm
pose *at the frame's timestamp* (locate.py; in the detector's child process by default),
and hand the observations back to the event loop, where the tracker folds them in.
``objects(now_s)`` and ``status`` are cheap and read on the loop.

A failing step (camera unplugged, CUDA error, ...) closes the source and restarts it with
exponential backoff; a missing or malformed weights file turns perception off (it will not
heal by retrying) and ``status`` says so and how to get weights.
"""

from __future__ import annotations

import asyncio
import logging
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from grasplook.vision.errors import WeightsError
from grasplook.vision.frames import FrameSource, RGBDFrame
from grasplook.vision.runtime.centering import CenteringParams
from grasplook.vision.runtime.filters import make_filter
from grasplook.vision.runtime.locate import locate
from grasplook.vision.runtime.tracking import Observation, Tracker, View

log = logging.getLogger(__name__)

PoseAt = Callable[[float], "np.ndarray | None"]

HOW_TO_GET_WEIGHTS = (
    "set [perception] weights = \"path/to/model.pt\" (or GRASPLOOK_PERCEPTION__WEIGHTS): make one with "
    "`grasplook dataset generate --out data/synth`, `grasplook train --data data/synth --out runs/cpu "
    "--preset cpu`, then `grasplook export` (see docs/perception.md)")


@dataclass(frozen=True)
class FrameResult:
    """What the worker hands back for one frame."""

    frame_t_s: float
    observations: tuple[Observation, ...]
    detections: int
    inference_s: float
    centering_s: float
    no_pose: bool = False
    view: View | None = None      # the frame's camera view (None without a pose)


class PerceptionService:
    """See the module docstring. Construct on any thread; ``run()`` on the event loop.

    Args:
        settings: ``PerceptionSettings``.
        frame_source: a ``FrameSource`` (None = no camera: perception off).
        pose_at: ``t_s -> flange2base`` 4x4 (e.g. ``JointHistory.pose_at``), None when the
            frames carry their own ``cam2base`` (recordings).
        cam2flange: 4x4, or a pose ``p[x, y, z, rx, ry, rz]`` (default: CameraSettings').
        detector: overrides the one the settings describe (tests inject their own).
        clock: the frames' clock (time.monotonic).
        on_detections: called on the event loop after each processed frame with
            ``(frame_t_s, [observation dicts])`` (session recording).
    """

    def __init__(self, settings, frame_source: FrameSource | None, pose_at: PoseAt | None = None,
                 cam2flange=None, detector=None, clock: Callable[[], float] = time.monotonic,
                 on_detections: Callable[[float, list[dict]], None] | None = None) -> None:
        self.settings = s = settings
        self.source = frame_source
        self.pose_at = pose_at
        if cam2flange is None:
            from grasplook.vision.settings import CameraSettings

            cam2flange = CameraSettings().cam2flange
        c = np.asarray(cam2flange, dtype=np.float64)
        if c.shape == (6,):
            from grasplook.vision.runtime.handeye import cam2flange_from_pose

            c = cam2flange_from_pose(c)
        self.cam2flange = c
        self.clock = clock
        self.on_detections = on_detections
        self._detector = detector
        self.tracker = Tracker(s.match_radius_m, s.track_expiry_s, s.min_hits,
                               lambda: make_filter(s.filter, s.alpha, s.one_euro_min_cutoff_hz, s.one_euro_beta,
                                                   s.one_euro_d_cutoff_hz),
                               stale_s=s.stale_s, out_of_view_expiry_s=s.out_of_view_expiry_s,
                               expiry_misses=s.track_expiry_misses)
        self.centering = CenteringParams.from_settings(s)
        self._state = "idle"
        self._reason: str | None = None
        self._last_error: str | None = None
        self._restarts = 0
        self._frames = 0
        self._no_pose = 0
        self._fps = 0.0
        self._last_apply_s: float | None = None
        self._latency_s: float | None = None
        self._inference_s: float | None = None
        self._centering_s: float | None = None
        self._source_open = False
        self._enabled, self._reason = self._check_enabled()
        if not self._enabled:
            self._state = "off"

    @classmethod
    def from_config(cls, perception, camera, *, source: FrameSource | None, pose_at: PoseAt | None,
                    clock: Callable[[], float] = time.monotonic, **kwargs) -> "PerceptionService":
        """Service for ``[perception]`` reading *source* (grasplook.daemon.sources.make_frame_source builds
        the one ``[camera]`` names), ``cam2flange`` from ``[camera]``."""
        from grasplook.vision.runtime.recording import RecordingSource

        if isinstance(source, RecordingSource):
            pose_at = None  # a recording carries its own camera poses
        return cls(perception, source, pose_at, cam2flange=camera.cam2flange, clock=clock, **kwargs)

    # -- state ------------------------------------------------------------------------------

    def _check_enabled(self) -> tuple[bool, str | None]:
        s = self.settings
        if not s.enabled:
            return False, "perception disabled in the configuration ([perception] enabled = false)"
        if self.source is None:
            return False, "no camera ([camera] source = none)"
        if self._detector is None and s.detector == "maskrcnn":
            if not s.weights:
                return False, "no weights configured: " + HOW_TO_GET_WEIGHTS
            if not Path(s.weights).is_file():
                return False, f"weights file {s.weights} not found: " + HOW_TO_GET_WEIGHTS
        return True, None

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def status(self) -> dict:
        """For /health: enabled, state, reason, fps, last error, timings, counters."""
        s = self.settings
        return {
            "enabled": self._enabled,
            "state": self._state,       # off | idle | starting | running | restarting | failed
            "reason": self._reason,
            "detector": getattr(self._detector, "name", s.detector),
            "weights": s.weights,
            "source": getattr(self.source, "name", None),
            "fps": round(self._fps, 2),
            "frames": self._frames,
            "tracks": len(self.tracker.tracks),
            "latency_ms": None if self._latency_s is None else round(self._latency_s * 1e3, 1),
            "inference_ms": None if self._inference_s is None else round(self._inference_s * 1e3, 1),
            "centering_ms": None if self._centering_s is None else round(self._centering_s * 1e3, 2),
            "frames_without_pose": self._no_pose,
            "restarts": self._restarts,
            "last_error": self._last_error,
        }

    def objects(self, now_s: float | None = None) -> list[dict]:
        """Twin ``objects`` entries (docs/protocol.md); expired tracks are gone."""
        return self.tracker.objects(self.clock() if now_s is None else now_s)

    # -- the loop ---------------------------------------------------------------------------

    async def run(self) -> None:
        """Run until cancelled. Returns at once (after logging why) when perception is off."""
        if not self._enabled:
            log.warning("perception off: %s", self._reason)
            return
        loop = asyncio.get_running_loop()
        executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="perception")
        s = self.settings
        backoff = s.restart_initial_s
        try:
            while True:
                self._state = "starting"
                try:
                    await loop.run_in_executor(executor, self._start)
                    self._state = "running"
                    while True:
                        result = await loop.run_in_executor(executor, self._step)
                        if result is not None:
                            self._apply(result)
                            backoff = s.restart_initial_s
                except asyncio.CancelledError:
                    raise
                except WeightsError as exc:
                    self._enabled, self._state = False, "failed"
                    self._reason = f"{exc}: " + HOW_TO_GET_WEIGHTS
                    self._last_error = str(exc)
                    log.error("perception off: %s", self._reason)
                    return
                except Exception as exc:  # any failure of camera/model: restart with backoff
                    self._last_error = f"{type(exc).__name__}: {exc}"
                    self._restarts += 1
                    self._state = "restarting"
                    log.warning("perception: %s; restarting in %.1f s", self._last_error, backoff)
                    await loop.run_in_executor(executor, self._close_source)
                    await asyncio.sleep(backoff)
                    backoff = min(backoff * 2.0, s.restart_max_s)
        finally:
            if self._state != "failed":
                self._state = "idle" if self._enabled else self._state
            executor.submit(self._close_source)  # after any step still running in the worker
            executor.shutdown(wait=False)

    def prepare(self) -> None:
        """Load the detector (imports torch) and open the camera now.

        Call it before the time-critical tasks start: importing torch and building the model
        hold the GIL for a second or more, which would stall the control loop if it happened
        later in the worker thread."""
        if self._enabled:
            self._start()

    # -- worker thread ------------------------------------------------------------------------

    def _start(self) -> None:
        s = self.settings
        if self._detector is None:
            if s.detector == "oracle":
                from grasplook.vision.runtime.inference import OracleDetector

                self._detector = OracleDetector()
            elif s.detector_process:
                from grasplook.vision.runtime.detector_process import ProcessDetector

                self._detector = ProcessDetector(s)
            else:
                from grasplook.vision.runtime.inference import MaskRCNNDetector

                self._detector = MaskRCNNDetector.from_settings(s)
        elif s.detector == "maskrcnn":
            try:
                from grasplook.vision.runtime.inference import set_torch_threads

                set_torch_threads(s.torch_threads)
            except ImportError:
                pass
        if not self._source_open:
            self.source.open()  # type: ignore[union-attr]
            self._source_open = True

    def _close_source(self) -> None:
        if self._source_open and self.source is not None:
            self._source_open = False
            try:
                self.source.close()
            except Exception as exc:  # closing a broken device may fail too; say so, carry on
                log.warning("perception: closing %s: %s", getattr(self.source, "name", "camera"), exc)

    def _step(self) -> FrameResult | None:
        s = self.settings
        started = self.clock()
        frame = self.source.read(timeout_s=0.5)  # type: ignore[union-attr]
        if frame is None:
            return None
        result = self.process_frame(frame)
        rest = 1.0 / s.max_rate_hz - (self.clock() - started)
        if rest > 0:
            time.sleep(rest)
        return result

    def process_frame(self, frame: RGBDFrame) -> FrameResult:
        """Detect and locate everything in one frame (worker thread; also used by benchmarks).

        A detector in a child process (``detect_and_locate``) does both there: the frame's
        depth work never runs in the daemon's interpreter."""
        s = self.settings
        cam2base = self.cam2base_for(frame)
        view = None if cam2base is None else View(cam2base, frame.intrinsics, s.depth_min_m, s.depth_max_m)
        if cam2base is not None and hasattr(self._detector, "detect_and_locate"):
            n, obs, inference_s, centering_s = self._detector.detect_and_locate(frame, cam2base)
            return FrameResult(frame.timestamp_s, tuple(obs), n, inference_s, centering_s, view=view)
        t0 = time.perf_counter()
        detections = self._detector.detect(frame)
        t1 = time.perf_counter()
        if cam2base is None:
            return FrameResult(frame.timestamp_s, (), len(detections), t1 - t0, 0.0, no_pose=True)
        obs = locate(detections, frame, cam2base, s, self.centering)
        return FrameResult(frame.timestamp_s, tuple(obs), len(detections), t1 - t0, time.perf_counter() - t1,
                           view=view)

    def cam2base_for(self, frame: RGBDFrame) -> np.ndarray | None:
        """Camera pose at the frame's capture time: ``pose_at(t) @ cam2flange``, else the frame's own."""
        if self.pose_at is not None:
            flange2base = self.pose_at(frame.timestamp_s)
            if flange2base is None:
                return None
            return np.asarray(flange2base, dtype=np.float64) @ self.cam2flange
        return frame.cam2base

    # -- event loop -----------------------------------------------------------------------------

    def _apply(self, r: FrameResult) -> None:
        now = self.clock()
        self._frames += 1
        if r.no_pose:
            self._no_pose += 1
        self.tracker.update(r.observations, now_s=now, view=r.view)
        if self._last_apply_s is not None:
            dt = now - self._last_apply_s
            if dt > 0:
                self._fps = (1.0 / dt) if self._fps == 0 else 0.8 * self._fps + 0.2 / dt
        self._last_apply_s = now
        self._latency_s = now - r.frame_t_s
        self._inference_s = r.inference_s
        self._centering_s = r.centering_s
        if self.on_detections is not None:
            self.on_detections(r.frame_t_s, [{"class": o.class_name, "score": o.score,
                                              "position": list(o.position_base_m),
                                              "distance_bbox": o.distance_bbox_m,
                                              "distance_mask": o.distance_mask_m} for o in r.observations])


def positions_error_m(objects: Sequence[dict], truth: Sequence[tuple[str, Sequence[float]]]) -> list[float]:
    """For each true ``(class, position)``, the distance to the nearest twin object of that class."""
    out = []
    for cls, p in truth:
        cands = [np.linalg.norm(np.asarray(o["position"]) - np.asarray(p)) for o in objects if o["class"] == cls]
        if cands:
            out.append(float(min(cands)))
    return out
