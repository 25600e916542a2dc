"""The mock camera's renderer in a child process (`camera.mock.render_process`, on by
default) under SCHED_IDLE, so rendering never competes with the control loop for a core.

The child builds the same scene from the same arguments (the scene is deterministic for a
seed) and answers one request at a time: a cam2base pose in, (colour, depth, ground truth)
out, over a `multiprocessing` pipe. Spawned, not forked: the parent has threads.
"""

from __future__ import annotations

import numpy as np

from grasplook.vision.runtime.child import ChildWorker, lower_priority, requests


def _serve(conn, scene_args: dict, renderer_args: dict, intrinsics) -> None:
    lower_priority()
    from grasplook.mocks.camera.scene import HOME_CAM2BASE, SceneRenderer, build_scene

    objects = build_scene(viewpoint_base_m=HOME_CAM2BASE[:3, 3].tolist(), **scene_args)
    renderer = SceneRenderer(objects, intrinsics, **renderer_args)
    for cam2base in requests(conn):
        conn.send(renderer.render(cam2base))


class RendererProcess:
    """Same `render(cam2base)` as SceneRenderer, computed in a child process."""

    def __init__(self, scene_args: dict, renderer_args: dict, intrinsics, depth_scale_m: float) -> None:
        self.depth_scale_m = depth_scale_m
        self._child = ChildWorker(_serve, (scene_args, renderer_args, intrinsics), "grasplook-mock-camera")

    def render(self, cam2base: np.ndarray):
        return self._child.request(np.asarray(cam2base, dtype=np.float64))

    def close(self) -> None:
        self._child.close()
