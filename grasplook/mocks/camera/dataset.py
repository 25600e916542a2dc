"""Mock-camera frames of the lab scene as a COCO dataset (``grasplook dataset scene``).

The cut-and-paste composites (``vision/training/dataset.py``) paste cut-outs flat on
photographs; the mock camera ray-casts the same kind of cut-outs standing on a lit table,
seen from the arm, with sensor noise. A detector trained on composites alone finds few of
them in the mock camera's frames (docs/vision-training.md), so this source writes frames
the mock camera renders, with their ground truth as COCO instances, in the same folder
layout: ``grasplook train --data COMPOSITES --data SCENE`` trains on both.

Image *i* comes from scene seed ``SCENE_SEED_BASE + 100_000 * seed + i // frames_per_scene``
(never the demo's 0 or the benchmark's 1..3; each scene draws its own cut-outs and layout,
its centre and spread jittered) and a camera at the home position moved by up to
``CAMERA_OFFSET_M`` per axis, looking at the scene centre moved by up to ``TARGET_OFFSET_M``:
the views of `make demo`'s survey motion and around them. An instance is every object with
at least ``MIN_AREA_PX`` visible pixels (occluded and border-cut ones included, as COCO
annotates them). Deterministic for (seed, i), whatever the number of workers or the images
an interrupted run left to do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

SCENE_SEED_BASE = 1_000
CAMERA_OFFSET_M = (0.15, 0.12, 0.10)   # x, y, z half-ranges around the home camera position
TARGET_OFFSET_M = (0.15, 0.08, 0.05)   # around the scene centre the home camera looks at
MIN_AREA_PX = 20


@dataclass(frozen=True)
class SceneFrameParams:
    images: int = 2000
    seed: int = 0
    width: int = 848
    height: int = 480
    train_fraction: float = 1.0
    frames_per_scene: int = 4
    marker_fraction: float = 0.25   # scenes with the centrifuge tube painted (camera.mock.markers)
    jpeg_quality: int = 92

    FORMAT: ClassVar[str] = "grasplook-scene-1"
    DESCRIPTION: ClassVar[str] = "GraspLook mock-camera frames of the lab scene"

    @property
    def n_train(self) -> int:
        return int(round(self.train_fraction * self.images))

    def scene_seed(self, index: int) -> int:
        return SCENE_SEED_BASE + 100_000 * self.seed + index // self.frames_per_scene

    def prepare(self) -> None:
        return None

    def render(self, index: int, state) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
        renderer = _renderer_for(self, self.scene_seed(index))
        renderer.reseed([self.seed, index, 1])  # the frame's noise, whichever frames this worker drew before
        rng = np.random.default_rng([self.seed, index])
        colour, _depth, gt = renderer.render(camera_pose(rng))
        instances = []
        for g in gt:
            if int(g.mask_roi.sum()) < MIN_AREA_PX:
                continue
            mask = np.zeros((self.height, self.width), dtype=np.uint8)
            x0, y0, x1, y1 = g.box
            mask[y0:y1, x0:x1] = g.mask_roi
            instances.append((g.class_name, mask))
        return colour, instances


def camera_pose(rng: np.random.Generator) -> np.ndarray:
    """A ``cam2base`` around the home view (position and target jittered uniformly)."""
    from grasplook.mocks.camera.scene import HOME_CAM2BASE, HOME_TARGET_BASE_M, look_at

    position = HOME_CAM2BASE[:3, 3] + rng.uniform(-1.0, 1.0, 3) * np.asarray(CAMERA_OFFSET_M)
    target = np.asarray(HOME_TARGET_BASE_M) + rng.uniform(-1.0, 1.0, 3) * np.asarray(TARGET_OFFSET_M)
    return look_at(position, target)


_CACHE: dict = {}


def _renderer_for(params: SceneFrameParams, scene_seed: int):
    """The renderer of one scene; the last one is kept (a worker's images come in runs)."""
    if _CACHE.get("key") == (params, scene_seed):
        return _CACHE["renderer"]
    from grasplook.mocks.camera.scene import HOME_CAM2BASE, SceneRenderer, build_scene
    from grasplook.vision.frames import Intrinsics

    rng = np.random.default_rng([scene_seed, 7])
    centre = (float(rng.uniform(-0.06, 0.06)), float(-0.65 + rng.uniform(-0.05, 0.05)))
    marker = "centrifuge_tube" if rng.random() < params.marker_fraction else None
    objects = build_scene(seed=scene_seed, centre_xy_m=centre, spread_m=float(rng.uniform(0.35, 0.55)),
                          viewpoint_base_m=HOME_CAM2BASE[:3, 3].tolist(), marker_class=marker)
    renderer = SceneRenderer(objects, Intrinsics.d435_colour(params.width, params.height), seed=scene_seed)
    _CACHE.update(key=(params, scene_seed), renderer=renderer)
    return renderer
