"""Object tracks: per-class nearest-neighbour association, ids, smoothing, expiry.

Each frame's detections (already in the base frame) are matched to the existing tracks of
the same class, greedily by distance, within ``match_radius_m``. A matched track takes the
observation through its own position filter; an unmatched detection starts a new track with
a fresh id; ids are never reused.

Visibility: each frame may come with its ``View`` (camera pose, intrinsics, depth range).
A track the frame's camera could see (its position projects inside the image, within the
depth range) but that no detection matched is ``visible`` and *missed*; it leaves once it has
been undetected for ``expiry_s`` and missed in at least ``expiry_misses`` frames since its
last detection: absence is what frames showed, not only time passing, so perception that
runs slowly (a busy host, a host stall) does not empty the twin between two frames that
both saw the object. A track outside the view (the camera moved away) is not ``visible``
and stays until ``out_of_view_expiry_s``, so that a client can fade it instead of dropping
it; that is also every track's limit when no frame comes at all. ``stale`` marks a track
not detected for longer than ``stale_s``. ``objects(now_s)`` gives the twin's
``objects`` entries (docs/protocol.md).
"""

from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from grasplook.vision.frames import Intrinsics
from grasplook.vision.runtime.filters import PassThrough, PositionFilter


@dataclass(frozen=True)
class Observation:
    """One located detection in one frame."""

    class_name: str
    score: float
    position_base_m: tuple[float, float, float]
    distance_bbox_m: float | None
    distance_mask_m: float | None
    t_s: float  # frame capture time


@dataclass(frozen=True)
class View:
    """Where the camera looked in one frame."""

    cam2base: np.ndarray          # 4x4
    intrinsics: Intrinsics
    depth_min_m: float = 0.1
    depth_max_m: float = 1.2
    margin_px: float = 4.0        # a point this near the image edge counts as outside

    def sees(self, position_base_m) -> bool:
        """Whether a base-frame point lies inside this view (no occlusion test)."""
        from grasplook.vision.deproject import project

        T = np.asarray(self.cam2base, dtype=np.float64)
        p = T[:3, :3].T @ (np.asarray(position_base_m, dtype=np.float64) - T[:3, 3])
        if not self.depth_min_m <= p[2] <= self.depth_max_m:
            return False
        u, v = project(self.intrinsics, p)
        k = self.intrinsics
        m = self.margin_px
        return bool(m <= u <= k.width - 1 - m and m <= v <= k.height - 1 - m)


@dataclass
class Track:
    id: int
    class_name: str
    score: float
    position_base_m: np.ndarray  # filtered
    raw_position_base_m: np.ndarray
    distance_bbox_m: float | None
    distance_mask_m: float | None
    first_seen_s: float
    last_seen_s: float
    hits: int = 1
    filter: PositionFilter = field(default_factory=PassThrough, repr=False)
    visible: bool = True    # inside the latest frame's view (see the module docstring)
    misses: int = 0         # frames since the last detection that saw it and did not match it


