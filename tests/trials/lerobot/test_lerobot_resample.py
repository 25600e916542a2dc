"""The fps grid, at-or-before and nearest sampling, and gaps (grasplook/trials/lerobot/resample.py)."""

import numpy as np

from grasplook.trials.lerobot import resample


def test_grid_includes_the_stop_when_it_falls_on_the_grid():
    np.testing.assert_allclose(resample.grid_times(10.0, 10.1, 30), 10.0 + np.arange(4) / 30)
    assert len(resample.grid_times(10.0, 10.0999, 30)) == 3
    assert len(resample.grid_times(5.0, 5.0, 30)) == 1


def test_at_or_before_never_takes_a_later_sample():
    t = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(resample.at_or_before(t, np.array([0.5, 1.0, 1.999, 3.0, 9.0])), [-1, 0, 0, 2, 2])


def test_nearest_prefers_the_earlier_on_a_tie_and_handles_the_ends():
    t = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(resample.nearest(t, np.array([0.0, 1.4, 1.5, 1.6, 5.0])), [0, 0, 0, 1, 2])
    np.testing.assert_array_equal(resample.nearest(np.empty(0), np.array([1.0])), [-1])


def test_gap_rules_agree_for_both_kinds_of_stream():
    t = np.array([0.0, 0.05, 0.10, 0.35, 0.40])  # a 250 ms gap from 0.10 to 0.35
    grid = np.arange(0, 0.41, 0.05)
    ok_state = resample.ok_at_or_before(t, grid, resample.at_or_before(t, grid), 0.1)
    ok_frame = resample.ok_nearest(t, grid, resample.nearest(t, grid), 0.1)
    np.testing.assert_array_equal(ok_state, [1, 1, 1, 1, 1, 0, 0, 1, 1])
    np.testing.assert_array_equal(ok_frame, [1, 1, 1, 1, 0, 0, 1, 1, 1])  # 50 ms away: still within
    (gap,) = resample.gaps(t, grid, ok_frame)
    assert (gap.first, gap.last, gap.from_s, gap.to_s) == (4, 5, 0.10, 0.35)
    assert abs(gap.length_s - 0.25) < 1e-12
    assert not resample.ok_at_or_before(t, np.array([-0.01]), np.array([-1]), 0.1).any()  # before the first


def test_runs():
    assert resample.runs(np.array([1, 1, 0, 1, 0, 0, 1], bool)) == [(0, 1), (3, 3), (6, 6)]
    assert resample.runs(np.zeros(3, bool)) == []
