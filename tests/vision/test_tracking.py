import numpy as np
import pytest

from grasplook.vision.frames import Intrinsics
from grasplook.vision.runtime.filters import AlphaFilter
from grasplook.vision.runtime.tracking import Observation, Tracker, View


def obs(cls, x, t, y=0.0, score=0.9):
    return Observation(cls, score, (x, y, 0.1), 0.41, 0.40, t)


def test_nearest_neighbour_per_class_and_stable_ids():
    tr = Tracker(match_radius_m=0.05, expiry_s=1.0)
    a, b = tr.update([obs("swab", 0.0, 0.0), obs("swab", 0.2, 0.0), obs("pipettor", 0.0, 0.0)], 0.0)[:2]
    ids = tr.update([obs("swab", 0.21, 0.1), obs("swab", 0.01, 0.1)], 0.1)
    assert ids == [b, a]
    objs = tr.objects(0.15)
    assert [o["id"] for o in objs] == sorted(o["id"] for o in objs)
    assert {o["class"] for o in objs} == {"swab", "pipettor"}
    entry = next(o for o in objs if o["id"] == a)
    assert set(entry) == {"id", "class", "score", "position", "distance_bbox", "distance_mask", "age", "visible",
                          "stale"}
    assert entry["visible"] is True and entry["stale"] is False
    assert entry["position"] == pytest.approx([0.01, 0.0, 0.1])
    assert entry["age"] == pytest.approx(0.05)


def test_other_class_or_far_away_starts_a_new_track():
    tr = Tracker(match_radius_m=0.05)
    (a,) = tr.update([obs("swab", 0.0, 0.0)], 0.0)
    (b,) = tr.update([obs("micro_tube", 0.0, 0.1)], 0.1)
    (c,) = tr.update([obs("swab", 0.2, 0.2)], 0.2)
    assert len({a, b, c}) == 3


def test_two_detections_cannot_share_a_track():
    tr = Tracker(match_radius_m=0.05)
    (a,) = tr.update([obs("swab", 0.0, 0.0)], 0.0)
    ids = tr.update([obs("swab", 0.03, 0.1), obs("swab", 0.005, 0.1)], 0.1)
    assert ids[1] == a and ids[0] != a


def test_expiry_removes_track_and_ids_are_not_reused():
    tr = Tracker(expiry_s=0.5)
    (a,) = tr.update([obs("swab", 0.0, 0.0)], 0.0)
    tr.update([], 0.2, view=_view(0.0))
    tr.update([], 0.4, view=_view(0.0))              # missed twice, but not yet expiry_s
    assert len(tr.objects(0.4)) == 1
    assert tr.objects(0.6) == []
    (b,) = tr.update([obs("swab", 0.0, 0.7)], 0.7)
    assert b != a


def test_slow_perception_keeps_tracks_until_frames_show_them_gone():
    """Absence is what frames that saw the spot showed: seconds without a frame (a slow
    detector, a host stall) do not expire a track; two frames that miss it past expiry_s do."""
    tr = Tracker(expiry_s=0.5, out_of_view_expiry_s=30.0)
    (a,) = tr.update([obs("swab", 0.0, 0.0)], 0.0, view=_view(0.0))
    assert [o["id"] for o in tr.objects(3.0)] == [a]   # 3 s and no frame: still listed, stale
    assert tr.objects(3.0)[0]["stale"] is True
    tr.update([obs("swab", 0.01, 3.1)], 3.1, view=_view(0.0))   # the next slow frame finds it again
    tr.update([], 4.0, view=_view(0.0))
    assert [o["id"] for o in tr.objects(4.0)] == [a]   # one miss is not enough
    tr.update([], 4.9, view=_view(0.0))
    assert tr.objects(4.9) == []
    # frames without a pose (view None) locate nothing and count as no evidence
    tr2 = Tracker(expiry_s=0.5)
    tr2.update([obs("swab", 0.0, 0.0)], 0.0, view=_view(0.0))
    for t in (1.0, 2.0, 3.0):
        tr2.update([], t, view=None)
    assert len(tr2.objects(3.0)) == 1
    # and every track has out_of_view_expiry_s as its limit when frames stop altogether
    assert tr2.objects(31.0) == []


