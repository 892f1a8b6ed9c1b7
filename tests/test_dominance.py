"""Dominance, the sparse frame-phone pattern and the normalized concatenation."""

import numpy as np
import pytest

from dam.model import dominance as dm
from dam.model.dense import concatenate_dense
from dam.model.animeme import animeme

from fixtures import phone_sequence


def _sparse_fit(t, s, d, sigma, coef, **kw):
    dom = dm.dominance(t, s, d, sigma, **kw)
    return dm.concatenate(dom, dm.animeme_values(dom, coef))


# --- bad input -------------------------------------------------------------------------------

def test_pattern_rejects_extents_that_leave_a_frame_unseen():
    with pytest.raises(ValueError, match="sees no phone"):
        dm.frame_pattern(np.array([0.0, 1.0, 2.0]), np.array([0.0]), np.array([1.0]))


# --- pure functions --------------------------------------------------------------------------

def test_reach_radius_is_where_the_dominance_meets_the_cutoff():
    sigma = np.array([0.05, 0.3, 1.0, 2.5])
    for e in (1.0, 2.0, 3.0):
        r = dm.reach_radius(sigma, exponent=e)
        np.testing.assert_allclose(np.exp(-r ** e / (sigma ** 2 + dm.EPS)), dm.CUTOFF, rtol=1e-9)


def test_sparse_concatenation_equals_the_dense_pinned_formula():
    rng = np.random.default_rng(1)
    t, s, d = phone_sequence(rng)
    sigma = rng.uniform(0.25, 1.2, (len(s), 3))
    coef = rng.normal(size=(len(s), 3, 4))
    dense = concatenate_dense(t, s, d, sigma, coef)
    sparse = _sparse_fit(t, s, d, sigma, coef)
    # the dropped phones all have dominance < 1e-6 where the kept ones sum to O(1)
    np.testing.assert_allclose(sparse, dense, atol=1e-4 * np.abs(coef).sum(-1).max())
    dom = dm.dominance(t, s, d, sigma)
    assert dom.pattern.nnz < 0.5 * len(t) * len(s)


@pytest.mark.parametrize("exponent", [1.0, 2.0, 3.0])
def test_other_exponents_and_centres(exponent):
    rng = np.random.default_rng(2)
    t, s, d = phone_sequence(rng, 15)
    sigma = rng.uniform(0.4, 1.0, (len(s), 2))
    coef = rng.normal(size=(len(s), 2, 3))
    kw = dict(exponent=exponent, centre=0.3)
    np.testing.assert_allclose(_sparse_fit(t, s, d, sigma, coef, **kw),
                               concatenate_dense(t, s, d, sigma, coef, **kw), atol=1e-4)


def test_far_from_every_centre_a_frame_keeps_its_own_phone():
    """σ at its floor: every literal dominance underflows near phone edges; no frame may get 0/δ."""
    rng = np.random.default_rng(3)
    t, s, d = phone_sequence(rng, 12, lo=0.2, hi=0.8)
    sigma = np.full((len(s), 1), 1e-3)
    coef = rng.normal(size=(len(s), 1, 4))
    dom = dm.dominance(t, s, d, sigma)
    np.testing.assert_allclose(np.add.reduceat(dom.normalized, dom.pattern.indptr[:-1], axis=1).T, 1.0, atol=1e-9)
    C = dm.concatenate(dom, dm.animeme_values(dom, coef))[:, 0]
    assert np.isfinite(C).all()
    own = np.searchsorted(s, t, side="right") - 1
    u = (t - s[own]) / d[own]
    mid = np.abs(u - 0.5) < 0.4   # well inside a phone: the own phone's animeme alone
    np.testing.assert_allclose(C[mid], animeme(u[mid], coef[own[mid], 0]), atol=1e-9)
    # the literal formula gives 0/δ there
    dense = concatenate_dense(t, s, d, sigma, coef)[:, 0]
    assert np.any((dense == 0) & (np.abs(u - 0.5) > 0.45))


def test_a_frame_always_sees_the_strongest_of_its_phone_and_neighbours():
    rng = np.random.default_rng(4)
    t, s, d = phone_sequence(rng, 20)
    sigma = np.full((len(s), 1), 0.05)
    dom = dm.dominance(t, s, d, sigma)
    own = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(s) - 1)
    seen = {(int(i), int(j)) for i, j in zip(dom.pattern.rows, dom.pattern.cols)}
    for i, j in enumerate(own):
        near = [jj for jj in (j - 1, j, j + 1) if 0 <= jj < len(s)]
        logD = [-((t[i] - s[jj]) / d[jj] - 0.5) ** 2 / (0.05 ** 2 + dm.EPS) for jj in near]
        assert (i, near[int(np.argmax(logD))]) in seen


def test_phones_far_below_the_strongest_are_dropped():
    rng = np.random.default_rng(9)
    t, s, d = phone_sequence(rng, 30)
    sigma = rng.uniform(0.3, 2.0, (len(s), 1))
    dom = dm.dominance(t, s, d, sigma)
    top = np.maximum.reduceat(dom.normalized[0], dom.pattern.indptr[:-1])
    assert np.all(dom.normalized[0] >= dm.CUTOFF * top[dom.pattern.rows] * (1 - 1e-12))


def test_stacked_sequences_do_not_mix():
    rng = np.random.default_rng(5)
    parts = [phone_sequence(rng, n) for n in (8, 11)]
    sig = [rng.uniform(0.3, 2.0, (len(p[1]), 2)) for p in parts]
    coef = [rng.normal(size=(len(p[1]), 2, 4)) for p in parts]
    alone = [_sparse_fit(t, s, d, g, c) for (t, s, d), g, c in zip(parts, sig, coef)]
    shift = parts[0][0][-1] + 0.5            # takes 0.5 s apart: well inside each other's reach
    t = np.r_[parts[0][0], parts[1][0] + shift]
    s = np.r_[parts[0][1], parts[1][1] + shift]
    d = np.r_[parts[0][2], parts[1][2]]
    first = np.zeros(len(s), bool)
    first[[0, len(parts[0][1])]] = True
    ends = [parts[0][0][-1], parts[1][0][-1] + shift]
    dom = dm.dominance(t, s, d, np.vstack(sig), first=first, lo_edge=[0.0, shift], hi_edge=ends)
    C = dm.concatenate(dom, dm.animeme_values(dom, np.concatenate(coef)))
    np.testing.assert_allclose(C, np.vstack(alone), atol=1e-12)


def test_normalize_ignores_unseen_entries():
    pattern = dm.frame_pattern(np.array([0.0, 1.0]), np.array([-1.0, -1.0]), np.array([2.0, 2.0]))
    logD = np.array([[0.0, -np.inf, -800.0, -801.0]])
    w = dm.normalize(logD, pattern)
    np.testing.assert_allclose(w[0], [1.0, 0.0, 1 / (1 + np.exp(-1)), np.exp(-1) / (1 + np.exp(-1))])