class Tracker:
    def __init__(self, match_radius_m: float = 0.05, expiry_s: float = 1.0, min_hits: int = 1,
                 filter_factory: Callable[[], PositionFilter] = PassThrough, stale_s: float = 0.5,
                 out_of_view_expiry_s: float = 30.0, expiry_misses: int = 2) -> None:
        self.match_radius_m = float(match_radius_m)
        self.expiry_s = float(expiry_s)
        self.expiry_misses = int(expiry_misses)
        self.min_hits = int(min_hits)
        self.stale_s = float(stale_s)
        self.out_of_view_expiry_s = max(float(out_of_view_expiry_s), self.expiry_s)
        self._filter_factory = filter_factory
        self._tracks: dict[int, Track] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    @property
    def tracks(self) -> list[Track]:
        with self._lock:
            return list(self._tracks.values())

    def update(self, observations: Iterable[Observation], now_s: float | None = None,
               view: View | None = None) -> list[int]:
        """Fold one frame's observations in; returns the track id given to each observation.

        *view*: the frame's camera view; unmatched tracks outside it become not visible
        (None: visibility unchanged)."""
        obs = list(observations)
        with self._lock:
            if now_s is not None:
                self._expire(now_s)
            assigned: list[int | None] = [None] * len(obs)
            pairs = []
            for i, o in enumerate(obs):
                p = np.asarray(o.position_base_m, dtype=np.float64)
                for tid, tr in self._tracks.items():
                    if tr.class_name != o.class_name:
                        continue
                    d = float(np.linalg.norm(tr.position_base_m - p))
                    if d <= self.match_radius_m:
                        pairs.append((d, i, tid))
            pairs.sort()
            used_tracks: set[int] = set()
            for _, i, tid in pairs:
                if assigned[i] is not None or tid in used_tracks:
                    continue
                assigned[i] = tid
                used_tracks.add(tid)
                self._fold(self._tracks[tid], obs[i])
            for tid, tr in self._tracks.items():
                if tid in used_tracks:
                    tr.visible = True
                    continue
                if view is not None:  # a frame without a pose located nothing: no evidence either way
                    tr.visible = view.sees(tr.position_base_m)
                    tr.misses += tr.visible
            for i, o in enumerate(obs):
                if assigned[i] is None:
                    assigned[i] = self._start(o)
            return [int(a) for a in assigned]  # type: ignore[arg-type]

    def _fold(self, tr: Track, o: Observation) -> None:
        if o.t_s < tr.last_seen_s:  # an older frame finished late: keep the newer state
            return
        raw = np.asarray(o.position_base_m, dtype=np.float64)
        tr.position_base_m = tr.filter(raw, o.t_s)
        tr.raw_position_base_m = raw
        tr.score = float(o.score)
        tr.distance_bbox_m = o.distance_bbox_m
        tr.distance_mask_m = o.distance_mask_m
        tr.last_seen_s = o.t_s
        tr.hits += 1
        tr.misses = 0

    def _start(self, o: Observation) -> int:
        tid = next(self._ids)
        f = self._filter_factory()
        raw = np.asarray(o.position_base_m, dtype=np.float64)
        self._tracks[tid] = Track(tid, o.class_name, float(o.score), f(raw, o.t_s), raw,
                                  o.distance_bbox_m, o.distance_mask_m, o.t_s, o.t_s, 1, f)
        return tid

    def _expire(self, now_s: float) -> None:
        def gone(tr: Track) -> bool:
            undetected_s = now_s - tr.last_seen_s
            if undetected_s > self.out_of_view_expiry_s:
                return True
            return tr.visible and undetected_s > self.expiry_s and tr.misses >= self.expiry_misses

        for tid in [tid for tid, tr in self._tracks.items() if gone(tr)]:
            del self._tracks[tid]

    def clear(self) -> None:
        with self._lock:
            self._tracks.clear()

    def objects(self, now_s: float) -> list[dict]:
        """Twin ``objects`` entries for the live tracks (expired ones are dropped first)."""
        with self._lock:
            self._expire(now_s)
            out = []
            for tr in sorted(self._tracks.values(), key=lambda t: t.id):
                if tr.hits < self.min_hits:
                    continue
                out.append({
                    "id": tr.id,
                    "class": tr.class_name,
                    "score": round(tr.score, 4),
                    "position": [round(float(c), 5) for c in tr.position_base_m],
                    "distance_bbox": None if tr.distance_bbox_m is None else round(tr.distance_bbox_m, 5),
                    "distance_mask": None if tr.distance_mask_m is None else round(tr.distance_mask_m, 5),
                    "age": round(max(0.0, now_s - tr.last_seen_s), 4),
                    "visible": tr.visible,
                    "stale": (now_s - tr.last_seen_s) > self.stale_s,
                })
            return out
