"""`serve --mock` with perception: objects from the mock camera reach the twin."""

import json

import pytest

from grasplook.daemon.sources import SHIPPED_WEIGHTS
from grasplook.twin.client import TwinClient
from grasplook.vision.classes import CLASS_NAMES
from tests.e2e.daemon import start_daemon

# perception loads torch and a model in a child process before the daemon is ready: minutes on a busy host
pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]



async def objects_from(tmp_path, env: dict, timeout_s: float = 40.0, classes: int = 1) -> tuple[list, dict]:
    """The twin's objects once they hold *classes* distinct classes (bounded), and perception's state."""
    daemon = start_daemon(tmp_path, {"GRASPLOOK_MOCK__CAMERA": "true", **env})
    try:
        async with TwinClient(daemon.twin_url) as twin:
            state = await twin.wait_for_state(lambda s: len({o["class"] for o in s["objects"]}) >= classes,
                                              timeout_s=timeout_s)
        assert daemon.terminate() == 0
        return state["objects"], state["perception"]
    finally:
        if daemon.process.poll() is None:
            daemon.process.kill()


async def test_oracle_detector_places_the_mock_scene_in_the_twin(tmp_path):
    objects, perception = await objects_from(tmp_path, {"GRASPLOOK_PERCEPTION__DETECTOR": "oracle"})
    assert perception["enabled"] and perception["detector"] == "oracle"
    classes = {o["class"] for o in objects}
    assert classes <= set(CLASS_NAMES) and len(classes) >= 4
    for o in objects:
        x, y, z = o["position"]
        # the mock scene stands on the table (z = 0) around (0, -0.65) in front of the camera
        assert -0.45 < x < 0.45 and -0.95 < y < -0.45 and 0.0 < z < 0.2, o
        assert 0.25 < o["distance_mask"] < 0.7


@pytest.mark.skipif(not SHIPPED_WEIGHTS.is_file(), reason=f"{SHIPPED_WEIGHTS} not built (make model)")
async def test_shipped_model_places_the_mock_scene_in_the_twin(tmp_path):
    """The shipped detector at score >= 0.5 on the daemon's own mock camera (the default scene,
    the start pose): most of the eight instruments reach the twin, each near where the scene
    stands it (its true centre, base frame)."""
    import numpy as np

    from grasplook.config import load_settings
    from grasplook.mocks.camera.source import MockCamera

    settings = load_settings(environ={}).camera  # the daemon's scene: the same config, no overrides
    settings = settings.model_copy(update={"mock": settings.mock.model_copy(update={"render_process": False})})
    truth = {o.class_name: o.centre_base_m for o in MockCamera.from_settings(settings, lambda t: None).objects}
    objects, perception = await objects_from(tmp_path, {"GRASPLOOK_PERCEPTION__WEIGHTS": str(SHIPPED_WEIGHTS),
                                                        "GRASPLOOK_PERCEPTION__SCORE_THRESHOLD": "0.5"},
                                             timeout_s=90.0, classes=5)
    assert perception["detector"] != "oracle"
    assert all(o["class"] in CLASS_NAMES and 0.5 <= o["score"] <= 1.0 for o in objects)
    error_m: dict[str, float] = {}
    for o in objects:  # each class's best-placed object
        e = float(np.linalg.norm(np.subtract(o["position"], truth[o["class"]])))
        error_m[o["class"]] = min(e, error_m.get(o["class"], e))
    placed = {c for c, e in error_m.items() if e < 0.05}
    assert len(placed) >= 5, f"within 5 cm of the truth: {sorted(placed)}; errors {error_m}"
    assert json.dumps(objects)
