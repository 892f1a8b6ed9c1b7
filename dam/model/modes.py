"""Modes: several animemes per phone, found where one DAM per phone fails alike on many occurrences.

1. :func:`occurrence_features`: what a fitted DAM leaves unexplained, resampled inside each
   occurrence (all controls, scaled alike).
2. :func:`initial_modes`: per phone, Gaussian mixtures on those features; the number of modes
   minimises BIC among those leaving every mode ``min_occurrences`` occurrences.
3. Hard EM, driven by :func:`dam.model.train.fit_dam`: :func:`mode_scores` gives the change of the
   residual if one occurrence alone switched mode; each occurrence takes its best mode;
   :func:`merge_weak_modes` drops, per phone, a mode BIC prefers merged into another;
   :func:`renumber` drops modes below ``min_occurrences`` and numbers them by size.
4. :func:`context_costs`: ``E_c = −log P(g | p, prev, next)`` over the viseme classes of the
   neighbours, interpolated with ``P(g | p)`` (additively smoothed), for the search.
"""

from __future__ import annotations

import numpy as np

from dam.model.animeme import animeme_powers
from dam.phones.arpabet import VISEME_CLASS

__all__ = ["CLASSES", "occurrence_features", "initial_modes", "units_of", "mode_scores", "merge_weak_modes",
           "renumber", "context_costs"]

#: Viseme classes in the order of the context table's axes.
CLASSES = tuple(sorted(set(VISEME_CLASS.values())))


