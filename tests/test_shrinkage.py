"""Shrinkage and its cross-validation: bad settings, the penalty against its definition, the closed-form
cross-validation against refits, and the back-off to a per-phone mean."""

import numpy as np
import pytest
from scipy import sparse

from crossmap.core.curves import Curves
from dam.checks import frame_phones
from dam.errors import DamError
from dam.model.dam import DAM
from dam.model.selection import cross_validate_penalties, fold_statistics, take_folds
from dam.model.shrinkage import class_anchors, legendre_rows, penalty_block, prior_means, unit_penalty
from dam.model.stack import stack_takes

from fixtures import PHONES, known_dam


def _fit(aligns, curves, **params):
    """The trained arrays, through the estimator whose parameters are the training settings."""
    return DAM(**params).fit(aligns, curves).model_


def test_bad_shrinkage_settings():
    curves, aligns, *_ = known_dam(np.random.default_rng(0), n_takes=2)
    with pytest.raises(DamError, match=r"'shrink_level' parameter of DAM must be a float in the range \[0.0, inf\) or None"):
        _fit(aligns, curves, shrink_level=-1.0)
    with pytest.raises(DamError, match=r"'sigma_prior' parameter of DAM must be a float in the range \[0.0, inf\) or None"):
        _fit(aligns, curves, sigma_prior=float("nan"))
    with pytest.raises(DamError, match=r"'cv_folds' parameter of DAM must be an int in the range \[1, inf\)"):
        _fit(aligns, curves, cv_folds=0)


def test_legendre_rows_make_the_level_and_shape_orthonormal_on_the_phone():
    rng = np.random.default_rng(1)
    u = (np.arange(20000) + 0.5) / 20000                       # midpoint rule on [0, 1]
    for degree in (0, 1, 3):
        a = rng.normal(size=degree + 1)
        b = legendre_rows(degree) @ a
        A = np.polynomial.polynomial.polyval(u, a)
        np.testing.assert_allclose(np.mean(A * A), b @ b, rtol=1e-6)
        np.testing.assert_allclose(np.mean(A), b[0], rtol=1e-6, atol=1e-9)   # the level is the mean


def test_penalty_block_is_the_prior_of_its_definition():
    rng = np.random.default_rng(2)
    a, mu, level, shape = rng.normal(size=4), 0.3, 2.5, 7.0
    P, r0 = penalty_block(3, level, shape)
    b = legendre_rows(3) @ a
    np.testing.assert_allclose(a @ P @ a - 2 * mu * level * r0 @ a + level * mu ** 2,
                               level * (b[0] - mu) ** 2 + shape * (b[1:] @ b[1:]), rtol=1e-10)


def test_class_anchors_back_off_to_the_class_then_the_mean_of_every_phone():
    """The dominance priors' anchors: each class's mean weighted by occurrences, backed off to all
    phones' mean by ``weight`` occurrences: a class seen twice lands near the mean, one seen 200
    times keeps its own."""
    x = np.array([-1.0, 1.0, 0.5, 3.0])
    classes, counts = np.array([0, 0, 1, 2]), np.array([90, 10, 200, 2])
    mean = counts @ x / counts.sum()
    np.testing.assert_allclose(class_anchors(x, classes, counts, weight=10.0),
                               [(-90 + 10 + 10 * mean) / 110] * 2 + [(100 + 10 * mean) / 210, (6 + 10 * mean) / 12])
    np.testing.assert_allclose(class_anchors(x, classes, counts, weight=0.0), [-0.8, -0.8, 0.5, 3.0])
    np.testing.assert_allclose(class_anchors(x, classes, counts, weight=1e12), mean)


def test_prior_means_back_off_to_the_class_then_the_global_mean():
    phones = ("AA", "AH", "B", "SIL")                      # AA, AH share a viseme class
    own = np.r_[np.zeros(100, int), np.ones(1, int), np.full(50, 2), np.full(50, 3)]
    values = np.r_[np.full(100, 1.0), [5.0], np.full(50, -1.0), np.zeros(50)][:, None]
    weights = np.ones_like(values)
    mu = prior_means(values, weights, own, phones, kappa=2.0, n_occurrences=np.array([10, 1, 5, 5]))[:, 0]
    assert abs(mu[0] - 1.0) < 0.05                        # many frames: its own mean
    assert abs(mu[1] - 1.0) < abs(5.0 - 1.0) / 2          # one frame: pulled most of the way to its class
    masked = weights.copy()
    masked[100] = 0.0                                     # a gap: no frame left for AH
    mu = prior_means(values, masked, own, phones, kappa=2.0, n_occurrences=np.array([10, 1, 5, 5]))[:, 0]
    prior = 2.0 * 200 / 21                                # κ occurrences of 200/21 frames each
    glob = (100 * 1.0 - 50 * 1.0) / 200
    np.testing.assert_allclose(mu[1], (100 * 1.0 + prior * glob) / (100 + prior))   # its class's shrunk mean


