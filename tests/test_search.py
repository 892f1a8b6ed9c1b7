"""The animeme graph: A* against Viterbi and exhaustive search, and the C2 joint cost."""

import itertools

import numpy as np
import pytest
from numpy.polynomial import polynomial as npoly

from dam.synthesis.search import astar, node_costs, select_modes, viterbi
from dam.model.animeme import joint_derivatives


def _random_graph(rng):
    n = int(rng.integers(1, 25))
    G = int(rng.integers(1, 5))
    unary = rng.exponential(1.0, (n, G)) * rng.choice([1.0, 100.0])
    n_modes = rng.integers(1, G + 1, size=n)
    unary[np.arange(G)[None, :] >= n_modes[:, None]] = np.inf
    pair = rng.exponential(1.0, (max(n - 1, 0), G, G)) * rng.choice([0.01, 1.0, 100.0])
    return unary, pair


def _exhaustive(unary, pair):
    n, G = unary.shape
    best = (np.inf, None)
    for path in itertools.product(range(G), repeat=n):
        c = sum(unary[j, g] for j, g in enumerate(path)) + sum(pair[j - 1, path[j - 1], path[j]] for j in range(1, n))
        if c < best[0]:
            best = (c, path)
    return np.array(best[1]), best[0]


def test_a_phone_without_modes_is_an_error():
    unary = np.array([[1.0, 2.0], [np.inf, np.inf]])
    with pytest.raises(ValueError, match="no complete path"):
        astar(unary, np.zeros((1, 2, 2)))


def test_astar_equals_viterbi_on_random_graphs():
    rng = np.random.default_rng(0)
    for _ in range(300):
        unary, pair = _random_graph(rng)
        p_a, c_a = astar(unary, pair)
        p_v, c_v = viterbi(unary, pair)
        np.testing.assert_allclose(c_a, c_v, rtol=1e-12)
        np.testing.assert_array_equal(p_a, p_v)
        assert np.isfinite(unary[np.arange(len(p_a)), p_a]).all()


def test_split_search_equals_viterbi():
    """Cutting the graph at single-mode phones changes nothing (many such phones here)."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        unary, pair = _random_graph(rng)
        unary[rng.random(len(unary)) < 0.5, 1:] = np.inf
        p_s, c_s = select_modes(unary, pair)
        p_v, c_v = viterbi(unary, pair)
        np.testing.assert_allclose(c_s, c_v, rtol=1e-12)
        np.testing.assert_array_equal(p_s, p_v)
    with pytest.raises(ValueError, match="no complete path"):
        select_modes(np.array([[np.inf]]), np.zeros((0, 1, 1)))


def test_viterbi_equals_exhaustive_search_on_small_graphs():
    rng = np.random.default_rng(1)
    for _ in range(60):
        unary, pair = _random_graph(rng)
        unary, pair = unary[:6], pair[:5]
        p_e, c_e = _exhaustive(unary, pair)
        p_v, c_v = viterbi(unary, pair)
        np.testing.assert_allclose(c_v, c_e, rtol=1e-12)
        np.testing.assert_array_equal(p_v, p_e)


def test_joint_cost_is_the_c2_mismatch_in_absolute_time():
    rng = np.random.default_rng(2)
    coef = rng.normal(size=(4, 2, 4))                         # 4 units, 2 controls, cubic
    start, end = joint_derivatives(coef)
    table = np.array([[0, 1], [2, 3], [1, 0]])                 # 3 phones, 2 modes each
    d = np.array([0.08, 0.15, 0.05])
    cost = np.array([[0.1, 2.0], [0.5, 0.3], [1.0, 1.0]])
    unary, pair = node_costs(table, cost, d, start, end, w_c=1000.0, w_s=2.0, time_unit=0.01)
    np.testing.assert_allclose(unary, 1000.0 * cost)
    for j in (1, 2):
        for g0 in range(2):
            for g1 in range(2):
                a, b = coef[table[j - 1, g0]], coef[table[j, g1]]
                expect = 0.0
                for k in range(2):
                    for r in range(3):
                        left = npoly.polyval(1.0, npoly.polyder(a[k], r)) / (d[j - 1] / 0.01) ** r
                        right = npoly.polyval(0.0, npoly.polyder(b[k], r)) / (d[j] / 0.01) ** r
                        expect += (left - right) ** 2
                np.testing.assert_allclose(pair[j - 1, g0, g1], 2.0 * expect, rtol=1e-10)
