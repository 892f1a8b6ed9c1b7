"""crossmap.mapper.regression: bad input, the closed-form per-marker ridge against scikit-learn's Ridge, and
the cross-validated ridge weight."""

import numpy as np
import pytest
from sklearn.linear_model import Ridge

from crossmap.errors import CrossmapError
from crossmap.mapper.regression import _ridge_per_marker, fit_forward_model


def _data(rng, N=600, K=4, n=5, noise=0.01, missing=0.05):
    W = rng.uniform(size=(N, K))
    A = rng.normal(size=(n, 3, K))
    c = rng.normal(size=(n, 3))
    D = np.einsum("mdk,tk->tmd", A, W) + c + noise * rng.standard_normal((N, n, 3))
    D[rng.uniform(size=(N, n)) < missing] = np.nan
    return W, D, A, c


def test_bad_input():
    rng = np.random.default_rng(0)
    W, D, _, _ = _data(rng)
    with pytest.raises(CrossmapError, match="must agree"):
        fit_forward_model(W, D[:-1], np.zeros(len(W)))
    with pytest.raises(CrossmapError, match="no control varies"):
        fit_forward_model(np.zeros_like(W), D, np.zeros(len(W)))
    D_gappy = D.copy()
    D_gappy[::2, 0] = np.nan
    D_gappy[1::2, 1] = np.nan
    with pytest.raises(CrossmapError, match="0 frames in which every marker is seen"):
        fit_forward_model(W, D_gappy, np.zeros(len(W)))


def test_closed_form_ridge_equals_sklearn_per_marker():
    rng = np.random.default_rng(1)
    W, D, _, _ = _data(rng)
    seen = np.isfinite(D[..., 0])
    coef, intercept, fitted = _ridge_per_marker(W, D, seen, alpha=0.7, min_rows=10)
    assert fitted.all()
    for m in range(D.shape[1]):
        ref = Ridge(alpha=0.7).fit(W[seen[:, m]], D[seen[:, m], m])
        np.testing.assert_allclose(coef[m], ref.coef_, atol=1e-10)
        np.testing.assert_allclose(intercept[m], ref.intercept_, atol=1e-10)


def test_recovers_the_forward_map_and_drops_constant_controls():
    rng = np.random.default_rng(2)
    W, D, A, c = _data(rng, N=1200)
    W = np.column_stack([W, np.full(len(W), 0.3)])   # a control that never varies
    groups = np.repeat(np.arange(6), 200)
    model = fit_forward_model(W, D, groups, cv=3)
    np.testing.assert_array_equal(model.solved, [0, 1, 2, 3])
    assert np.abs(model.coef - A).max() < 0.01 and np.abs(model.intercept - (c + 0.0)).max() < 0.01
    assert model.cv_mse == pytest.approx(0.01 ** 2, rel=0.3)
