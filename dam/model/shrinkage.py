"""Shrinkage of animemes toward a per-phone mean that backs off to its viseme class and the global mean.

An animeme ``A(u) = Σ_m a_m u^m`` is written in the shifted Legendre basis, orthonormal on the
phone's own interval ``u ∈ [0, 1]``: ``A = Σ_m b_m P_m``, ``b = R a``. Its *level* ``b_0`` is
its mean over the phone and ``b_1 .. b_M`` its *shape*. The E-step's least squares gets the
penalty

    ``λ_l Σ_units (b_0 − μ_p)² + λ_s Σ_units Σ_{m>=1} b_m²``,

a Gaussian prior: each animeme is a constant ``μ_p`` (its phone's mean) plus deviations that the
data must pay for. Both strengths are in frames of data, so a phone seen in many frames follows
its data and a rare one (or every phone of a small corpus) backs off to ``μ_p``; as ``λ_s`` grows
the animemes flatten (degree 0: constant targets, like Cohen–Massaro's) and as ``λ_l`` grows too
the DAM becomes a dominance-smoothed per-phone mean. ``μ_p`` itself is shrunk (empirical Bayes,
``κ`` occurrences of prior weight): ``μ_p = (n_p m_p + κ n̄ μ_c) / (n_p + κ n̄)`` with ``m_p`` the
mean of the frames inside phone ``p``, ``n_p`` their (weighted) number, ``n̄`` the mean frames per
occurrence, ``μ_c`` the same back-off of the viseme class toward the global mean.
"""

from __future__ import annotations

import numpy as np

from dam.phones.arpabet import SIL, VISEME_CLASS

__all__ = ["ANCHOR_WEIGHT", "legendre_rows", "penalty_block", "unit_penalty", "prior_means", "class_anchors",
           "frame_weights", "control_weights"]


def legendre_rows(degree: int) -> np.ndarray:
    """``R (M+1, M+1)``: orthonormal shifted-Legendre coefficients ``b = R a`` of monomial coefficients ``a``."""
    from numpy.polynomial import Legendre, Polynomial

    T = np.zeros((degree + 1, degree + 1))          # column m: monomial coefficients of P_m
    for m in range(degree + 1):
        p = Legendre.basis(m, domain=[0, 1]).convert(kind=Polynomial, domain=[0, 1], window=[0, 1])
        T[:m + 1, m] = p.coef * np.sqrt(2 * m + 1)
    return np.linalg.inv(T)


def penalty_block(degree: int, level: float, shape: float):
    """One unit's penalty ``(P (M+1, M+1), r0 (M+1,))``: ``aᵀPa − 2 μ λ_l r0ᵀa + const`` is the
    module's penalty of coefficients ``a`` with prior level ``μ``; the E-step adds ``P`` to its
    Gram block and ``λ_l μ r0`` to its right-hand side."""
    R = legendre_rows(degree)
    r0 = R[0]
    return level * np.outer(r0, r0) + shape * R[1:].T @ R[1:], r0


def prior_means(values, weights, own_label, phones, kappa: float, n_occurrences) -> np.ndarray:
    """``μ_p`` of the module docstring for every phone and control.

    Parameters
    ----------
    values : (n_frames, n_controls) training curves (NaN where masked)
    weights : (n_frames, n_controls) frame weights, 0 where masked
    own_label : (n_frames,) label of the phone each frame lies in
    phones : sequence of str, the labels
    kappa : float, prior weight in occurrences
    n_occurrences : (n_labels,) occurrences of each label

    Returns
    -------
    (n_labels, n_controls) float64
    """
    L = len(phones)
    v = np.where(weights > 0, values, 0.0)

    def sums(groups, n_groups):
        w = np.zeros((n_groups, values.shape[1]))
        s = np.zeros_like(w)
        np.add.at(w, groups, weights)
        np.add.at(s, groups, weights * v)
        return w, s

    w_p, s_p = sums(own_label, L)
    total_w = w_p.sum(axis=0)
    glob = s_p.sum(axis=0) / np.maximum(total_w, 1e-300)
    per_occ = total_w / max(float(np.sum(n_occurrences)), 1.0)          # mean weighted frames per occurrence
    prior = kappa * per_occ
    classes = sorted({VISEME_CLASS[p] for p in phones})
    cls = np.array([classes.index(VISEME_CLASS[p]) for p in phones])
    return (s_p + prior * _class_means(s_p, w_p, cls, prior, glob)) / (w_p + prior)


