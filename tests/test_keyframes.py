"""Keyframe reduction against exhaustive search: the kept keys reproduce every sample, each is the
farthest reach of the one before, and the count is near the true minimum."""

import itertools

import numpy as np
import pytest

from crossmap.errors import CrossmapError
from crossmap.io.keyframes import reduce_keyframes


def _max_error(t, Y, keep):
    Y = Y.reshape(len(t), -1)
    return max(np.abs(np.interp(t, t[keep], Y[keep, c]) - Y[:, c]).max() for c in range(Y.shape[1]))


def _fewest_by_exhaustion(t, Y, tol):
    n = len(t)
    for k in range(n - 1):
        for middle in itertools.combinations(range(1, n - 1), k):
            keep = np.array((0, *middle, n - 1))
            if _max_error(t, Y, keep) <= tol:
                return len(keep)


# -- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("tol", [-0.1, np.nan, np.inf, "0.1", None, True])
def test_tolerance_must_be_a_number_at_least_zero(tol):
    with pytest.raises(CrossmapError, match="tol must be a tolerance >= 0"):
        reduce_keyframes([0, 1, 2], [0, 1, 2], tol)


def test_bad_samples():
    with pytest.raises(CrossmapError, match="strictly increasing"):
        reduce_keyframes([0, 1, 1], [0, 1, 2], 0.1)
    with pytest.raises(CrossmapError, match="t must be .n.. and Y"):
        reduce_keyframes([0, 1, 2], [0, 1], 0.1)
    with pytest.raises(CrossmapError, match="finite"):
        reduce_keyframes([0, 1, 2], [0, np.nan, 2], 0.1)
    with pytest.raises(CrossmapError, match="no samples"):
        reduce_keyframes([], [], 0.1)


# -- ground truth ---------------------------------------------------------------------------
def _fits(t, Y, i, j, tol):
    return _max_error(t[i:j + 1], Y.reshape(len(t), -1)[i:j + 1], np.array([0, j - i])) <= tol


def test_keys_against_exhaustive_search():
    rng = np.random.default_rng(7)
    excess = []
    for _ in range(150):
        n, m = int(rng.integers(3, 11)), int(rng.integers(1, 3))
        t = np.cumsum(rng.uniform(0.5, 1.5, n))
        Y = np.cumsum(rng.normal(size=(n, m)), axis=0) * rng.uniform(0.1, 1.0)
        tol = rng.uniform(0.05, 0.8)
        keep = reduce_keyframes(t, Y, tol)
        assert keep[0] == 0 and keep[-1] == n - 1 and (np.diff(keep) > 0).all()
        assert _max_error(t, Y, keep) <= tol                  # every dropped sample is reproduced
        for i, j in zip(keep[:-1], keep[1:]):                 # each key is the farthest reach
            assert _fits(t, Y, i, j, tol)
            assert not any(_fits(t, Y, i, k, tol) for k in range(j + 1, n))
        fewest = _fewest_by_exhaustion(t, Y, tol)
        assert len(keep) >= fewest
        excess.append(len(keep) - fewest)
    assert np.mean(np.array(excess) == 0) > 0.9 and max(excess) <= 1, excess


def test_farthest_reach_is_not_always_the_minimum():
    # from 0 the farthest fitting segment ends at 2, which then needs 3 and 4; 0, 1, 4 also fits
    t, y = np.arange(5.0), np.array([-0.1, 0.0, 0.1, -0.1, 0.0])
    np.testing.assert_array_equal(reduce_keyframes(t, y, 0.11), [0, 2, 3, 4])
    assert _max_error(t, y, np.array([0, 1, 4])) <= 0.11


def test_piecewise_linear_comes_back_as_its_corners():
    t = np.arange(240) / 60
    corners = [0, 30, 55, 56, 130, 200, 239]
    y = np.interp(np.arange(240), corners, [0.0, 1.0, 0.2, 0.9, 0.9, 0.0, 0.3])
    np.testing.assert_array_equal(reduce_keyframes(t, y, 1e-6), corners)
    np.testing.assert_array_equal(reduce_keyframes(t * 24, y, 1e-6), corners)  # same keys in frames


def test_columns_share_one_key_set():
    t = np.arange(100.0)
    a = np.interp(t, [0, 40, 99], [0, 1, 0])
    b = np.interp(t, [0, 70, 99], [0, 1, 1])
    np.testing.assert_array_equal(reduce_keyframes(t, np.column_stack([a, b]), 1e-9), [0, 40, 70, 99])
    np.testing.assert_array_equal(reduce_keyframes(t, np.column_stack([a, np.full(100, 0.3)]), 1e-9), [0, 40, 99])


def test_constant_short_and_smooth_curves():
    np.testing.assert_array_equal(reduce_keyframes(np.arange(500.0), np.zeros(500), 0.0), [0, 499])
    np.testing.assert_array_equal(reduce_keyframes([0.0], [1.0], 0.1), [0])
    np.testing.assert_array_equal(reduce_keyframes([0.0, 1.0], [1.0, 5.0], 0.1), [0, 1])
    t = np.arange(600) / 60
    y = np.sin(2 * np.pi * 0.7 * t) ** 2
    for tol in (1e-2, 1e-3, 1e-4):
        keep = reduce_keyframes(t, y, tol)
        assert _max_error(t, y, keep) <= tol
    assert len(reduce_keyframes(t, y, 1e-2)) < len(reduce_keyframes(t, y, 1e-4)) < 600
