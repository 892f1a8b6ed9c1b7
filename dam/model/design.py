"""The E-step's linear algebra on the dominance structure: the design matrix in which every
animeme coefficient enters linearly, its normal equations, and the Jacobian of the fit in the
dominance widths.

With σ and the modes fixed, the normalized dominances ``D̃_{j,k}(i)`` at every training frame are
constants, so ``C*_k = X a`` (:func:`design_matrix`), solved by :func:`normal_equations` and
:func:`solve_normal` (by EM and by the shrinkage's cross-validation, :mod:`dam.model.selection`);
with ``a`` fixed, the Gauss–Newton step on ``log σ`` needs ``∂C*/∂log σ`` (:func:`sigma_jacobian`), and
on the log-magnitudes ``∂C*/∂log α`` (:func:`magnitude_jacobian`).
"""

from __future__ import annotations

import numpy as np

from dam.model.animeme import CLAMP, animeme_powers
from dam.model.dominance import EPS, Dominance

__all__ = ["design_matrix", "normal_equations", "solve_normal", "sigma_jacobian", "magnitude_jacobian"]


def design_matrix(dom: Dominance, units, n_units: int, degree: int, *, control: int = 0, clamp: float = CLAMP):
    """E-step design matrix of one control: ``C* = X a`` with ``a`` all animeme coefficients.

    Column ``unit·(M+1) + m`` holds ``D̃_{ij,k} ũ_ij^m`` summed over the occurrences ``j`` of
    that unit (a phone and mode) seen at frame ``i``.

    Parameters
    ----------
    dom : Dominance
    units : (n_phones,) int, the unit (phone, mode) of each occurrence
    n_units, degree : int
    control : int, the row of ``dom.normalized``

    Returns
    -------
    X : scipy.sparse.csr_matrix, (n_frames, n_units·(degree+1)); duplicate entries are summed.
    """
    from scipy import sparse

    n1 = degree + 1
    P = animeme_powers(dom.u, degree, clamp=clamp) * dom.normalized[control][:, None]
    cols = (np.asarray(units)[dom.pattern.cols] * n1)[:, None] + np.arange(n1)
    return sparse.csr_matrix((P.ravel(), cols.ravel(), dom.pattern.indptr * n1),
                             shape=(dom.pattern.n_frames, n_units * n1))


def normal_equations(X, c, rho: float = 0.0, group: int = 1):
    """``(XᵀX + ρ'I, Xᵀc)`` with ``ρ' = rho · mean diag(XᵀX)``: the E-step's system.

    Parameters
    ----------
    X : (n_frames, n_coef) scipy.sparse CSR, from :func:`design_matrix`
    c : (n_frames,) observed control values
    rho : float
        Relative ridge; it keeps rare modes and unseen coefficient directions determined.
    group : int
        Entries come in runs of ``group`` consecutive columns (``degree + 1`` for the design
        matrix: one phone's powers of ``u``), aligned to multiples of ``group``.

    Returns
    -------
    G : (n_coef, n_coef) dense, b : (n_coef,)
    """
    from dam.model._kernels import gram_blocks

    # G is small and dense (a few hundred coefficients) while X has a few dozen non-zeros per
    # row: summing each row's products straight into G beats scipy's sparse product, which
    # builds a sparse result first (default corpus, narrow dominances: 5 ms against 27 ms;
    # blocked dense syrk products took 49 ms), runs of columns cut the branches, and Xᵀc comes
    # from the same pass.
    X = X.tocsr()
    G, b = gram_blocks(group)(X.indptr, X.indices, X.data, X.shape[1], np.asarray(c, dtype=np.float64))
    block = np.arange(X.shape[1]) // group
    upper = block[:, None] < block[None, :]
    G += np.where(upper, G, 0.0).T
    if rho > 0:
        G[np.diag_indices_from(G)] += rho * max(np.mean(np.diag(G)), 1e-300)
    return G, b


