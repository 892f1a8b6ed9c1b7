"""The animeme: a phone's polynomial shape over its local time (DESIGN.md section 4).

``A(u) = Σ_m a_m u^m`` with ``u = (t − s_j)/d_j`` clamped to ``[-U, 1 + U]``; its basis
(:func:`animeme_powers`, the E-step's design columns) and its values and derivatives at the
phone's ends (:func:`joint_derivatives`, the search's smoothness cost). The dominances that weight
animemes are :mod:`dam.model.dominance`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CLAMP", "animeme", "animeme_powers", "joint_derivatives"]

CLAMP = 1.0       # U: the animeme is evaluated on [-U, 1 + U] only


def animeme(u, coef, *, clamp: float = CLAMP, order: int = 0) -> np.ndarray:
    """Animeme ``A(u) = Σ_m a_m u^m`` or its ``order``-th derivative in ``u``, ``u`` clamped.

    Parameters
    ----------
    u : (...,) float
        Local times ``t_j``.
    coef : (..., M+1) float
        Coefficients ``a_0 .. a_M`` (ascending, as numpy.polynomial), broadcast against ``u``.
    clamp : float
        ``U``: ``u`` is clamped to ``[-U, 1 + U]``; outside, the derivatives are 0.
    order : int
        Derivative order ``r >= 0`` with respect to ``u``.

    Returns
    -------
    (...,) float64
    """
    u = np.asarray(u, dtype=np.float64)
    coef = np.asarray(coef, dtype=np.float64)
    M = coef.shape[-1] - 1
    uc = np.clip(u, -clamp, 1.0 + clamp)
    if order > M:
        return np.zeros(np.broadcast_shapes(u.shape, coef.shape[:-1]))
    m = np.arange(order, M + 1)
    falling = np.prod(m[:, None] - np.arange(order)[None, :], axis=1) if order else np.ones(len(m))
    c = coef[..., order:] * falling
    out = c[..., -1] * np.ones_like(uc)
    for i in range(c.shape[-1] - 2, -1, -1):
        out = out * uc + c[..., i]
    if order:
        out = np.where((u >= -clamp) & (u <= 1.0 + clamp), out, 0.0)
    return out


def animeme_powers(u, degree: int, *, clamp: float = CLAMP) -> np.ndarray:
    """(n, degree+1) ``ũ^m`` for ``m = 0..degree``, ``ũ`` the clamped local time: the animeme's basis."""
    uc = np.clip(np.asarray(u, dtype=np.float64), -clamp, 1.0 + clamp)
    out = np.empty((len(uc), degree + 1))
    out[:, 0] = 1.0
    for m in range(1, degree + 1):
        np.multiply(out[:, m - 1], uc, out=out[:, m])
    return out


def joint_derivatives(coef, *, clamp: float = CLAMP):
    """Animeme values and first two derivatives (in ``u``) at its start and end.

    Parameters
    ----------
    coef : (n_units, n_controls, M+1)

    Returns
    -------
    start, end : (n_units, 3, n_controls) ``d^r A/du^r`` at ``u = 0`` and ``u = 1``, ``r = 0, 1, 2``
    """
    coef = np.asarray(coef, dtype=np.float64)
    start = np.stack([animeme(np.zeros(coef.shape[:2]), coef, clamp=clamp, order=r) for r in range(3)], axis=1)
    end = np.stack([animeme(np.ones(coef.shape[:2]), coef, clamp=clamp, order=r) for r in range(3)], axis=1)
    return start, end
