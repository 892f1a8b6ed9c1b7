"""crossmap.maths.smoothing: bad input, the banded smoother against a sparse solve, GCV against the exact
hat-matrix trace, and head-pose smoothing."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sl
from scipy.spatial.transform import Rotation

from crossmap.errors import CrossmapError
from crossmap.maths.poses import HeadPoses, smooth_poses
from crossmap.maths.smoothing import difference_gram, gcv_smoothing, minimize_log_grid, whittaker_smooth


def _second_difference(n):
    return sp.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n)).tocsc()


def test_difference_gram_is_the_band_of_the_dense_product():
    for n in (1, 2, 3, 4, 7, 12):
        for order in (1, 2, 3):
            D = np.diff(np.eye(n), n=order, axis=0)        # the order-th difference, (n - order, n)
            dense = D.T @ D if len(D) else np.zeros((n, n))
            G = difference_gram(n, order)
            assert G.shape == (order + 1, n)
            for b in range(order + 1):
                want = np.zeros(n)
                want[:max(n - b, 0)] = np.diagonal(dense, -b)
                np.testing.assert_array_equal(G[b], want)


def test_minimize_log_grid_refines_between_grid_points():
    x = minimize_log_grid(lambda v: (v - 1.234) ** 2, np.linspace(-6, 6, 13), xatol=1e-4)
    assert abs(x - 1.234) < 1e-3
    # a minimum on the grid's edge stays inside the grid
    assert minimize_log_grid(lambda v: v, np.linspace(0, 3, 4)) == pytest.approx(0.0, abs=0.02)


def test_bad_input():
    with pytest.raises(CrossmapError, match="finite samples"):
        whittaker_smooth([1.0, np.nan, 2.0, 3.0])
    with pytest.raises(CrossmapError, match="s must be a finite number >= 0"):
        whittaker_smooth(np.ones(10), -1.0)
    z, s = whittaker_smooth([1.0, 2.0, 4.0])  # too short to smooth: unchanged
    np.testing.assert_array_equal(z, [1.0, 2.0, 4.0])


def test_matches_a_sparse_solve_and_keeps_straight_lines():
    rng = np.random.default_rng(0)
    n = 300
    y = np.column_stack([np.sin(np.linspace(0, 7, n)) + 0.1 * rng.standard_normal(n), rng.standard_normal(n)])
    D = _second_difference(n)
    z, s = whittaker_smooth(y, 25.0)
    for j in range(2):
        ref = sl.spsolve((sp.eye(n) + 25.0 * (D.T @ D)).tocsc(), y[:, j])
        np.testing.assert_allclose(z[:, j], ref, atol=1e-10)
    line = 3.0 + 0.5 * np.arange(n)
    np.testing.assert_allclose(whittaker_smooth(line, 1e6)[0], line, atol=1e-6)  # no pull at the ends
    np.testing.assert_allclose(whittaker_smooth(y.T, 25.0, axis=1)[0], z.T)


def test_gcv_choice_is_near_the_exact_gcv_minimum():
    rng = np.random.default_rng(1)
    n = 150
    truth = np.sin(np.linspace(0, 5, n))
    y = truth + 0.05 * rng.standard_normal(n)
    D = (_second_difference(n).T @ _second_difference(n)).toarray()

    def exact_gcv(s):
        H = np.linalg.inv(np.eye(n) + s * D)
        r = y - H @ y
        return n * (r @ r) / (n - np.trace(H)) ** 2

    grid = np.logspace(-2, 6, 33)
    best = grid[np.argmin([exact_gcv(s) for s in grid])]
    s = gcv_smoothing(y)
    assert abs(np.log10(s / best)) < 0.5, (s, best)
    assert exact_gcv(s) <= 1.05 * exact_gcv(best)
    z, _ = whittaker_smooth(y)
    assert np.sqrt(np.mean((z - truth) ** 2)) < 0.5 * 0.05


def test_smooth_poses_removes_pose_noise():
    rng = np.random.default_rng(2)
    n = 600
    t = np.arange(n) / 60.0
    angles = np.column_stack([2.0 * np.sin(0.7 * t), 1.5 * np.sin(0.3 * t + 1), np.sin(0.5 * t)])
    R_true = Rotation.from_euler("YXZ", angles, degrees=True)
    t_true = np.column_stack([3 * np.sin(0.4 * t), np.cos(0.2 * t), np.zeros(n)]) + [0, 1650, 0]
    noisy = HeadPoses((Rotation.from_rotvec(rng.normal(scale=0.002, size=(n, 3))) * R_true).as_matrix(),
                      t_true + rng.normal(scale=0.1, size=(n, 3)))
    smoothed = smooth_poses(noisy)
    angle = lambda R: np.linalg.norm((Rotation.from_matrix(R) * R_true.inv()).as_rotvec(), axis=1)
    assert np.sqrt(np.mean(angle(smoothed.R) ** 2)) < 0.25 * np.sqrt(np.mean(angle(noisy.R) ** 2))
    assert np.sqrt(np.mean((smoothed.t - t_true) ** 2)) < 0.25 * 0.1
    np.testing.assert_allclose(np.linalg.det(smoothed.R), 1.0)


def test_hat_trace_is_the_exact_trace():
    from crossmap.maths.smoothing import _whittaker

    for n, s in [(5, 0.3), (40, 7.0), (200, 1e4)]:
        D = (_second_difference(n).T @ _second_difference(n)).toarray()
        H = np.linalg.inv(np.eye(n) + s * D)
        y = np.random.default_rng(n).standard_normal(n)
        z, trace = _whittaker(y, difference_gram(n, 2), s)
        assert trace == pytest.approx(np.trace(H), rel=1e-10)
        np.testing.assert_allclose(z, H @ y, atol=1e-10)
