"""Choosing the DAM's shrinkage by grouped cross-validation over takes, in closed form.

With the dominance widths fixed, the E-step is a ridge regression, so every fold's held-out error
for every candidate penalty follows from per-fold sufficient statistics ``(Gᶠ, bᶠ, cᶠ·cᶠ)`` of its
frames: the coefficients trained without fold ``f`` solve ``(G − Gᶠ + P) a = b − bᶠ + q`` and
their error on it is ``aᵀGᶠa − 2 bᶠᵀa + cᶠ·cᶠ``. A grid of penalties costs one small Cholesky
per fold and candidate, and no refit: :func:`fold_statistics` and :func:`cross_validate_penalties`.
Folds group whole takes (a take's frames are strongly correlated, so frames of one take must not
be split between training and validation).
"""

from __future__ import annotations

import numpy as np

__all__ = ["take_folds", "fold_statistics", "cross_validate_penalties"]


def take_folds(n_takes: int, n_folds: int, random_state: int = 0) -> np.ndarray:
    """(n_takes,) fold of each take: a fixed permutation dealt round-robin into ``n_folds`` folds."""
    order = np.random.default_rng(random_state).permutation(n_takes)
    folds = np.empty(n_takes, dtype=np.int64)
    folds[order] = np.arange(n_takes) % n_folds
    return folds


def fold_statistics(X, c, frame_bounds, folds, group: int):
    """Per-fold ``XᵀX``, ``Xᵀc`` and ``c·c`` over the frames of the fold's takes.

    Parameters
    ----------
    X : (n_frames, n_coef) CSR design matrix, rows already weighted
    c : (n_frames,) weighted targets (0 where masked)
    frame_bounds : (n_takes + 1,) take b holds frames frame_bounds[b]:frame_bounds[b + 1]
    folds : (n_takes,) fold of each take
    group : the design matrix's run length (degree + 1)

    Returns
    -------
    G : (n_folds, n_coef, n_coef), b : (n_folds, n_coef), cc : (n_folds,)
    """
    from .train import normal_equations

    n_folds = int(folds.max()) + 1
    n = X.shape[1]
    G, b, cc = np.zeros((n_folds, n, n)), np.zeros((n_folds, n)), np.zeros(n_folds)
    frame_fold = np.repeat(folds, np.diff(frame_bounds))
    for f in range(n_folds):
        rows = np.flatnonzero(frame_fold == f)
        G[f], b[f] = normal_equations(X[rows], c[rows], 0.0, group)
        cc[f] = float(c[rows] @ c[rows])
    return G, b, cc


def cross_validate_penalties(G, b, cc, penalties) -> np.ndarray:
    """Held-out squared error of each candidate penalty, summed over the folds.

    Parameters
    ----------
    G, b, cc : from :func:`fold_statistics`
    penalties : sequence of (P (n_coef, n_coef), q (n_coef,)): the E-step solves ``(XᵀX + P) a = Xᵀc + q``

    Returns
    -------
    (n_candidates,) float64
    """
    from .train import solve_normal

    G_all, b_all = G.sum(axis=0), b.sum(axis=0)
    out = np.zeros(len(penalties))
    for i, (P, q) in enumerate(penalties):
        for f in range(len(G)):
            a = solve_normal(G_all - G[f] + P, b_all - b[f] + q)
            out[i] += a @ G[f] @ a - 2.0 * b[f] @ a + cc[f]
    return out