def _class_means(sums, counts, classes, weight, mean) -> np.ndarray:
    """Each label's viseme-class mean backed off to ``mean`` by ``weight``,
    ``(Σ_{p∈c} s_p + w m) / (Σ_{p∈c} n_p + w)``, from per-label sums ``s_p`` and counts ``n_p``
    (n_labels, ...): the one back-off of :func:`prior_means` and :func:`class_anchors`."""
    n_c = np.zeros((int(classes.max()) + 1,) + np.shape(counts)[1:])
    s_c = np.zeros_like(n_c)
    np.add.at(n_c, classes, counts)
    np.add.at(s_c, classes, sums)
    return ((s_c + weight * mean) / (n_c + weight))[classes]


#: Occurrences of prior weight that pull a viseme class's mean log width (or log magnitude) toward
#: the mean of every phone (:func:`class_anchors`): a class seen a few times backs off to the mean,
#: one seen in hundreds of occurrences keeps its own (benchmarks/RESULTS.md).
ANCHOR_WEIGHT = 10.0


def class_anchors(x, classes, counts, weight: float = ANCHOR_WEIGHT) -> np.ndarray:
    """Where the priors of the dominance pull each phone's log width or log magnitude ``x``: its
    viseme class's mean, ``(Σ_{p∈c} n_p x_p + w x̄) / (Σ_{p∈c} n_p + w)``, with ``x̄`` the mean of
    every phone, all weighted by occurrences ``n_p``. Phones of a class coarticulate alike (a
    consonant that barely moves the lip corners is weak in mouthSmile, as are its class's others),
    so the priors keep what a class shares and pull in only what one phone's few occurrences make
    of it alone.

    Parameters
    ----------
    x : (n_labels,) float
    classes : (n_labels,) int, each label's viseme class
    counts : (n_labels,) occurrences of each label in training
    weight : float >= 0, ``w`` in occurrences

    Returns
    -------
    (n_labels,) float64
    """
    x = np.asarray(x, dtype=np.float64)
    n = np.asarray(counts, dtype=np.float64)
    return _class_means(n * x, n, classes, weight, float(n @ x / n.sum()))


def unit_penalty(unit_levels, degree: int, level: float, shape: float):
    """The E-step's ``(P (n_coef, n_coef), q (n_coef,))`` for units with prior levels
    ``unit_levels (n_units,)`` and strengths ``level``, ``shape`` in frames (:mod:`dam.model.shrinkage`)."""
    block, r0 = penalty_block(degree, level, shape)
    n_units = len(unit_levels)
    return np.kron(np.eye(n_units), block), level * np.kron(unit_levels, r0)


def frame_weights(stack, silence_weight: float, margin: float = 0.1):
    """(n_frames, n_controls) weight of each training frame: 0 at NaN gaps, ``silence_weight``
    in silence more than ``margin`` seconds from speech (as :func:`dam.evaluate.metrics.speech_frames`
    bounds it), 1 elsewhere."""
    speech = np.zeros(len(stack.times), bool)
    for b in range(len(stack.frame_bounds) - 1):
        p0, p1 = stack.phone_bounds[b], stack.phone_bounds[b + 1]
        voiced = np.flatnonzero(np.array(stack.phones)[stack.labels[p0:p1]] != SIL)
        if len(voiced):
            lo = stack.starts[p0 + voiced[0]] - margin
            hi = stack.starts[p0 + voiced[-1]] + stack.durations[p0 + voiced[-1]] + margin
            f0, f1 = stack.frame_bounds[b], stack.frame_bounds[b + 1]
            speech[f0:f1] = (stack.times[f0:f1] >= lo) & (stack.times[f0:f1] <= hi)
    w = np.where(speech, 1.0, silence_weight)[:, None] * np.ones(stack.values.shape[1])
    return np.where(np.isfinite(stack.values), w, 0.0)


def control_weights(values) -> np.ndarray:
    """1/std² per control (0 for constant controls; NaN gaps ignored): every control counts alike
    in the joint mode terms and in the refitted cross-validation's error."""
    std = np.nanstd(values, axis=0)
    return np.where(std > 1e-8, 1.0 / np.maximum(std, 1e-8) ** 2, 0.0)
