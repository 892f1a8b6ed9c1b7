"""The control prior (crossmap.solve.prior): bad input, its rows against the Gaussian's exponent, the
antagonist rows, the rows a solve gains (and the data rows an emphasis adds), and the shipped default."""

import numpy as np
import pytest

from crossmap import solve as S
from crossmap.characters import load_character
from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError, CurvesError
from crossmap.mapper import CrossMapper
from crossmap.solve.prior import (ANTAGONISTS, ControlPrior, antagonist_rows, default_prior, determined_rows,
                                  emphasis_rows, emphasized, fit_prior, noise_variance, prior_rows, with_prior)


def test_prior_bad_input():
    with pytest.raises(CurvesError, match="at least one"):
        fit_prior([])
    with pytest.raises(CurvesError, match="share no control"):
        fit_prior([Curves(np.zeros((3, 1)), ["a"], 25.0), Curves(np.zeros((3, 1)), ["b"], 25.0)])
    with pytest.raises(CurvesError, match="no control moves"):
        fit_prior([Curves(np.zeros((5, 2)), ["a", "b"], 25.0)])
    with pytest.raises(CrossmapError, match="not a control prior"):
        ControlPrior.from_dict({"format": "crossmap-curves"})
    with pytest.raises(CrossmapError, match="'prior' parameter of CrossMapper must be a str among .* or an instance"):
        CrossMapper(rig=load_character("moss"), prior="yes").fit(None)
    with pytest.raises(CrossmapError, match=r"'antagonists' parameter .* must be a float in the range \[0.0, inf\)"):
        CrossMapper(rig=load_character("moss"), antagonists=-1.0).fit(None)


def test_prior_rows_are_the_gaussian_exponent():
    rng = np.random.default_rng(0)
    W = rng.normal(size=(400, 3)) @ rng.normal(size=(3, 3)) + [0.2, 0.5, 0.1]
    prior = fit_prior([Curves(np.column_stack([W, np.zeros(400)]), ["a", "b", "c", "still"], 25.0)])
    assert prior.controls == ("a", "b", "c")          # a control that never moves says nothing
    assert ControlPrior.from_dict(prior.to_dict()).controls == prior.controls
    P, p = prior_rows(prior, ["c", "x", "a", "b"])
    assert P.shape == (3, 4) and np.all(P[:, 1] == 0)
    w = rng.normal(size=4)
    d = w[[2, 3, 0]] - prior.mean
    assert np.sum((P @ w - p) ** 2) == pytest.approx(d @ np.linalg.solve(prior.cov, d))
    assert noise_variance(np.array([[1.0, -1.0, np.nan, np.nan, np.nan, np.nan]]), 1) == pytest.approx(2.0)


def test_antagonist_rows_hold_the_pairs_product():
    controls = ["jawOpen", "mouthClose", "mouthPress", "other"]
    R = antagonist_rows(controls)
    assert len(R) == sum(a in controls and b in controls for a, b in ANTAGONISTS) == 2
    w = np.array([0.8, 0.6, 0.1, 0.9])
    assert np.sum((R @ w) ** 2) == pytest.approx((0.8 + 0.6) ** 2 + (0.8 + 0.1) ** 2)
    assert np.all(R[:, 3] == 0)


def test_with_prior_adds_rows_weighted_by_the_noise_variance():
    """The solve gains the terms' rows times sqrt(weight * noise variance), padded to whole markers."""
    rng = np.random.default_rng(1)
    A = rng.normal(size=(12, 3))
    Y = rng.uniform(0.2, 0.6, size=(5, 3)) @ A.T + 0.01 * rng.standard_normal((5, 12))
    data = S.precompute(A, np.zeros(3), np.ones(3))
    P, p = np.eye(3)[:2], np.array([0.5, 0.1])
    R = np.array([[1.0, 0.0, 1.0]])
    A2, Y2 = with_prior(data, A, Y, [(P, p, 2.0, None), (R, np.zeros(1), 0.5, None)])
    var = noise_variance(S.solve_frames(data, Y).w @ A.T - Y, 3)
    assert A2.shape == (15, 3) and Y2.shape == (5, 15)          # 3 rows padded to one marker
    np.testing.assert_allclose(A2[12:14], np.sqrt(2.0 * var) * P)
    np.testing.assert_allclose(A2[14], np.sqrt(0.5 * var) * R[0])
    np.testing.assert_allclose(Y2[:, 12:14], np.tile(np.sqrt(2.0 * var) * p, (5, 1)))
    assert np.all(Y2[:, 14] == 0)
    A4, _ = with_prior(data, A, Y, [(np.eye(3)[:1], np.zeros(1), 1.0, None)])
    assert np.all(A4[13:] == 0) and len(A4) == 15


