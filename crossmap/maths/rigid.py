"""Rigid and similarity transforms between corresponding point sets (Kabsch 1976, Umeyama 1991).

The least-squares pose of one point set onto another, vectorized over any leading batch axes
(frames), with per-point confidences: the maths under head stabilization
(:mod:`crossmap.headframe`), the actor-to-character similarity and closest-point alignment
(:mod:`crossmap.markers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crossmap.errors import CaptureError, CrossmapError

__all__ = ["rigid_transform", "Similarity", "similarity_transform", "COLLINEAR_TOL"]


#: Below this ratio of the second to the first principal extent the points are collinear.
COLLINEAR_TOL = 1e-6


def _prepare(P, Q, confidence):
    P, Q = np.broadcast_arrays(np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64))
    if P.ndim < 2 or P.shape[-1] != 3:
        raise CrossmapError(f"P and Q must be (..., n_points, 3), got {P.shape}")
    valid = np.isfinite(P).all(axis=-1) & np.isfinite(Q).all(axis=-1)
    if confidence is None:
        w = valid.astype(np.float64)
    else:
        w = np.asarray(confidence, dtype=np.float64)
        try:
            w = np.broadcast_to(w, P.shape[:-1])
        except ValueError:
            raise CrossmapError(f"confidence must broadcast to {P.shape[:-1]}, got {w.shape}") from None
        if not (np.isfinite(w) & (w >= 0)).all():
            raise CrossmapError("confidence must be finite and >= 0")
        w = np.where(valid, w, 0.0)
    return np.where(valid[..., None], P, 0.0), np.where(valid[..., None], Q, 0.0), w


def rigid_transform(P, Q, confidence=None, *, scale: bool = False):
    """Weighted least-squares rigid (or similarity) transform mapping ``P`` onto ``Q``.

    Minimizes ``Σ_i w_i ‖s R P_i + t − Q_i‖²`` over rotations ``R`` (det +1: a reflection in the
    data is corrected, never returned), translations ``t`` and, with ``scale``, ``s > 0``
    (Kabsch 1976; Umeyama 1991). Leading axes are batch axes (frames) and broadcast.

    Parameters
    ----------
    P, Q : (..., n_points, 3) float
        Corresponding points; a point that is NaN in either has weight 0.
    confidence : (..., n_points) float >= 0, optional
        Default 1 for every finite point.
    scale : bool
        Also fit a uniform scale (Umeyama).

    Returns
    -------
    R : (..., 3, 3) float64
    t : (..., 3) float64
    s : (...,) float64
        Only with ``scale=True``.

    A batch entry whose positive-weight points of ``P`` are fewer than three or collinear
    (second principal extent below ``COLLINEAR_TOL`` of the first) has no unique rotation:
    its ``R``, ``t`` (and ``s``) are NaN.
    """
    P, Q, w = _prepare(P, Q, confidence)
    W = w.sum(axis=-1)
    Wsafe = np.where(W > 0, W, 1.0)[..., None, None]
    wt = w[..., None, :] / Wsafe                       # (..., 1, n): normalized confidences
    mp, mq = wt @ P, wt @ Q                            # (..., 1, 3) weighted centroids
    Pc, Qc = P - mp, Q - mq
    PcT = (Pc * wt.swapaxes(-1, -2)).swapaxes(-1, -2)  # (..., 3, n)
    U, S, Vt = np.linalg.svd(PcT @ Qc)                 # weighted cross-covariance H = U S Vᵀ
    D = np.ones(S.shape)
    D[..., 2] = np.sign(np.linalg.det(U @ Vt))
    R = (Vt.swapaxes(-1, -2) * D[..., None, :]) @ U.swapaxes(-1, -2)  # V diag(D) Uᵀ
    lam = np.linalg.eigvalsh(PcT @ Pc)
    degenerate = (W <= 0) | ~(lam[..., 1] > (COLLINEAR_TOL ** 2) * lam[..., 2])
    if scale:
        var = lam.sum(axis=-1)
        s = np.asarray((S * D).sum(axis=-1) / np.where(var > 0, var, 1.0))
    else:
        s = np.ones(W.shape)
    t = mq[..., 0, :] - s[..., None] * (mp @ R.swapaxes(-1, -2))[..., 0, :]
    R[degenerate], t[degenerate], s[degenerate] = np.nan, np.nan, np.nan
    return (R, t, s) if scale else (R, t)


# -- with scale: the similarity between two faces ------------------------------------------------
@dataclass(frozen=True)
class Similarity:
    """``x ↦ s R x + t``: uniform scale, rotation, translation.

    Attributes
    ----------
    s : float
    R : (3, 3) float64, det +1
    t : (3,) float64
    """

    s: float
    R: np.ndarray
    t: np.ndarray

    @classmethod
    def identity(cls) -> "Similarity":
        return cls(1.0, np.eye(3), np.zeros(3))

    def apply(self, X) -> np.ndarray:
        """(..., 3) points mapped."""
        return self.s * (np.asarray(X, dtype=np.float64) @ self.R.T) + self.t

    def apply_vectors(self, D) -> np.ndarray:
        """(..., 3) displacements mapped (rotated and scaled, not translated)."""
        return self.s * (np.asarray(D, dtype=np.float64) @ self.R.T)

    def inverse(self) -> "Similarity":
        return Similarity(1.0 / self.s, self.R.T, -(self.R.T @ self.t) / self.s)


def similarity_transform(P, Q, confidence=None) -> Similarity:
    """The least-squares similarity mapping ``P`` onto ``Q`` (Umeyama 1991).

    Parameters
    ----------
    P, Q : (n, 3) float
        Corresponding points; rows NaN in either are ignored.
    confidence : (n,) float >= 0, optional

    Returns
    -------
    Similarity

    Raises
    ------
    CaptureError
        Fewer than three non-collinear finite correspondences.
    """
    P, Q = np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape != Q.shape:
        raise CaptureError(f"P and Q must both be (n, 3), got {P.shape} and {Q.shape}")
    R, t, s = rigid_transform(P, Q, confidence, scale=True)
    if np.isnan(s):
        n = int((np.isfinite(P).all(axis=1) & np.isfinite(Q).all(axis=1)).sum())
        raise CaptureError(f"a similarity needs 3 non-collinear corresponding points with finite "
                           f"positions; got {n} finite, or all on a line")
    return Similarity(float(s), R, t)
