"""Mock-camera frames of the lab scene along `make demo`'s `survey` motion, for the detector benches.

Each frame is rendered from the mock start pose moved by the survey's handle offset (haptic to
base through the mapping's rotation and scale), spread evenly over the motion.
"""

from __future__ import annotations

import numpy as np


def survey_frames(seed: int, frames: int) -> list:
    """`frames` RGBDFrames (with ground truth) of scene seed `seed`."""
    from grasplook.config import Settings
    from grasplook.mocks.camera.scene import HOME_CAM2BASE
    from grasplook.mocks.camera.source import MockCamera
    from grasplook.mocks.haptic.motions import survey
    from grasplook.vision.runtime.handeye import cam2flange_from_pose

    s = Settings()
    c2f = cam2flange_from_pose(s.camera.cam2flange)
    rot = np.asarray(s.mapping.haptic2base_rotation, float) * s.mapping.scale
    motion = survey()
    cam = MockCamera(lambda t: None, c2f, s.camera.width, s.camera.height, seed=seed,
                     scene_center_base_m=tuple(s.camera.mock.scene_center_base_m))
    try:
        out = []
        for k, t in enumerate(np.linspace(0.0, motion.duration_s, frames, endpoint=False)):
            cam2base = HOME_CAM2BASE.copy()
            cam2base[:3, 3] += rot @ np.asarray(motion.at(float(t))[0])
            out.append(cam.render_at(float(k), cam2base @ np.linalg.inv(c2f)))
        return out
    finally:
        cam.close()
