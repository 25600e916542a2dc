"""Mask R-CNN in a child process (`perception.detector_process`, on by default).

Parts of torchvision's pre- and post-processing run in Python with the GIL held; in a child
process the daemon only pickles the frame (colour and depth, ~2 MB, a memcpy) with its pose
and reads back the located instruments (locate.py: depth, centring and camera → base run in
the child too), and torch's thread pools never share the daemon's interpreter or heap. The
child runs under SCHED_IDLE (grasplook/realtime.py): it gets a core only when nothing else
wants it, so it cannot take the control loop's (docs/benchmarks.md, "Control cycle").

The child is spawned (not forked: the daemon has threads), builds the same
`MaskRCNNDetector` from the same settings, reports readiness (or the load error), then
answers one colour image at a time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import cast

import numpy as np

from grasplook.vision.errors import VisionError, WeightsError
from grasplook.vision.frames import RGBDFrame
from grasplook.vision.runtime.child import ChildWorker, lower_priority, requests


@dataclass(frozen=True)
class _ColourOnly:
    """What MaskRCNNDetector.detect reads of a frame."""

    colour: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.colour.shape[:2]


def _serve(conn, settings) -> None:
    lower_priority()
    try:
        from grasplook.vision.runtime.centering import CenteringParams
        from grasplook.vision.runtime.inference import MaskRCNNDetector
        from grasplook.vision.runtime.locate import locate

        detector = MaskRCNNDetector.from_settings(settings)
        centering = CenteringParams.from_settings(settings)
    except Exception as exc:  # noqa: BLE001 — sent to the parent, which raises it
        conn.send(("error", type(exc).__name__, str(exc)))
        return
    conn.send(("ready", detector.arch, detector.input_size, detector.score_threshold))
    for request in requests(conn):
        try:
            if isinstance(request, np.ndarray):  # colour only: detections
                conn.send(("ok", detector.detect(cast("RGBDFrame", _ColourOnly(request)))))
                continue
            frame, cam2base = request  # the whole frame and its pose: observations in the base frame
            t0 = time.perf_counter()
            detections = detector.detect(frame)
            t1 = time.perf_counter()
            observations = locate(detections, frame, cam2base, settings, centering)
            conn.send(("ok", (len(detections), observations, t1 - t0, time.perf_counter() - t1)))
        except Exception as exc:  # noqa: BLE001
            conn.send(("error", type(exc).__name__, str(exc)))


class ProcessDetector:
    """Same `detect(frame)` as MaskRCNNDetector; the model lives in a child process."""

    name = "maskrcnn"

    def __init__(self, settings, start_timeout_s: float = 120.0) -> None:
        self._child = ChildWorker(_serve, (settings,), "grasplook-detector")
        try:
            reply = self._child.receive(start_timeout_s)
        except TimeoutError:
            self.close()
            raise VisionError(f"the detector process did not start within {start_timeout_s:g} s") from None
        if reply[0] == "error":
            self.close()
            error = WeightsError if reply[1] in ("WeightsError", "FileNotFoundError") else VisionError
            raise error(f"detector process: {reply[1]}: {reply[2]}")
        _, self.arch, self.input_size, self.score_threshold = reply

    def detect(self, frame) -> list:
        return self._ask(np.ascontiguousarray(frame.colour))

    def detect_and_locate(self, frame: RGBDFrame, cam2base: np.ndarray) -> tuple:
        """(detections, observations in the base frame, inference s, locate s), all computed in the child."""
        light = RGBDFrame(frame.colour, frame.depth, frame.depth_scale_m, frame.intrinsics, frame.timestamp_s,
                          frame.frame_number)  # without the mock's ground truth and pose
        return self._ask((light, np.asarray(cam2base, dtype=np.float64)))

    def _ask(self, request):
        if not self._child.alive:
            raise VisionError(f"the detector process exited (code {self._child.exitcode})")
        reply = self._child.request(request)
        if reply[0] == "error":
            raise VisionError(f"detector process: {reply[1]}: {reply[2]}")
        return reply[1]

    def close(self) -> None:
        self._child.close()
