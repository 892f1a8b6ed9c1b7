"""The E-step's design matrix (against the concatenation and lstsq), the σ Jacobian (against finite
differences) and the normal equations' compiled Gram kernel (against the dense product)."""

import numpy as np
import pytest

from dam.model import dominance as dm
from dam.model.design import design_matrix, sigma_jacobian
from dam.model.train import estep, normal_equations

from fixtures import phone_sequence


def _design(rng, n_phones=30, n_labels=5, modes=2):
    t, s, d = phone_sequence(rng, n_phones)
    labels = rng.integers(n_labels, size=n_phones)
    units = labels * modes + rng.integers(modes, size=n_phones)
    sig_label = rng.uniform(0.2, 1.5, n_labels)
    dom = dm.dominance(t, s, d, sig_label[labels][:, None])
    return t, s, d, labels, units, sig_label, dom


def test_design_matrix_reproduces_the_concatenation():
    rng = np.random.default_rng(6)
    t, s, d, labels, units, _, dom = _design(rng)
    a = rng.normal(size=(10, 4))
    X = design_matrix(dom, units, 10, 3)
    fit = dm.concatenate(dom, dm.animeme_values(dom, a[units][:, None, :]))[:, 0]
    np.testing.assert_allclose(X @ a.ravel(), fit, atol=1e-12)


@pytest.mark.parametrize("rho", [0.0, 1e-3])
def test_estep_equals_lstsq_on_the_dense_design_matrix(rho):
    rng = np.random.default_rng(7)
    *_, units, _, dom = _design(rng, n_phones=60)
    X = design_matrix(dom, units, 10, 3)
    c = rng.normal(size=X.shape[0])
    Xd = X.toarray()
    ridge = rho * np.mean(np.sum(Xd ** 2, axis=0))
    A = np.vstack([Xd, np.sqrt(ridge) * np.eye(Xd.shape[1])])
    ref = np.linalg.lstsq(A, np.r_[c, np.zeros(Xd.shape[1])], rcond=None)[0]
    coef, fit, G = estep(dom, c, units, 10, degree=3, clamp=dm.CLAMP, rho=rho)
    np.testing.assert_allclose(coef.ravel(), ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(fit, X @ ref, rtol=1e-7, atol=1e-9)


def test_sigma_jacobian_matches_finite_differences():
    rng = np.random.default_rng(8)
    t, s, d, labels, units, sig_label, dom = _design(rng)
    a = rng.normal(size=(10, 4))

    def fit(log_sig):
        dd = dm.dominance(t, s, d, np.exp(log_sig)[labels][:, None])
        return dm.concatenate(dd, dm.animeme_values(dd, a[units][:, None, :]))[:, 0]

    ls = np.log(sig_label)
    C = fit(ls)
    A = dm.animeme_values(dom, a[units][:, None, :])[0]
    J = sigma_jacobian(dom, A, C, sig_label[labels], labels, 5)
    h = 1e-6
    fd = np.column_stack([(fit(ls + h * e) - fit(ls - h * e)) / (2 * h) for e in np.eye(5)])
    np.testing.assert_allclose(J, fd, atol=1e-6 * np.abs(fd).max())


def test_normal_equations_by_runs_of_powers_equal_the_dense_gram_matrix():
    """Ten units over sixty phones: frames see the same unit twice, the case the kernel doubles."""
    rng = np.random.default_rng(8)
    *_, units, _, dom = _design(rng, n_phones=60)
    X = design_matrix(dom, units, 10, 3)
    c = rng.normal(size=X.shape[0])
    Xd = X.toarray()
    assert any(len(set(units[dom.pattern.cols[a:b]])) < b - a for a, b in zip(dom.pattern.indptr[:-1],
                                                                            dom.pattern.indptr[1:]))
    for group in (1, 4):
        G, b = normal_equations(X, c, 0.0, group)
        np.testing.assert_allclose(G, Xd.T @ Xd, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b, Xd.T @ c, rtol=1e-12, atol=1e-12)