def test_emphasized_rows_read_coordinate_differences_as_whole_markers():
    """Each emphasis block is one marker's three rows: the weighted difference, then zeros; unseen
    in a frame where a marker it reads is (the solver takes a marker whole)."""
    rng = np.random.default_rng(3)
    A, Y = rng.normal(size=(12, 2)), rng.normal(size=(4, 12))
    Y[1, 6:9] = np.nan                                            # marker 2 lost in frame 1
    E = emphasis_rows([(0, 1, 1), (2, 3, 0)], 4)
    A2, Y2 = emphasized(A, Y, E, 3.0)
    assert A2.shape == (18, 2) and Y2.shape == (4, 18)
    np.testing.assert_allclose(A2[12], 3.0 * (A[1] - A[4]))      # y of marker 0 minus y of marker 1
    np.testing.assert_allclose(A2[15], 3.0 * (A[6] - A[9]))      # x of marker 2 minus x of marker 3
    assert np.all(A2[[13, 14, 16, 17]] == 0)
    np.testing.assert_allclose(Y2[:, 12], 3.0 * (Y[:, 1] - Y[:, 4]))
    assert np.isnan(Y2[1, 15:18]).all() and np.isfinite(np.delete(Y2[:, 12:], 1, axis=0)).all()
    assert np.isfinite(Y2[1, 12:15]).all()


def test_an_emphasis_leaves_its_combination_to_the_data_under_a_prior():
    """A prior along every poorly seen direction pulls the solve off what the markers measure; weighted
    more, a combination of them (a lip aperture) raises the data's curvature along it, so the prior
    leaves it alone and the solve follows the data there, with the noise variance as before."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(12, 3)) * [1.0, 0.2, 0.05]
    W = rng.uniform(0.2, 0.8, size=(40, 3))
    Y = W @ A.T + 0.02 * rng.standard_normal((40, 12))
    data = S.precompute(A, np.zeros(3), np.ones(3))
    term = [(np.eye(3), np.full(3, 0.5), 1.0, 1.0)]
    E = emphasis_rows([(0, 1, 1)], 4)
    read = lambda w: (w @ A.T) @ E[0]                             # noqa: E731  the combination, per frame
    gaps = []
    for emphasis in (None, (E, 10.0)):
        A2, Y2 = with_prior(data, A, Y, term, emphasis)
        w = S.solve_frames(S.precompute(A2, np.zeros(3), np.ones(3)), Y2).w
        gaps.append(np.abs(read(w) - Y @ E[0]).mean())
    assert gaps[1] < 0.5 * gaps[0]
    # the prior's weight is the same: the variance of the solve without the emphasis
    plain, _ = with_prior(data, A, Y, [(np.eye(3), np.full(3, 0.5), 1.0, None)])
    weighted, _ = with_prior(data, A, Y, [(np.eye(3), np.full(3, 0.5), 1.0, None)], (E, 10.0))
    np.testing.assert_allclose(weighted[15:18], plain[12:15])


def test_determined_rows_leave_well_seen_directions_to_the_data():
    """Checked against the generalized eigenproblem solved by hand (Cholesky whitening): the kept
    rows are the term on the span of the directions whose data curvature is below the limit."""
    rng = np.random.default_rng(2)
    A = rng.normal(size=(12, 4)) * [3.0, 1.0, 0.3, 0.05]      # a strong, two middling and a blind direction
    L = rng.normal(size=(4, 4)) + 3 * np.eye(4)
    P, mu = np.linalg.inv(L), rng.uniform(0, 1, 4)               # prior precision (L Lt)^-1
    p = P @ mu
    everything, _ = determined_rows(P, p, A, np.inf)
    assert np.allclose(everything.T @ everything, P.T @ P)        # no limit: the whole term
    assert len(determined_rows(P, p, A, 0.0)[0]) == 0              # limit 0: the data alone
    # by hand: in the prior's whitened coordinates w = L z the pencil is L' A'A L
    g, U = np.linalg.eigh(L.T @ A.T @ A @ L)
    limit = float(np.sqrt(g[1] * g[2]))                           # between the second and third
    M, m = determined_rows(P, p, A, limit)
    assert len(M) == 2
    kept = L @ U[:, :2]                                           # the two least determined directions
    np.testing.assert_allclose(M.T @ M, P.T @ P @ kept @ kept.T @ P.T @ P, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(M @ mu, m)
    w = rng.uniform(0, 1, 4)
    seen = L @ U[:, 3]                                            # moving along the best-seen one costs nothing
    assert np.sum((M @ (w + seen) - m) ** 2) == pytest.approx(np.sum((M @ w - m) ** 2))


def test_default_prior_is_the_virtual_actors():
    prior = default_prior()
    assert {"jawOpen", "mouthPucker", "mouthSmile_L"} <= set(prior.controls)
    assert np.all(np.linalg.eigvalsh(prior.cov) > 0)
