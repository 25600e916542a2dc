"""The frame source `[camera]` names: the RealSense, a recording, or the mock camera.

Here, above vision/runtime, so that the perception runtime never imports the mocks: the spine
(and the calibration and benchmark tools) build the source and hand it to PerceptionService.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Sequence

from grasplook.vision.errors import VisionError
from grasplook.vision.frames import FrameSource
from grasplook.vision.runtime.service import PoseAt


def make_frame_source(camera, pose_at: PoseAt | None, mock: bool = False,
                      clock: Callable[[], float] = time.monotonic) -> FrameSource | None:
    """The ``FrameSource`` a ``CameraSettings`` describes (``mock=True`` forces the mock camera)."""
    kind = "mock" if mock else camera.source
    if kind == "none":
        return None
    if kind == "mock":
        if pose_at is None:
            raise VisionError("the mock camera needs the robot pose (pose_at)")
        from grasplook.mocks.camera.source import MockCamera

        return MockCamera.from_settings(camera, pose_at, clock=clock)
    if kind == "recording":
        if not camera.recording:
            from grasplook.errors import ConfigError

            raise ConfigError("camera.recording", "source = recording needs a recording directory")
        from grasplook.vision.runtime.recording import RecordingSource

        return RecordingSource(camera.recording, loop=camera.loop, clock=clock)
    from grasplook.vision.runtime.realsense import RealSenseSource

    return RealSenseSource(camera.width, camera.height, camera.fps, camera.serial, clock=clock)


SHIPPED_WEIGHTS = Path(__file__).resolve().parents[1] / "data" / "models" / "cpu_mobilenet.pt"


def perception_and_camera(settings, *, mock: bool):
    """The `[perception]` and `[camera]` the daemon runs with: as configured, except that `--mock`
    uses the shipped CPU model (with the thresholds its file stores) when no weights are
    configured and the mock camera for the RealSense (none with `mock.camera = false`)."""
    perception, camera = settings.perception, settings.camera
    if mock and not perception.weights and perception.detector == "maskrcnn" and SHIPPED_WEIGHTS.is_file():
        perception = perception.model_copy(update={"weights": str(SHIPPED_WEIGHTS)})
    if mock and camera.source == "realsense":
        camera = camera.model_copy(update={"source": "mock"})
    if mock and not settings.mock.camera:
        camera = camera.model_copy(update={"source": "none"})
    return perception, camera


def mock_view_source(settings, model, entry, view: str, stop, *, q_at: Callable[[], Sequence[float] | None]):
    """A `[[video]]` entry's mock view (`isometric` or `tool`), drawn from the robot's joints."""
    from grasplook.mocks.camera.views import MockViewSource
    from grasplook.vision.runtime.handeye import cam2flange_from_pose

    s = settings
    return MockViewSource(view, width=entry.width, height=entry.height, fps=entry.fps,
                          jpeg_quality=entry.jpeg_quality, max_width_px=entry.max_width_px or None,
                          label=entry.label, model=model, cam2flange=cam2flange_from_pose(s.camera.cam2flange),
                          q_at=q_at, home_q_rad=s.mock.robot_start_q_rad, stop=stop)


def build_video(settings, model, *, mock: bool, perception: Callable[[], object],
                q_at: Callable[[], Sequence[float] | None]):
    """(the `[[video]]` source factory, the VideoHub): `realsense` streams take the perception
    camera's frames (`perception()` is the PerceptionService, built after this), `mock:*`
    streams draw the arm from `q_at()`."""
    from grasplook.video.factory import SourceFactory
    from grasplook.video.hub import VideoHub

    def realsense_problem() -> str | None:
        service = perception()
        if getattr(service, "source", None) is None:
            return f"the perception camera is off (camera.source = {settings.camera.source!r}" + \
                (", mock.camera = false)" if mock and not settings.mock.camera else ")")
        if not getattr(service, "enabled", False):
            return ("the perception camera is not read while perception is off "
                    f"({getattr(service, 'status', {}).get('reason')})")
        return None

    def mock_view(entry, view: str, stop):
        return mock_view_source(settings, model, entry, view, stop, q_at=q_at)

    sources = SourceFactory(settings.video, mock=mock, realsense_problem=realsense_problem, mock_view=mock_view)
    # Raw frames are encoded in a child per camera: the daemon's threads only hand them over.
    return sources, VideoHub(settings.video, sources, encode_in_child=True)
