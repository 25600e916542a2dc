"""Detections → base-frame observations: depth per detection, the centre pixel, camera → base.

The frame work of perception, after the detector and before the tracker. It runs where the
frame is: in the detector's child process by default (`perception.detector_process`,
detector_process.py), so the daemon's interpreter does none of it and only a few numbers
per instrument come back; in the perception thread for in-process detectors (the oracle,
tests, benchmarks).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from grasplook.vision.frames import RGBDFrame
from grasplook.vision.runtime.centering import CenteringParams, measure
from grasplook.vision.runtime.handeye import transform_points
from grasplook.vision.runtime.tracking import Observation


def locate(detections: Sequence, frame: RGBDFrame, cam2base: np.ndarray, settings,
           centering: CenteringParams) -> list[Observation]:
    """Each detection that has a depth, as an Observation in the base frame (``[perception]`` *settings*)."""
    s = settings
    obs = []
    for det in detections:
        m = measure(frame.depth, frame.depth_scale_m, frame.intrinsics, det.box, det.mask_roi, centering, cam2base)
        distance = s.distance_method
        p_cam = m.point_cam(frame.intrinsics, distance, s.center_pixel)
        if p_cam is None:  # fall back to the other distance / the box centre
            p_cam = m.point_cam(frame.intrinsics, "bbox" if distance == "mask" else "mask", "box")
        if p_cam is None:
            continue
        p_base = transform_points(cam2base, p_cam)
        if s.markers.enabled and det.class_name == s.markers.class_name:
            from grasplook.vision.runtime.markers import apply_correction, locate_markers

            r = locate_markers(frame.colour, frame.depth, frame.depth_scale_m, frame.intrinsics, det.box,
                               cam2base, s.markers, s.depth_min_m, s.depth_max_m)
            p_base = np.asarray(apply_correction(p_base, r))
        obs.append(Observation(det.class_name, det.score, (float(p_base[0]), float(p_base[1]), float(p_base[2])),
                               m.distance_bbox_m, m.distance_mask_m, frame.timestamp_s))
    return obs