def solve_normal(G, b) -> np.ndarray:
    """Solution of ``G a = b`` for a Gram matrix ``G``: Cholesky after Jacobi scaling (the ``u^m``
    columns differ in size by up to ``2^M``), the minimum-norm least-squares solution if singular.

    ``b`` is (n,) or (n, n_rhs); the result has its shape.
    """
    from scipy import linalg

    scale = np.sqrt(np.clip(np.diag(G), 1e-300, None))
    Gs = G / scale[:, None] / scale[None, :]
    rhs = (b.T / scale).T
    try:
        sol = linalg.cho_solve(linalg.cho_factor(Gs, check_finite=False), rhs, check_finite=False)
    except linalg.LinAlgError:
        sol = linalg.lstsq(Gs, rhs, check_finite=False)[0]
    return (sol.T / scale).T


def sigma_jacobian(dom: Dominance, values, fit, sigma, labels, n_labels: int, *, control: int = 0,
                   eps: float = EPS, sigma_after=None) -> np.ndarray:
    """Jacobian of ``C*_k`` (hence of the residual) with respect to ``log σ_{p,k}`` of one control.

    ``∂C_i/∂log σ_p = Σ_{j: p_j = p} D̃_ij g_ij (A_ij − C_i)``,
    ``g_ij = |t_ij − c|^e · 2σ² / (σ² + ε)²``
    (exact also with δ, since ``C = Σ_j D̃_ij A_ij``).

    Parameters
    ----------
    dom : Dominance
    values : (nnz,) animeme values ``A_ij`` of this control
    fit : (n_frames,) ``C*`` of this control
    sigma : (n_phones,) σ of each occurrence, this control
    labels : (n_phones,) int phone label of each occurrence
    n_labels : int
    sigma_after : (n_phones,), optional
        The widths after the centres, when ``dom`` has two sides (``dom.after``).

    Returns
    -------
    J : (n_frames, n_labels) float64, dense (a phone set has a few dozen labels); with two sides
        (n_frames, 2 n_labels), the widths before the centres first.
    """
    cols = dom.pattern.cols
    s = np.asarray(sigma, dtype=np.float64)[cols]
    entry_labels, n_out = np.asarray(labels)[cols], n_labels
    if dom.after is not None:
        s = np.where(dom.after, np.asarray(sigma_after, dtype=np.float64)[cols], s)
        entry_labels, n_out = entry_labels + n_labels * dom.after, 2 * n_labels
    s2 = s * s
    g = dom.dist * (2.0 * s2 / (s2 + eps) ** 2)
    return _per_label(dom, g * (values - fit[dom.pattern.rows]), entry_labels, n_out, control)


def magnitude_jacobian(dom: Dominance, values, fit, labels, n_labels: int, *, control: int = 0) -> np.ndarray:
    """Jacobian of ``C*_k`` with respect to the log-magnitudes ``log α_{p,k}`` of one control
    (``D_ij = α_{p_j} exp(−|t_ij − c|^e / (σ² + ε))``): :func:`sigma_jacobian` with ``g_ij = 1``,
    ``∂C_i/∂log α_p = Σ_{j: p_j = p} D̃_ij (A_ij − C_i)``. Its rows sum to 0 where δ is negligible:
    a common shift of every ``log α`` changes nothing. Parameters and result as :func:`sigma_jacobian`'s
    (one magnitude on both sides of a phone).
    """
    return _per_label(dom, values - fit[dom.pattern.rows], np.asarray(labels)[dom.pattern.cols], n_labels, control)


def _per_label(dom: Dominance, per_entry, entry_labels, n_labels: int, control: int) -> np.ndarray:
    """(n_frames, n_labels): ``Σ_{entries of label p} D̃_ij x_ij`` of the entries ``x (nnz,)``,
    ``entry_labels (nnz,)`` the label of each."""
    flat = dom.pattern.rows * n_labels + entry_labels
    return np.bincount(flat, dom.normalized[control] * per_entry,
                       minlength=dom.pattern.n_frames * n_labels).reshape(-1, n_labels)