def test_closed_form_cross_validation_equals_refitting_each_fold():
    rng = np.random.default_rng(3)
    n_takes, per_take, n_units, deg = 7, 30, 4, 2
    X = sparse.random(n_takes * per_take, n_units * (deg + 1), density=0.4, random_state=4, format="csr")
    X = sparse.csr_matrix(X.toarray())                     # runs need not be aligned: dense rows are
    c = rng.normal(size=X.shape[0])
    bounds = np.arange(n_takes + 1) * per_take
    folds = take_folds(n_takes, 3, random_state=0)
    assert sorted(np.bincount(folds)) == [2, 2, 3]
    G, b, cc = fold_statistics(X, c, bounds, folds, 1)
    levels = rng.normal(size=n_units)
    penalties = [unit_penalty(levels, deg, lv, sh) for lv, sh in ((0.1, 0.1), (5.0, 0.5), (50.0, 50.0))]
    fast = cross_validate_penalties(G, b, cc, penalties)
    Xd = X.toarray()
    frame_fold = np.repeat(folds, per_take)
    for (P, q), err in zip(penalties, fast):
        slow = 0.0
        for f in range(3):
            tr, va = frame_fold != f, frame_fold == f
            a = np.linalg.solve(Xd[tr].T @ Xd[tr] + P, Xd[tr].T @ c[tr] + q)
            slow += float(((Xd[va] @ a - c[va]) ** 2).sum())
        np.testing.assert_allclose(err, slow, rtol=1e-8)


def test_strong_shrinkage_gives_constant_animemes_at_the_prior_means():
    """The limit the model backs off to: every animeme flat at its phone's (shrunk) mean."""
    curves, aligns, *_ = known_dam(np.random.default_rng(5), n_takes=3, noise=0.05)
    m = _fit(aligns, curves, shrink_level=1e6, shrink_shape=1e6, sigma_prior=0.0, timebase=0.5, max_iter=5)
    assert np.abs(m.coef[:, :, 1:]).max() < 1e-3
    stack = stack_takes(aligns, curves)
    own = stack.labels[frame_phones(stack.times, stack.starts)]
    levels = prior_means(stack.values, np.ones_like(stack.values), own, stack.phones, 2.0,
                         np.bincount(stack.labels))
    np.testing.assert_allclose(m.coef[:, :, 0], levels, atol=1e-3)
    raw = np.array([stack.values[own == i].mean(axis=0) for i in range(len(PHONES))])
    assert np.abs(levels - raw).max() < 0.1               # κ = 2 occurrences: a mild pull to the class


def test_selection_prefers_shrinkage_on_noise_and_little_on_a_clean_dam():
    rng = np.random.default_rng(6)
    clean, aligns, *_ = known_dam(rng, n_takes=8)
    m = _fit(aligns, clean, sigma_prior=0.0, max_iter=10, timebase=0.0, magnitude=False)   # the data's shape
    for v in m.training["selection"].values():        # noiseless DAM data: the unshrunk fit is best
        assert v["shrink_shape"] <= 0.01 and v["cv_rmse"] < 0.5 * v["cv_rmse_flat_means"]
    noise = [Curves(rng.normal(size=c.values.shape), c.controls, c.fps) for c in clean]
    m = _fit(aligns, noise, sigma_prior=0.0, timebase=0.5, max_iter=10)
    for v in m.training["selection"].values():        # pure noise: flat means beat any shape
        assert v["shrink_shape"] >= 1.0 and v["cv_rmse"] <= v["cv_rmse_unshrunk"]


def test_modes_are_kept_only_where_held_out_error_drops():
    """Modes drawn at random, whatever the context, cannot be predicted at synthesis: the refitted
    cross-validation finds they do not pay, and the model keeps one mode per phone."""
    curves, aligns, *_ = known_dam(np.random.default_rng(7), n_takes=6, modes={"AA": 2, "IY": 2}, noise=0.01)
    m = _fit(aligns, curves, max_modes=3, max_iter=4)
    cv = m.training["refit_cv"]
    chosen = m.settings["sigma_prior"]
    with_modes = cv[f"sigma_prior {chosen:g}, max_modes 3"]
    assert with_modes >= cv[f"sigma_prior {chosen:g}"]
    assert list(m.n_modes) == [1] * len(PHONES) and m.settings["max_modes"] == 1


def test_refits_in_two_processes_give_the_model_of_one():
    """The selection's refits and the controls' EM run as n_jobs processes (joblib; the EM in waves,
    "x2", a near copy of "x", after it): the scores and the model do not change."""
    curves, aligns, *_ = known_dam(np.random.default_rng(3), n_takes=6, noise=0.02)
    rng = np.random.default_rng(4)
    curves = [Curves(np.column_stack([c.values, c.values[:, 0] + 0.01 * rng.standard_normal(c.n_frames)]),
                     ["x", "y", "x2"], c.fps) for c in curves]
    one, two = (_fit(aligns, curves, max_iter=5, n_jobs=n) for n in (None, 2))
    assert one.training["refit_cv"] == two.training["refit_cv"] and len(one.training["refit_cv"]) == 5
    for name in ("coef", "sigma", "magnitude"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))
    assert one.training["em_iterations"] == two.training["em_iterations"]