def test_filter_per_track_and_min_hits():
    tr = Tracker(filter_factory=lambda: AlphaFilter(0.5), min_hits=2)
    tr.update([obs("swab", 0.0, 0.0)], 0.0)
    assert tr.objects(0.0) == []
    tr.update([obs("swab", 0.02, 0.1)], 0.1)
    (o,) = tr.objects(0.1)
    assert o["position"][0] == pytest.approx(0.01)


def test_late_older_frame_does_not_overwrite_newer_state():
    tr = Tracker()
    tr.update([obs("swab", 0.0, 1.0)], 1.0)
    tr.update([obs("swab", 0.01, 0.9)], 1.0)
    assert tr.objects(1.0)[0]["position"][0] == pytest.approx(0.0)


K = Intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)


def _view(yaw_rad: float) -> View:
    """A camera at the base origin looking along base +z, turned by *yaw_rad* about base y."""
    c, s_ = np.cos(yaw_rad), np.sin(yaw_rad)
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s_], [0, 1, 0], [-s_, 0, c]]
    return View(T, K, 0.1, 1.2)


def test_view_sees_points_in_its_frustum_and_depth_range():
    v = _view(0.0)
    assert v.sees((0.0, 0.0, 0.5)) and v.sees((0.2, 0.1, 0.6))
    assert not v.sees((0.0, 0.0, -0.5))          # behind the camera
    assert not v.sees((0.0, 0.0, 2.0))           # beyond depth_max
    assert not v.sees((0.5, 0.0, 0.5))           # projects to u = 920 > 640
    assert not _view(np.pi / 2).sees((0.0, 0.0, 0.5))


def test_out_of_view_track_stays_flagged_while_an_in_view_miss_expires():
    tr = Tracker(expiry_s=0.5, stale_s=0.2, out_of_view_expiry_s=5.0)
    near = Observation("swab", 0.9, (0.0, 0.0, 0.5), 0.5, 0.5, 0.0)
    far_left = Observation("pipettor", 0.9, (0.5, 0.0, 0.5), 0.5, 0.5, 0.0)   # outside the view below
    a, b = tr.update([near, far_left], 0.0, view=_view(0.0))
    (o_a, o_b) = tr.objects(0.1)
    assert o_a["visible"] and o_b["visible"] and not o_a["stale"]  # both just detected
    tr.update([], 0.3, view=_view(0.0))          # the swab is in view but missed; the pipettor is not in view
    objs = {o["id"]: o for o in tr.objects(0.3)}
    assert objs[a]["visible"] is True and objs[a]["stale"] is True
    assert objs[b]["visible"] is False and objs[b]["stale"] is True
    tr.update([], 0.6, view=_view(0.0))          # missed again
    objs = {o["id"]: o for o in tr.objects(1.0)}   # past expiry_s and missed twice: the swab is gone
    assert set(objs) == {b}
    assert {o["id"] for o in tr.objects(4.9)} == {b}
    assert tr.objects(5.1) == []                   # out_of_view_expiry_s
    # without a view (no pose) visibility is left as it was
    tr2 = Tracker(expiry_s=0.5)
    tr2.update([near], 0.0, view=_view(np.pi / 2))
    tr2.update([], 0.1, view=None)
    assert tr2.objects(0.1)[0]["visible"] is True


def test_camera_turning_back_rematches_a_faded_track():
    tr = Tracker(expiry_s=0.5, out_of_view_expiry_s=5.0)
    p = Observation("swab", 0.9, (0.0, 0.0, 0.5), 0.5, 0.5, 0.0)
    (a,) = tr.update([p], 0.0, view=_view(0.0))
    tr.update([], 0.2, view=_view(np.pi / 2))      # turned away
    assert tr.objects(2.0)[0]["visible"] is False
    (again,) = tr.update([Observation("swab", 0.8, (0.01, 0.0, 0.5), 0.5, 0.5, 2.5)], 2.5, view=_view(0.0))
    assert again == a and tr.objects(2.5)[0]["visible"] is True and tr.objects(2.5)[0]["stale"] is False
