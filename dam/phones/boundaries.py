"""Phone boundaries from a forced aligner, re-estimated under a prior on each phone's duration.

An aligner places each boundary with an error of some tens of milliseconds (``dam corpus
--channel`` models 25 ms mean absolute, :mod:`dam.actor.channel`); a phone's duration then errs by
the difference of two such errors, and a short phone by a large fraction of itself. The durations
of the phones in the training takes say what each phone's duration usually is, so the boundaries
are re-estimated as the maximum a posteriori of

    Σ_i (b_i − b̂_i)² / σ_b²  +  Σ_j (b_{j+1} − b_j − μ_{p_j})² / s_{p_j}²

over the inner boundaries ``b`` (the sequence's ends are kept): ``b̂`` the aligner's boundaries,
``σ_b`` its error, ``μ_p, s_p`` phone ``p``'s duration mean and spread in training
(:func:`duration_stats`); pauses carry no prior (their lengths are the speaker's). The normal
equations are tridiagonal (:func:`reestimated_times`).
"""

from __future__ import annotations

import numpy as np

from dam.errors import DamError
from dam.phones.arpabet import SIL

__all__ = ["DURATION_KAPPA", "MIN_DURATION", "duration_stats", "reestimated_times"]

#: Occurrences of weight pulling a rare phone's duration mean and spread toward every speech phone's.
DURATION_KAPPA = 10.0
#: Seconds: no re-estimated phone is shorter (an aligner's frames are 10 ms).
MIN_DURATION = 0.01


def duration_stats(alignments, phones) -> tuple[np.ndarray, np.ndarray]:
    """Each phone's duration mean and spread (s) in ``alignments``, shrunk toward all speech phones'
    by :data:`DURATION_KAPPA` occurrences; NaN for silence and phones never seen.

    Parameters
    ----------
    alignments : sequence of Alignment, the training takes' phones
    phones : sequence of str, the labels to give priors for (a model's phones)

    Returns
    -------
    mean, spread : (len(phones),) float64
    """
    durations = {}
    for a in alignments:
        for p in a.phones:
            if p.label != SIL:
                durations.setdefault(p.label, []).append(p.end - p.start)
    mean, spread = np.full(len(phones), np.nan), np.full(len(phones), np.nan)
    if not durations:
        return mean, spread
    every = np.concatenate([np.asarray(v) for v in durations.values()])
    m0, v0 = every.mean(), every.var()
    for i, label in enumerate(phones):
        d = np.asarray(durations.get(label, []))
        if label == SIL or not len(d):
            continue
        mean[i] = (d.sum() + DURATION_KAPPA * m0) / (len(d) + DURATION_KAPPA)
        spread[i] = np.sqrt((((d - mean[i]) ** 2).sum() + DURATION_KAPPA * v0) / (len(d) + DURATION_KAPPA))
    return mean, spread


def reestimated_times(starts, durations, mean, spread, sigma_b: float) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous phones' starts and durations with the inner boundaries re-estimated (the module
    docstring's MAP); arrays, so synthesis makes no Alignment for them.

    Parameters
    ----------
    starts, durations : (n_phones,) s_j, d_j of contiguous phones
    mean, spread : (n_phones,) each phone's duration prior (s), NaN for none (pauses, unseen phones)
    sigma_b : float
        The aligner's boundary error (s); 0 returns ``starts`` and ``durations`` themselves.

    Returns
    -------
    starts, durations : (n_phones,), the first start and the last end kept; ``starts`` and
    ``durations`` themselves where no phone has a prior, or where the phones cannot all keep
    :data:`MIN_DURATION`.
    """
    n = len(starts)
    mean, spread = np.asarray(mean, dtype=np.float64), np.asarray(spread, dtype=np.float64)
    if mean.shape != (n,) or spread.shape != (n,):
        raise DamError(f"mean and spread must give each of the {n} phones one duration prior, got shapes "
                       f"{mean.shape} and {spread.shape}")
    if not (np.isfinite(sigma_b) and sigma_b >= 0):
        raise DamError(f"sigma_b must be a boundary error in seconds >= 0, got {sigma_b!r}")
    w = np.where(np.isfinite(mean) & (spread > 0), 1.0 / np.where(spread > 0, spread, 1.0) ** 2, 0.0)
    if sigma_b == 0 or n < 2 or not w.any():
        return starts, durations
    from scipy.linalg import solveh_banded

    b = np.r_[starts, starts[-1] + durations[-1]]               # (n + 1,) boundaries, the ends kept
    mu = np.nan_to_num(mean)
    wb = 1.0 / sigma_b ** 2
    # normal equations over the inner boundaries b_1 .. b_{n-1}: phone j joins b_j and b_{j+1}
    diag = wb + w[:-1] + w[1:]
    rhs = wb * b[1:-1] + w[:-1] * mu[:-1] - w[1:] * mu[1:]
    rhs[0] += w[0] * b[0]
    rhs[-1] += w[-1] * b[-1]
    if n == 2:                                                  # one boundary (scipy wants a band of two)
        inner = rhs / diag
    else:
        banded = np.zeros((2, n - 1))
        banded[0, 1:] = -w[1:-1]
        banded[1] = diag
        inner = solveh_banded(banded, rhs)
    d = np.diff(np.r_[b[0], inner, b[-1]])                      # sums to the span
    if (d < MIN_DURATION).any():
        # the phones below MIN_DURATION take it from the others, in proportion to what they have above it
        d = np.maximum(d, MIN_DURATION)
        room, excess = d - MIN_DURATION, d.sum() - (b[-1] - b[0])
        if not room.sum() > excess:
            return starts, durations
        d -= room * (excess / room.sum())
    edges = b[0] + np.r_[0.0, np.cumsum(d)]
    edges[-1] = b[-1]
    return edges[:-1], np.diff(edges)
