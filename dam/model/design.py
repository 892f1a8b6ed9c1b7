"""The E-step's linear algebra on the dominance structure: the design matrix in which every
animeme coefficient enters linearly, and the Jacobian of the fit in the dominance widths.

With σ and the modes fixed, the normalized dominances ``D̃_{j,k}(i)`` at every training frame are
constants, so ``C*_k = X a`` (:func:`design_matrix`); with ``a`` fixed, the Gauss–Newton step on
``log σ`` needs ``∂C*/∂log σ`` (:func:`sigma_jacobian`).
"""

from __future__ import annotations

import numpy as np

from dam.model.dominance import CLAMP, EPS, Dominance, animeme_powers

__all__ = ["design_matrix", "sigma_jacobian"]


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


def sigma_jacobian(dom: Dominance, values, fit, sigma, labels, n_labels: int, *, control: int = 0,
                   eps: float = EPS) -> np.ndarray:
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

    Returns
    -------
    J : (n_frames, n_labels) float64, dense (a phone set has a few dozen labels)
    """
    rows, cols = dom.pattern.rows, dom.pattern.cols
    s2 = np.asarray(sigma, dtype=np.float64) ** 2
    g = dom.dist * (2.0 * s2 / (s2 + eps) ** 2)[cols]
    vals = dom.normalized[control] * g * (values - fit[rows])
    flat = rows * n_labels + np.asarray(labels)[cols]
    return np.bincount(flat, vals, minlength=dom.pattern.n_frames * n_labels).reshape(-1, n_labels)
