"""The dominance magnitudes ``log α_{p,k}`` (Cohen–Massaro's α in the DAM): the Jacobian against
finite differences, the sparse and compiled concatenations against the dense formula, training,
and model files with and without them."""

import numpy as np
import pytest

from dam.model import dominance as dm
from dam.model.design import magnitude_jacobian, sigma_jacobian

from fixtures import phone_sequence


def _setup(seed, n_phones=30, n_labels=5):
    rng = np.random.default_rng(seed)
    t, s, d = phone_sequence(rng, n_phones)
    labels = rng.integers(n_labels, size=n_phones)
    sig = rng.uniform(0.2, 1.5, n_labels)
    la = rng.normal(0.0, 1.0, n_labels)
    a = rng.normal(size=(n_labels, 4))
    return t, s, d, labels, sig, la, a


def _fit(t, s, d, labels, a, log_sig, log_alpha, cutoff=dm.CUTOFF):
    dd = dm.dominance(t, s, d, np.exp(log_sig)[labels][:, None], log_magnitude=log_alpha[labels][:, None],
                      cutoff=cutoff)
    return dd, dm.concatenate(dd, dm.animeme_values(dd, a[labels][:, None, :]))[:, 0]


def test_magnitude_and_sigma_jacobians_match_finite_differences():
    t, s, d, labels, sig, la, a = _setup(8)
    ls = np.log(sig)
    dom, C = _fit(t, s, d, labels, a, ls, la)
    A = dm.animeme_values(dom, a[labels][:, None, :])[0]
    Ja = magnitude_jacobian(dom, A, C, labels, 5)
    Js = sigma_jacobian(dom, A, C, sig[labels], labels, 5)
    h = 1e-6
    fd_a = np.column_stack([(_fit(t, s, d, labels, a, ls, la + h * e)[1] - _fit(t, s, d, labels, a, ls, la - h * e)[1])
                            / (2 * h) for e in np.eye(5)])
    fd_s = np.column_stack([(_fit(t, s, d, labels, a, ls + h * e, la)[1] - _fit(t, s, d, labels, a, ls - h * e, la)[1])
                            / (2 * h) for e in np.eye(5)])
    assert np.abs(fd_a).max() > 1e-2          # the magnitudes matter here
    np.testing.assert_allclose(Ja, fd_a, atol=1e-6 * np.abs(fd_a).max())
    np.testing.assert_allclose(Js, fd_s, atol=1e-6 * np.abs(fd_s).max())
    # a common shift of every log α changes nothing (but where the cut-off truncates)
    np.testing.assert_allclose(Ja.sum(axis=1), 0.0, atol=1e-9)
    fine = _fit(t, s, d, labels, a, ls, la, cutoff=1e-14)[1]
    np.testing.assert_allclose(_fit(t, s, d, labels, a, ls, la + 0.7, cutoff=1e-14)[1], fine, atol=1e-9)


def test_concatenations_with_magnitudes_equal_the_dense_formula():
    t, s, d, labels, sig, la, a = _setup(9, n_labels=6)
    K = 3
    rng = np.random.default_rng(1)
    sigma = np.exp(np.log(sig)[:, None] + rng.normal(0, 0.2, (6, K)))
    log_alpha = la[:, None] + rng.normal(0, 0.5, (6, K))
    coef = rng.normal(size=(6, K, 4))
    dense = dm.concatenate_dense(t, s, d, sigma[labels], coef[labels], log_magnitude=log_alpha[labels])
    fused = dm.concatenation(t, s, d, sigma, coef, labels=labels, units=labels, cutoff=1e-12,
                             log_magnitude=log_alpha)
    dom = dm.dominance(t, s, d, sigma[labels], cutoff=1e-12, log_magnitude=log_alpha[labels])
    sparse = dm.concatenate(dom, dm.animeme_values(dom, coef[labels]))
    np.testing.assert_allclose(fused, dense, atol=1e-9)
    np.testing.assert_allclose(sparse, dense, atol=1e-9)
    # and they differ from the concatenation without magnitudes
    plain = dm.concatenate_dense(t, s, d, sigma[labels], coef[labels])
    assert np.abs(plain - dense).max() > 1e-2

