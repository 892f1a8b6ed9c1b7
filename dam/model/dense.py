"""The pinned formulas evaluated literally on every (frame, phone) pair: the references the sparse
kernels of :mod:`dam.model.dominance` are tested against, and what the plots draw.
"""

from __future__ import annotations

import numpy as np

from dam.model.animeme import CLAMP, animeme
from dam.model.dominance import CENTRE, DELTA, EPS, EXPONENT, time_scale

__all__ = ["dense_dominance", "concatenate_dense"]


def dense_dominance(u, durations, sigma, *, eps: float = EPS, centre: float = CENTRE, exponent: float = EXPONENT,
                    log_magnitude=0.0, timebase: float = 0.0, sigma_after=None) -> np.ndarray:
    """The pinned dominance ``α exp(−(|u − c| (d / d_0)^b)^e / (σ² + ε))`` evaluated literally, neither
    cut off nor normalized (the dense reference's, and what the plots draw).

    Parameters
    ----------
    u : array, local times ``(t − s_j) / d_j``
    durations : array broadcasting with ``u``, d_j
    sigma : array broadcasting with ``u``, the widths (before the centre)
    log_magnitude : array or float, ``log α`` (default 0)
    timebase : float, the fall-off's time (:func:`time_scale`)
    sigma_after : array, optional, the widths after the centre (default ``sigma``)

    Returns
    -------
    D : array of the broadcast shape
    """
    width = np.where(u > centre, sigma if sigma_after is None else sigma_after, sigma)
    x = np.abs(u - centre) * time_scale(durations, timebase)
    return np.exp(log_magnitude - x ** exponent / (width ** 2 + eps))


def concatenate_dense(times, starts, durations, sigma, coef, *, eps: float = EPS, delta: float = DELTA,
                      centre: float = CENTRE, exponent: float = EXPONENT, clamp: float = CLAMP,
                      log_magnitude=None, timebase: float = 0.0, sigma_after=None) -> np.ndarray:
    """The pinned formula evaluated literally on every (frame, phone) pair: the dense reference.

    Parameters
    ----------
    times : (n_frames,)
    starts, durations : (n_phones,)
    sigma : (n_phones, n_controls)
    coef : (n_phones, n_controls, M+1) each occurrence's animeme coefficients
    log_magnitude : (n_phones, n_controls), optional ``log α`` (default 0)
    timebase : float, the fall-off's time (:func:`time_scale`)
    sigma_after : (n_phones, n_controls), optional, the widths after each centre (default ``sigma``)

    Returns
    -------
    (n_frames, n_controls) float64
    """
    t = np.asarray(times, dtype=np.float64)[:, None]
    u = (t - starts) / durations                                      # (n_frames, n_phones)
    D = dense_dominance(u[:, :, None], np.asarray(durations, dtype=np.float64)[:, None], sigma, eps=eps, centre=centre,
                        exponent=exponent, log_magnitude=0.0 if log_magnitude is None else log_magnitude,
                        timebase=timebase, sigma_after=sigma_after)   # (n_frames, n_phones, K)
    A = animeme(u[:, :, None], coef[None], clamp=clamp)               # (n_frames, n_phones, K)
    return (D * A).sum(axis=1) / (D.sum(axis=1) + delta)