def initial_modes(features, max_modes: int, min_occurrences: int, random_state: int = 0) -> np.ndarray:
    """Mode of each occurrence of one phone by Gaussian mixtures, the number chosen by BIC.

    Parameters
    ----------
    features : (n_occurrences, n_features) standardized curves of each occurrence
    max_modes, min_occurrences : int
        At most ``max_modes`` modes, each with at least ``min_occurrences`` occurrences.

    Returns
    -------
    (n_occurrences,) int modes ``0..G-1``, ordered by decreasing size.
    """
    n = len(features)
    g_max = int(min(max_modes, n // max(min_occurrences, 1)))
    labels = np.zeros(n, dtype=np.int64)
    if g_max < 2:
        return labels
    from sklearn.decomposition import PCA
    from sklearn.mixture import GaussianMixture

    Z = PCA(n_components=min(6, features.shape[1], n - 1), random_state=random_state).fit_transform(features)
    best = np.inf
    for G in range(1, g_max + 1):
        gm = GaussianMixture(G, covariance_type="diag", reg_covar=1e-4, init_params="k-means++",
                             random_state=random_state).fit(Z)
        lab = gm.predict(Z)
        counts = np.bincount(lab, minlength=G)
        bic = gm.bic(Z)
        if counts.min() >= min_occurrences and bic < best:
            best, labels = bic, lab
    order = np.argsort(-np.bincount(labels), kind="stable")
    return np.argsort(order)[labels]


def occurrence_features(stack, residual, n_samples: int, weights) -> np.ndarray:
    """(n_phones, n_controls·n_samples): ``residual`` (n_frames, n_controls) at ``n_samples`` points
    inside each occurrence, scaled by the control weights."""
    u = (np.arange(n_samples) + 0.5) / n_samples
    t = (stack.starts[:, None] + u[None, :] * stack.durations[:, None]).ravel()
    cols = [np.interp(t, stack.times, residual[:, k]).reshape(-1, n_samples) * np.sqrt(weights[k])
            for k in range(residual.shape[1])]
    return np.concatenate(cols, axis=1)


def context_costs(labels, modes, prev_cls, next_cls, n_modes, *, smoothing: float = 1.0,
                  backoff: float = 2.0) -> np.ndarray:
    """``E_c = −log P(g | p, prev, next)`` from training assignments.

    ``P(g | p) = (N(p, g) + α) / (N(p) + α G_p)`` (additive smoothing α = ``smoothing``), and
    ``P(g | p, ctx) = (N(p, ctx, g) + κ P(g | p)) / (N(p, ctx) + κ)`` (κ = ``backoff``): an unseen
    context falls back to ``P(g | p)``.

    Parameters
    ----------
    labels, modes, prev_cls, next_cls : (n_occurrences,) int
    n_modes : (n_labels,) int

    Returns
    -------
    (n_labels, n_classes, n_classes, max(n_modes)) float64; +inf for modes a phone does not have.
    """
    n_modes = np.asarray(n_modes)
    L, C, G = len(n_modes), len(CLASSES), int(n_modes.max())
    N = np.zeros((L, C, C, G))
    np.add.at(N, (labels, prev_cls, next_cls, modes), 1.0)
    valid = np.arange(G)[None, :] < n_modes[:, None]                              # (L, G)
    Np = N.sum(axis=(1, 2))
    prior = np.where(valid, Np + smoothing, 0.0)
    prior /= prior.sum(axis=1, keepdims=True)
    P = (N + backoff * prior[:, None, None, :]) / (N.sum(axis=3, keepdims=True) + backoff)
    with np.errstate(divide="ignore"):
        return np.where(valid[:, None, None, :], -np.log(P), np.inf)


def units_of(labels, modes, n_modes):
    offset = np.r_[0, np.cumsum(n_modes)[:-1]]
    return offset[labels] + modes, int(np.sum(n_modes))


def mode_scores(stack, fits, values, modes, n_modes, coefs, log_sigmas, weights, s: dict,
                log_alphas=None) -> np.ndarray:
    """(n_phones, G): change of the weighted residual if occurrence ``j`` alone played mode ``g``
    (0 for its own mode, +inf for modes its phone lacks), over the frames it is seen in;
    ``values (n_frames, n_controls)`` the training curves (gaps filled with the fit); ``log_alphas``
    (K, n_labels) the dominance magnitudes, None for α = 1."""
    G = int(max(n_modes))
    offset = np.r_[0, np.cumsum(n_modes)[:-1]]
    valid = np.arange(G)[None, :] < np.asarray(n_modes)[:, None]
    table = np.where(valid, offset[:, None] + np.arange(G)[None, :], 0)   # (n_labels, G) unit of each mode
    units, _ = units_of(stack.labels, modes, n_modes)
    score = np.zeros((len(stack.labels), G))
    for k in range(stack.values.shape[1]):
        if weights[k] == 0:
            continue
        dom = stack.dominance(log_sigmas[k], s, None if log_alphas is None else log_alphas[k])
        cols, rows = dom.pattern.cols, dom.pattern.rows
        P = animeme_powers(dom.u, s["degree"], clamp=s["clamp"])
        w = dom.normalized[0]
        current = np.einsum("em,em->e", P, coefs[k][units[cols]])
        r = (fits[:, k] - values[:, k])[rows]
        for g in range(G):
            delta = w * (np.einsum("em,em->e", P, coefs[k][table[stack.labels[cols], g]]) - current)
            score[:, g] += weights[k] * np.bincount(cols, delta * (2 * r + delta), minlength=len(score))
    score[~valid[stack.labels]] = np.inf
    return score


def merge_weak_modes(stack, score, modes, n_modes, coefs, inverses, weights, rss: float, degree: int,
                     n_resid: int) -> np.ndarray:
    """``score`` with, per phone, one mode removed (+inf) where BIC prefers merging it into another.

    Merging modes ``g`` and ``h`` constrains ``a_g = a_h`` in each control's E-step; with the
    inverse Gram matrix ``H = G⁻¹`` the residual grows by exactly
    ``Δ = dᵀ (H_gg + H_hh − H_gh − H_hg)⁻¹ d``, ``d = a_g − a_h`` (σ and the other assignments
    fixed). With hard assignments a mode's parameters are its ``p`` coefficients *and* its
    members' labels (otherwise splitting noise always pays), so the merge wins when
    ``n log(1 + Δ/RSS) < (p + n_small) log n``, ``n_small`` the smaller mode's size and ``n``
    the number of residuals.

    Parameters
    ----------
    stack : the training stack (``labels`` of the occurrences)
    score : (n_phones, G) from :func:`mode_scores`
    modes, n_modes : current assignment and modes per label
    coefs : per control (n_units, M+1); inverses : per control (n_coef, n_coef) ``G⁻¹`` of its E-step
    weights : (n_controls,) control weights; rss : weighted residual; degree : M; n_resid : residual count
    """
    score = score.copy()
    multi = np.flatnonzero(n_modes > 1)
    if not len(multi):
        return score
    n1 = degree + 1
    offset = np.r_[0, np.cumsum(n_modes)[:-1]]
    cost = {p: np.zeros((n_modes[p], n_modes[p])) for p in multi}
    for k, (coef, H) in enumerate(zip(coefs, inverses)):
        if weights[k] == 0:
            continue
        a = coef.ravel()
        for p in multi:
            for g in range(n_modes[p]):
                for h in range(g + 1, n_modes[p]):
                    ig = slice((offset[p] + g) * n1, (offset[p] + g + 1) * n1)
                    ih = slice((offset[p] + h) * n1, (offset[p] + h + 1) * n1)
                    S = H[ig, ig] + H[ih, ih] - H[ig, ih] - H[ih, ig]
                    d = a[ig] - a[ih]
                    delta = weights[k] * float(d @ np.linalg.lstsq(S, d, rcond=None)[0])
                    cost[p][g, h] += delta
                    cost[p][h, g] += delta
    n_params = int((weights > 0).sum()) * n1
    for p in multi:
        idx = np.flatnonzero(stack.labels == p)
        members = np.bincount(modes[idx], minlength=n_modes[p])
        c = cost[p] + np.diag(np.full(n_modes[p], np.inf))
        g, h = np.unravel_index(np.argmin(c), c.shape)
        small = g if members[g] <= members[h] else h
        if n_resid * np.log1p(c[g, h] / max(rss, 1e-300)) < (n_params + members[small]) * np.log(n_resid):
            score[idx, small] = np.inf
    return score


def renumber(labels, modes, n_labels: int, min_occurrences: int, score=None):
    """Drop modes with fewer than ``min_occurrences`` occurrences, smallest first (their members
    move to their best remaining mode by ``score`` (n_phones, G), else to the biggest), and number
    modes by decreasing size. Returns (modes, n_modes)."""
    modes = modes.copy()
    n_modes = np.zeros(n_labels, dtype=np.int64)
    for p in range(n_labels):
        idx = np.flatnonzero(labels == p)
        sub = None if score is None else score[idx].copy()
        while True:
            counts = np.bincount(modes[idx], minlength=1)
            present = np.flatnonzero(counts)
            small = present[counts[present] < min_occurrences]
            if len(present) == 1 or len(small) == 0:
                break
            g = small[np.argmin(counts[small])]
            if sub is None:
                modes[idx[modes[idx] == g]] = int(np.argmax(counts))
            else:
                sub[:, g] = np.inf
                modes[idx] = np.argmin(sub, axis=1)
        counts = np.bincount(modes[idx], minlength=1)
        order = np.flatnonzero(counts)[np.argsort(-counts[np.flatnonzero(counts)], kind="stable")]
        remap = np.zeros(len(counts), dtype=np.int64)
        remap[order] = np.arange(len(order))
        modes[idx] = remap[modes[idx]]
        n_modes[p] = len(order)
    return modes, n_modes
