"""Resampling onto a dataset's fixed-rate grid, and where a stream leaves a gap. Pure numpy.

lerobot stores one synchronous snapshot per ``1 / fps``: row ``k`` of an episode is the world
at ``grid_s[k] = start_s + k / fps``. Our streams have their own times, so each is sampled:

- state-like streams (robot state, gripper, haptic, commands): the newest sample *at or
  before* the grid time — what the daemon knew at that moment, never a later value;
- camera frames: the frame whose capture time is *nearest* the grid time.

A stream has a gap where two consecutive samples are more than ``max_gap_s`` apart. A grid
time inside such a gap (or before a stream's first sample) is *bad*: for an at-or-before
stream the sample is older than ``max_gap_s``; for a nearest stream the nearest frame is
farther than ``max_gap_s / 2`` (both mean: the samples around it are more than
``max_gap_s`` apart).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def grid_times(start_s: float, stop_s: float, fps: int) -> np.ndarray:
    """(K,) s: ``start_s + k / fps`` for every k with the time at most ``stop_s`` (K ≥ 1)."""
    n = int(math.floor((stop_s - start_s) * fps + 1e-9)) + 1
    return start_s + np.arange(max(n, 1), dtype=np.float64) / fps


def at_or_before(sample_t_s: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """(K,) int: index of the newest sample with time ≤ each grid time; -1 where there is none.
    ``sample_t_s`` sorted ascending."""
    return np.searchsorted(sample_t_s, grid_s, side="right") - 1


def nearest(sample_t_s: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """(K,) int: index of the sample nearest each grid time (the earlier on a tie); -1 when
    there are no samples. ``sample_t_s`` sorted ascending."""
    if len(sample_t_s) == 0:
        return np.full(len(grid_s), -1, dtype=np.int64)
    after = np.clip(np.searchsorted(sample_t_s, grid_s, side="left"), 0, len(sample_t_s) - 1)
    before = np.clip(after - 1, 0, len(sample_t_s) - 1)
    take_before = np.abs(grid_s - sample_t_s[before]) <= np.abs(sample_t_s[after] - grid_s)
    return np.where(take_before, before, after).astype(np.int64)


def ok_at_or_before(sample_t_s: np.ndarray, grid_s: np.ndarray, index: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(K,) bool: the at-or-before sample exists and is at most ``max_gap_s`` old."""
    safe = np.clip(index, 0, None)
    age = grid_s - sample_t_s[safe] if len(sample_t_s) else np.full(len(grid_s), np.inf)
    return (index >= 0) & (age <= max_gap_s + 1e-9)


def ok_nearest(sample_t_s: np.ndarray, grid_s: np.ndarray, index: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(K,) bool: the nearest sample is at most ``max_gap_s / 2`` away."""
    if len(sample_t_s) == 0:
        return np.zeros(len(grid_s), dtype=bool)
    return np.abs(sample_t_s[index] - grid_s) <= max_gap_s / 2 + 1e-9


@dataclasses.dataclass(frozen=True)
class Gap:
    """A stretch of bad grid times: rows ``first`` … ``last`` (inclusive) and the stream's samples
    around it, ``from_s`` (the last sample before; None: none) to ``to_s`` (the first after; None)."""

    first: int
    last: int
    from_s: float | None
    to_s: float | None

    @property
    def length_s(self) -> float | None:
        return None if self.from_s is None or self.to_s is None else self.to_s - self.from_s


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The (first, last) index pairs, inclusive, of every run of True in a (K,) bool array."""
    padded = np.concatenate(([False], mask.astype(bool), [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def gaps(sample_t_s: np.ndarray, grid_s: np.ndarray, ok: np.ndarray) -> list[Gap]:
    """The stretches where ``ok`` is False, with the samples bounding each."""
    out = []
    for first, last in runs(~ok):
        i_before = int(np.searchsorted(sample_t_s, grid_s[first], side="right")) - 1
        i_after = int(np.searchsorted(sample_t_s, grid_s[last], side="left"))
        out.append(Gap(first, last, float(sample_t_s[i_before]) if i_before >= 0 else None,
                       float(sample_t_s[i_after]) if i_after < len(sample_t_s) else None))
    return out
