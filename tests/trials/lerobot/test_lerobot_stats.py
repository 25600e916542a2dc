"""Feature and image statistics, aggregated over episodes as lerobot does (stats.py)."""

import numpy as np

from grasplook.trials.lerobot import stats


def test_vector_stats_shapes_and_values():
    values = np.arange(20, dtype=np.float32).reshape(10, 2)
    s = stats.vector_stats(values)
    np.testing.assert_array_equal(s["min"], [0, 1])
    np.testing.assert_array_equal(s["max"], [18, 19])
    np.testing.assert_allclose(s["std"], values.std(axis=0))
    np.testing.assert_allclose(s["q50"], [8, 9])  # the ⌈qN⌉-th value, as lerobot's histogram gives
    assert s["count"].tolist() == [10]
    gap = stats.vector_stats(np.array([0.0] + [10.0] * 9))  # a column that jumps: lerobot's q10 is 0,
    np.testing.assert_array_equal(gap["q10"], [0.0])        # numpy's linear interpolation would say 9
    scalar = stats.vector_stats(np.arange(5))
    assert scalar["mean"].shape == (1,) and scalar["q99"].shape == (1,)
    single = stats.vector_stats(np.array([[3.0, 4.0]]))
    np.testing.assert_array_equal(single["q01"], single["mean"])  # lerobot: too few rows for quantiles


def test_aggregate_is_exact_for_min_max_mean_std():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, 1, (50, 3)), rng.normal(2, 3, (7, 3))
    agg = stats.aggregate([{"x": stats.vector_stats(a)}, {"x": stats.vector_stats(b)}])["x"]
    both = np.vstack([a, b])
    np.testing.assert_allclose(agg["mean"], both.mean(axis=0))
    np.testing.assert_allclose(agg["std"], both.std(axis=0))
    np.testing.assert_allclose(agg["min"], both.min(axis=0))
    assert agg["count"].tolist() == [57]
    weighted = (50 * stats.vector_stats(a)["q90"] + 7 * stats.vector_stats(b)["q90"]) / 57
    np.testing.assert_allclose(agg["q90"], weighted)  # lerobot's count-weighted quantiles


def test_image_stats_are_per_channel_in_unit_range():
    frames = [np.dstack([np.full((4, 4), v, np.uint8) for v in (0, 128, 255)])] * 3
    s = stats.image_stats(frames)
    assert s["mean"].shape == (3, 1, 1) and s["count"].tolist() == [3]
    np.testing.assert_allclose(s["mean"].ravel(), [0.0, 128 / 255, 1.0])


def test_sampling_and_shrinking_follow_lerobot():
    assert stats.sample_indices(50).tolist() == list(range(50))
    idx = stats.sample_indices(1000)
    assert len(idx) == 177 and idx[0] == 0 and idx[-1] == 999
    assert stats.shrink_for_stats(np.zeros((480, 640, 3))).shape == (120, 160, 3)  # stride 4
    assert stats.shrink_for_stats(np.zeros((240, 299, 3))).shape == (240, 299, 3)
