"""One span of a session → the rows of one or more episodes: every column at every grid time,
and for each camera which recorded frame each row shows (resample.py says how)."""

from __future__ import annotations

import dataclasses

import numpy as np

from grasplook.trials.lerobot import features as F
from grasplook.trials.lerobot import resample
from grasplook.trials.lerobot.episodes import Span, engaged_intervals
from grasplook.trials.lerobot.errors import StreamGapError
from grasplook.trials.lerobot.streams import Series, SessionStreams

GAP_POLICIES = ("refuse", "split")


@dataclasses.dataclass
class EpisodePlan:
    """``grid_s`` (K,) session clock, s; ``vectors[name]`` (K, D) float32 in features.VECTOR_NAMES
    order; ``frames[camera]`` (K,) the ordinal (streams.frames_t_s order) of the frame each row shows;
    ``part``: which piece of a span cut at gaps (0 when whole)."""

    span: Span
    part: int
    grid_s: np.ndarray
    vectors: dict[str, np.ndarray]
    frames: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.grid_s)


@dataclasses.dataclass(frozen=True)
class SpanRequest:
    fps: int
    cameras: tuple[str, ...]
    max_gap_s: float
    on_gap: str = "refuse"
    min_frames: int = 2


def _take(series: Series, index: np.ndarray, columns: slice, fill: float = 0.0) -> np.ndarray:
    if len(series) == 0:
        return np.full((len(index), columns.stop - columns.start), fill)
    rows = series.values[np.clip(index, 0, None), columns].copy()
    rows[index < 0] = series.values[0, columns]  # before the first sample: the first (gripper, handle)
    return np.nan_to_num(rows, nan=fill)


def _engagement(streams: SessionStreams, grid_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(engaged (K,) bool, engaged since (K,) s, -inf where not engaged)."""
    engaged = np.zeros(len(grid_s), dtype=bool)
    since = np.full(len(grid_s), -np.inf)
    for a, b in engaged_intervals(streams):
        inside = (grid_s >= a) & (grid_s < b)
        engaged |= inside
        since[inside] = a
    return engaged, since


def columns(streams: SessionStreams, grid_s: np.ndarray) -> dict[str, np.ndarray]:
    """Every vector column at the grid times (the rules: features.py)."""
    robot_i = resample.at_or_before(streams.robot.t_s, grid_s)
    q_rad = _take(streams.robot, robot_i, slice(0, 6))
    tcp = _take(streams.robot, robot_i, slice(6, 12))
    grip_i = resample.at_or_before(streams.gripper.t_s, grid_s)
    command, position = _take(streams.gripper, grip_i, slice(0, 1)), _take(streams.gripper, grip_i, slice(1, 2))
    engaged, since = _engagement(streams, grid_s)
    cmd_i = resample.at_or_before(streams.commands.t_s, grid_s)
    q_target = _take(streams.commands, cmd_i, slice(0, 6))
    cmd_t = streams.commands.t_s[np.clip(cmd_i, 0, None)] if len(streams.commands) else np.full(len(grid_s), -np.inf)
    sent = engaged & (cmd_i >= 0) & (cmd_t >= since)  # a target sent during this engagement
    action_q = np.where(sent[:, None], q_target, q_rad)
    hap_i = resample.at_or_before(streams.haptic.t_s, grid_s)
    handle = _take(streams.haptic, hap_i, slice(0, 4))
    force = _take(streams.haptic, hap_i, slice(4, 8))
    following = engaged & (_take(streams.haptic, hap_i, slice(9, 10))[:, 0] > 0.5)
    vectors = {
        F.STATE: np.hstack([q_rad, position]),
        F.ACTION: np.hstack([action_q, command]),
        F.TCP_POSE: tcp,
        F.HANDLE: handle,
        F.FLAGS: np.stack([engaged, following], axis=1).astype(np.float64),
        F.FORCE: force,
    }
    return {name: v.astype(np.float32) for name, v in vectors.items()}


def _gap_text(streams: SessionStreams, span: Span, stream: str, gap: resample.Gap, grid_s: np.ndarray,
              request: SpanRequest) -> str:
    t0 = streams.start_s
    at = f"{grid_s[gap.first] - t0:.3f} s into the session ({grid_s[gap.first] - grid_s[0]:.3f} s into the episode)"
    if gap.from_s is None:
        what = (f"has no sample before {gap.to_s - t0:.3f} s into the session" if gap.to_s is not None
                else "has no sample at all")
    elif gap.to_s is None:
        what = f"stops at {gap.from_s - t0:.3f} s into the session, before the episode ends"
    else:
        what = (f"has a {1000 * (gap.to_s - gap.from_s):.0f} ms gap from {gap.from_s - t0:.3f} s "
                f"to {gap.to_s - t0:.3f} s")
    return (f"{span.describe()}: {stream} {what}; first row affected at {at}; "
            f"--max-gap-ms is {request.max_gap_s * 1000:g}")


def plan_span(streams: SessionStreams, span: Span, request: SpanRequest, notes: list[str]) -> list[EpisodePlan]:
    """The episodes of one span: one, or (``on_gap`` split) one per stretch without a gap."""
    grid_s = resample.grid_times(span.start_s, span.stop_s, request.fps)
    checks: list[tuple[str, np.ndarray, np.ndarray]] = []
    robot_i = resample.at_or_before(streams.robot.t_s, grid_s)
    checks.append(("robot state", streams.robot.t_s,
                   resample.ok_at_or_before(streams.robot.t_s, grid_s, robot_i, request.max_gap_s)))
    ordinals: dict[str, np.ndarray] = {}
    for camera in request.cameras:
        t_file = streams.frames_t_s.get(camera, np.empty(0))
        order = np.argsort(t_file, kind="stable")
        t_sorted = t_file[order]
        idx = resample.nearest(t_sorted, grid_s)
        ordinals[camera] = order[np.clip(idx, 0, None)] if len(order) else idx
        checks.append((f"camera {camera!r}", t_sorted, resample.ok_nearest(t_sorted, grid_s, idx, request.max_gap_s)))
    ok = np.logical_and.reduce([c[2] for c in checks])
    if not ok.all():
        texts = [_gap_text(streams, span, name, resample.gaps(t, grid_s, good)[0], grid_s, request)
                 for name, t, good in checks if not good.all()]
        if request.on_gap == "refuse":
            raise StreamGapError("; ".join(texts) + ". Pass --on-gap split to cut the episode at gaps"
                                 + (", or --cameras to leave a camera out" if request.cameras else ""))
        notes.extend(f"split: {t}" for t in texts)
    vectors = columns(streams, grid_s)
    plans = []
    for part, (first, last) in enumerate(resample.runs(ok)):
        n = last - first + 1
        if n < request.min_frames:
            notes.append(f"{span.describe()}: a {n}-frame piece between gaps left out "
                         f"(shorter than {request.min_frames} frames)")
            continue
        rows = slice(first, last + 1)
        plans.append(EpisodePlan(span, part, grid_s[rows], {k: v[rows] for k, v in vectors.items()},
                                 {c: o[rows] for c, o in ordinals.items()}))
    return plans
