"""Rigid head stabilization: remove the head's motion from captured markers.

Each frame's head pose is the rigid transform that best maps the reference (neutral-frame)
positions of the head-rigid markers onto that frame's positions, in the weighted least-squares
sense of Kabsch (1976) and Umeyama (1991). Skin slides over the skull and optical markers drop
out or swap, so the fit is robust (:func:`robust_rigid_transform`): a residual scale from
least-median 3-point fits, one for the whole take; a Huber fit on leverage-corrected residual
distances (iteratively reweighted least squares; Tukey's biweight or Geman–McClure on request);
then a least-squares refit without the markers whose residual is beyond any noise. A clean
frame therefore gets exactly the plain least-squares pose, and one marker that slides loses
its weight instead of dragging the head; a NaN marker has weight 0 in that frame.

Conventions: a head pose ``(R, t)`` maps reference positions to frame positions,
``X[f, i] ≈ R[f] @ ref[i] + t[f]``, and the stabilized markers are ``R[f]ᵀ (X[f] − t[f])``.
All fits are vectorized over frames (batched 3×3 SVDs), never a Python loop per frame.

Head-rigid points come from the rig: marker sites on faces whose corners are all in the rig's
``head_rigid`` region (every authored character has one), the region's vertices for dense
tracks, or else the vertices that no control moves (:func:`unmoved_vertices`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from itertools import combinations
from math import comb
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from crossmap.errors import CaptureError, CrossmapError

__all__ = ["rigid_transform", "robust_weights", "robust_loss", "robust_rigid_transform", "RobustFit", "LOSSES",
           "HeadPoses", "StabilizeDiagnostics", "StabilizeWarning", "stabilize", "choose_reference",
           "interpolate_poses", "NEAR_COLLINEAR", "unmoved_vertices", "head_rigid_vertices", "head_rigid_sites",
           "head_rigid_markers"]

#: Tuning constant of each loss in units of the residual scale σ, for 95% asymptotic efficiency
#: under isotropic Gaussian noise. The residual is a 3-D distance, so these are computed from
#: the efficiency of a radial M-estimator of 3-D location (numerical quadrature over the chi
#: distribution with 3 degrees of freedom), not the 1-D regression constants (Huber 1.345,
#: Tukey 4.685, which would give Tukey 91% here).
LOSSES = {"huber": 1.628, "tukey": 5.490, "geman-mcclure": 4.337}

#: Median of the chi distribution with 3 degrees of freedom: median(‖r‖) = 1.5382 σ for
#: isotropic Gaussian residuals of per-coordinate deviation σ.
_CHI3_MEDIAN = 1.5381722

#: Below this ratio of the second to the first principal extent the points are collinear.
COLLINEAR_TOL = 1e-6

#: :func:`stabilize` treats a frame's rigid markers as collinear when their second principal
#: extent is below this many residual scales: the head's roll about their line would be noise.
NEAR_COLLINEAR = 10.0


class StabilizeWarning(UserWarning):
    """Frames whose head pose could not be fitted and was interpolated from their neighbours."""


# -- weighted Kabsch / Umeyama ----------------------------------------------------------------
def _prepare(P, Q, weights):
    P, Q = np.broadcast_arrays(np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64))
    if P.ndim < 2 or P.shape[-1] != 3:
        raise CrossmapError(f"P and Q must be (..., n_points, 3), got {P.shape}")
    valid = np.isfinite(P).all(axis=-1) & np.isfinite(Q).all(axis=-1)
    if weights is None:
        w = valid.astype(np.float64)
    else:
        w = np.asarray(weights, dtype=np.float64)
        try:
            w = np.broadcast_to(w, P.shape[:-1])
        except ValueError:
            raise CrossmapError(f"weights must broadcast to {P.shape[:-1]}, got {w.shape}") from None
        if not (np.isfinite(w) & (w >= 0)).all():
            raise CrossmapError("weights must be finite and >= 0")
        w = np.where(valid, w, 0.0)
    return np.where(valid[..., None], P, 0.0), np.where(valid[..., None], Q, 0.0), w


def rigid_transform(P, Q, weights=None, *, scale: bool = False):
    """Weighted least-squares rigid (or similarity) transform mapping ``P`` onto ``Q``.

    Minimizes ``Σ_i w_i ‖s R P_i + t − Q_i‖²`` over rotations ``R`` (det +1: a reflection in the
    data is corrected, never returned), translations ``t`` and, with ``scale``, ``s > 0``
    (Kabsch 1976; Umeyama 1991). Leading axes are batch axes (frames) and broadcast.

    Parameters
    ----------
    P, Q : (..., n_points, 3) float
        Corresponding points; a point that is NaN in either has weight 0.
    weights : (..., n_points) float >= 0, optional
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
    P, Q, w = _prepare(P, Q, weights)
    W = w.sum(axis=-1)
    Wsafe = np.where(W > 0, W, 1.0)[..., None, None]
    wt = w[..., None, :] / Wsafe                       # (..., 1, n): normalized weights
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


# -- robust reweighting -----------------------------------------------------------------------
def _tuning(loss, c) -> float:
    if loss not in LOSSES:
        raise CrossmapError(f"loss must be one of {', '.join(LOSSES)}, got {loss!r}")
    c = LOSSES[loss] if c is None else float(c)
    if not c > 0:
        raise CrossmapError(f"the tuning constant c must be > 0, got {c}")
    return c


def robust_weights(u, loss: str = "huber", c: float | None = None) -> np.ndarray:
    """IRLS weights ``ψ(u)/u`` of a robust loss at residuals ``u`` in units of the scale.

    Parameters
    ----------
    u : (...) float >= 0
        Residual distance divided by the residual scale σ; NaN gives weight 0.
    loss : {"huber", "tukey", "geman-mcclure"}
    c : float, optional
        Tuning constant in units of σ; default ``LOSSES[loss]``.

    Returns
    -------
    (...) float64 in [0, 1]: Huber ``min(1, c/u)``, Tukey ``(1 − (u/c)²)²`` for ``u < c`` else
    0, Geman–McClure ``1 / (1 + (u/c)²)²``.
    """
    c = _tuning(loss, c)
    u = np.abs(np.asarray(u, dtype=np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        if loss == "huber":
            w = np.where(u <= c, 1.0, c / u)
        elif loss == "tukey":
            w = np.where(u < c, (1.0 - (u / c) ** 2) ** 2, 0.0)
        else:
            w = 1.0 / (1.0 + (u / c) ** 2) ** 2
    return np.where(np.isnan(u), 0.0, w)


def robust_loss(u, loss: str = "huber", c: float | None = None) -> np.ndarray:
    """The loss ``ρ(u)`` whose IRLS weights are :func:`robust_weights` (``ρ'(u) = u·w(u)``).

    Huber ``u²/2`` up to ``c`` then ``c·u − c²/2``; Tukey ``c²/6 · (1 − (1 − (u/c)²)³)`` up to
    ``c`` then ``c²/6``; Geman–McClure ``(u²/2) / (1 + (u/c)²)``. NaN gives 0.
    """
    c = _tuning(loss, c)
    u = np.abs(np.asarray(u, dtype=np.float64))
    if loss == "huber":
        rho = np.where(u <= c, 0.5 * u ** 2, c * u - 0.5 * c ** 2)
    elif loss == "tukey":
        rho = c ** 2 / 6.0 * (1.0 - np.clip(1.0 - (u / c) ** 2, 0.0, None) ** 3)
    else:
        rho = 0.5 * u ** 2 / (1.0 + (u / c) ** 2)
    return np.where(np.isnan(u), 0.0, rho)


class RobustFit(NamedTuple):
    """Result of :func:`robust_rigid_transform` (leading axes are the batch axes).

    Attributes
    ----------
    R : (..., 3, 3) float64
    t : (..., 3) float64
    s : (...,) float64
        1 unless fitted with ``scale=True``.
    weights : (..., n_points) float64
        Weight of each point in the final fit, in [0, 1] times the prior; 0 for NaN points.
    residuals : (..., n_points) float64
        Distance ``‖s R P_i + t − Q_i‖``; NaN for NaN points.
    sigma : (...,) float64
        Residual scale σ the weights were computed with (NaN where nothing was visible).
    n_iter : int
        IRLS iterations of the final pass.
    """

    R: np.ndarray
    t: np.ndarray
    s: np.ndarray
    weights: np.ndarray
    residuals: np.ndarray
    sigma: np.ndarray
    n_iter: int


def _residuals(P, Q, R, t, s):
    fitted = s[..., None, None] * (P @ R.swapaxes(-1, -2)) + t[..., None, :]
    return np.linalg.norm(fitted - Q, axis=-1)


def _fit(P, Q, w, scale):
    """(R, t, s) of :func:`rigid_transform`, with ``s = 1`` for a rigid fit."""
    if scale:
        return rigid_transform(P, Q, w, scale=True)
    R, t = rigid_transform(P, Q, w)
    return R, t, np.where(np.isnan(R[..., 0, 0]), np.nan, 1.0)


def _triplets(n: int, n_subsets: int, seed: int) -> np.ndarray:
    """(m, 3) int64 point triplets: all of them when there are at most ``n_subsets``."""
    if comb(n, 3) <= n_subsets:
        return np.array(list(combinations(range(n), 3)), dtype=np.int64).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    return np.argsort(rng.random((n_subsets, n)), axis=1)[:, :3].astype(np.int64)


def _median_scale(P, Q, w0, scale, n_subsets, seed, chunk_size=1 << 21):
    """(B,) residual scale of a flat batch ``P, Q (B, n, 3)`` from least-median 3-point fits.

    Per entry, the minimal (3-point) fit with the smallest h-th residual,
    ``h = floor((n + 3) / 2)`` (past the median, and past the three fitted points, which any
    triplet fits to zero): least median of squares (Rousseeuw 1984), which a plain fit's
    residuals are not, as they spread one bad marker's error over all of them. The scale is
    the median residual of the points outside the chosen triplet over 1.538; a 3-point fit of
    noisy points is itself off, so it errs large, and the first reweighting keeps every inlier.
    """
    n = P.shape[-2]
    trip = _triplets(n, n_subsets, seed)
    outside = np.ones((len(trip), n), dtype=bool)
    outside[np.arange(len(trip))[:, None], trip] = False
    sigma = np.full(len(P), np.nan)
    h = np.clip((np.count_nonzero(w0 > 0, axis=1) + 3) // 2, 3, n) - 1
    step = max(1, chunk_size // (len(trip) * n))
    for a in range(0, len(P), step):
        b = slice(a, a + step)
        Rk, tk, sk = _fit(P[b][:, trip], Q[b][:, trip], w0[b][:, trip], scale)
        r = np.where(w0[b][:, None] > 0, _residuals(P[b][:, None], Q[b][:, None], Rk, tk, sk), np.nan)
        score = np.take_along_axis(np.sort(np.where(np.isnan(r), np.inf, r), axis=-1),
                                   h[b][:, None, None], axis=-1)[..., 0]
        score = np.where(np.isnan(sk), np.inf, score)
        best = np.argmin(score, axis=1)
        pick = np.arange(len(best))
        rest = np.where(outside[best] & np.isfinite(score[pick, best])[:, None], r[pick, best], np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # nothing outside the triplet
            sigma[b] = np.nanmedian(rest, axis=1) / _CHI3_MEDIAN
    return sigma


def _inertia_inverse(P, w):
    """Centred points ``(B, n, 3)``, ``W (B,)`` and the inverse inertia tensor ``(B, 3, 3)``."""
    W = w.sum(axis=-1)
    Wsafe = np.where(W > 0, W, 1.0)
    pc = P - ((w[:, None, :] @ P) / Wsafe[:, None, None])
    sq = (pc ** 2).sum(axis=-1)
    M = (w * sq).sum(axis=-1)[:, None, None] * np.eye(3) - (pc * w[..., None]).swapaxes(1, 2) @ pc
    return pc, sq, Wsafe, np.linalg.pinv(M)


def _leverage(P, w, scale):
    """(B, n) leverage of each point in the weighted rigid (or similarity) fit of ``P (B, n, 3)``.

    Linearized, a point's residual has covariance ``σ² (I − H_ii)`` with ``H`` the hat matrix
    of the pose parameters; the per-coordinate share is ``h_i = tr(H_ii) / 3``. About the
    weighted centroid the rotation, translation and scale columns are orthogonal, so
    ``H_ii = w_i ([p_i]× M⁻¹ [p_i]×ᵀ + I/W [+ p_i p_iᵀ / Σ w|p|²])`` with
    ``M = Σ w (|p|² I − p pᵀ)`` the inertia tensor, and
    ``tr(H_ii) = w_i (|p_i|² tr(M⁻¹) − p_iᵀ M⁻¹ p_i + 3/W [+ |p_i|² / Σ w|p|²])``. A marker far
    from the others' centroid steers the rotation and so shows a smaller residual for the same
    noise.
    """
    pc, sq, W, Minv = _inertia_inverse(P, w)
    tr = sq * np.trace(Minv, axis1=-2, axis2=-1)[:, None] - np.einsum("bni,bij,bnj->bn", pc, Minv, pc)
    tr = tr + 3.0 / W[:, None]
    if scale:
        tot = (w * sq).sum(axis=-1)
        tr = tr + sq / np.where(tot > 0, tot, 1.0)[:, None]
    return np.clip(w * tr / 3.0, 0.0, 1.0)


def _studentized(P, Q, fit, w0, h):
    """Residual distances over ``sqrt(1 − h)``; NaN for invisible points, 0 for exact ones."""
    r = _residuals(P, Q, *fit)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(h < 1.0 - 1e-9, r / np.sqrt(1.0 - h), 0.0)
    return np.where(w0 > 0, u, np.nan)


def _irls(P, Q, w0, h, start, sigma, scale, loss, c, max_iter, tol):
    """Iteratively reweighted fits of a flat batch at the fixed scales ``sigma (B,)``.

    An entry stops as soon as its weights settle (no change above ``tol``; a clean frame
    settles before any refit), so the cost follows the typical entry, not the slowest one.
    """
    R, t, s = (np.array(a) for a in start)
    w = np.array(w0)
    active = np.flatnonzero(~np.isnan(sigma) & ~np.isnan(R[:, 0, 0]))
    n_iter = 0
    while len(active) and n_iter < max_iter:
        a = active
        u = _studentized(P[a], Q[a], (R[a], t[a], s[a]), w0[a], h[a]) / sigma[a, None]
        w_new = w0[a] * robust_weights(u, loss, c)
        moved = np.abs(w_new - w[a]).max(axis=1, initial=0.0) > tol
        a, w_new = a[moved], w_new[moved]
        if not len(a):
            break
        n_iter += 1
        Rn, tn, sn = _fit(P[a], Q[a], w_new, scale)
        ok = ~np.isnan(Rn[:, 0, 0])  # else keep the previous fit: too few points left
        R[a[ok]], t[a[ok]], s[a[ok]], w[a[ok]] = Rn[ok], tn[ok], sn[ok], w_new[ok]
        active = a[ok]
    return R, t, s, w, n_iter


def robust_rigid_transform(P, Q, weights=None, *, scale: bool = False, loss: str = "huber",
                           c: float | None = None, reject: float | None = 7.0, pooled: bool = False,
                           max_iter: int = 50, tol: float = 1e-3, min_sigma: float | None = None,
                           n_subsets: int = 64, seed: int = 0) -> RobustFit:
    """:func:`rigid_transform` made robust to markers that slide, swap or glitch.

    1. **Scale.** The least-median start is the fit to three points (all triplets, or
       ``n_subsets`` random ones when there are more) whose h-th smallest residual over the
       ``n`` visible points, ``h = floor((n + 3) / 2)``, is smallest (least median of squares,
       Rousseeuw 1984: it survives one bad marker among 4 or 5, two among 6). ``σ`` is the
       median residual of the other points over 1.538 (the median length of a 3-D Gaussian
       residual in units of its per-coordinate deviation).
    2. **Huber IRLS** at that fixed ``σ``, from the plain fit: weights
       ``w_i · robust_weights(u_i)`` with ``u_i = r_i / (σ sqrt(1 − h_i))`` the studentized
       residual (``h_i`` the point's leverage: a marker far from the others steers the rotation
       and shows a smaller residual for the same noise), refit, until no weight changes by more
       than ``tol``. Huber's loss is convex, so this has one minimum whatever the start.
    3. ``σ`` is re-estimated from the Huber fit's median studentized residual (the 3-point fit
       of step 1 is noisier than a full one) and step 2 repeated. With ``pooled``, steps 1–3
       make one scale for the whole batch, the median over at most 1024 evenly spaced entries.
    4. For ``loss="tukey"`` or ``"geman-mcclure"``, IRLS with that loss from the Huber fit at
       the same ``σ``. (Started anywhere else, a redescending loss on a few head markers can
       settle on rejecting good markers of a poorly conditioned frame.)
    5. **Rejection.** Unless ``reject`` is None, a final least-squares fit on the points with
       ``u_i < reject``. The default 7 is beyond any Gaussian residual (3-D tail probability
       1e-10), so a clean frame gets exactly the plain least-squares fit (the most efficient
       one: with 6 head markers any down-weighting of good ones costs accuracy), a marker that
       slid far is dropped, and one that slid a little keeps only Huber's bounded pull.

    An entry whose reweighting would leave fewer than three non-collinear points keeps its
    previous fit.

    Parameters
    ----------
    P, Q : (..., n_points, 3) float
    weights : (..., n_points) float >= 0, optional
        Prior weights (e.g. marker confidences); NaN points get 0.
    scale : bool
    loss : {"huber", "tukey", "geman-mcclure"}
    c : float, optional
        Tuning constant of ``loss`` in units of σ (default ``LOSSES[loss]``); the Huber stages
        use ``LOSSES["huber"]`` unless ``loss`` is Huber.
    reject : float or None
        Studentized residual (in σ) above which the final fit drops a point.
    pooled : bool
        One σ for the whole batch. A take's marker noise is the same in every frame, and a few
        head markers per frame give a scale too noisy to tell a slid marker from a poorly
        conditioned fit.
    max_iter : int
        Most IRLS iterations per stage.
    tol : float
    min_sigma : float, optional
        Floor on σ, so noise-free data do not divide by zero; default ``1e-9`` times the RMS
        extent of ``P``.
    n_subsets : int
        Most triplets tried for the scale.
    seed : int
        Seed of the random triplets (used only when there are more than ``n_subsets``).

    Returns
    -------
    RobustFit
        ``weights`` are the final fit's: the prior times 0 or 1 after rejection, the IRLS
        weights when ``reject`` is None.
    """
    if max_iter < 1:
        raise CrossmapError(f"max_iter must be >= 1, got {max_iter}")
    if n_subsets < 1:
        raise CrossmapError(f"n_subsets must be >= 1, got {n_subsets}")
    if reject is not None and not reject > 0:
        raise CrossmapError(f"reject must be > 0 (in units of sigma) or None, got {reject}")
    _tuning(loss, c)
    P, Q = np.broadcast_arrays(np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64))
    P, Q, w0 = _prepare(P, Q, weights)  # invisible points are zero with weight 0 from here on
    batch, n = P.shape[:-2], P.shape[-2]
    P, Q, w0 = P.reshape(-1, n, 3), Q.reshape(-1, n, 3), w0.reshape(-1, n)
    if min_sigma is None:
        seen = P[w0 > 0]
        extent = float(np.sqrt(((seen - seen.mean(axis=0)) ** 2).sum(axis=1).mean())) if len(seen) else 1.0
        min_sigma = 1e-9 * max(extent, np.finfo(float).tiny)
    h = _leverage(P, w0, scale)
    # The scale: least-median fits, then the median residual of a Huber fit from it. Pooled,
    # it is one median over the batch, and 1024 entries estimate it as well as all of them.
    sel = (np.unique(np.linspace(0, len(P) - 1, min(len(P), 1024)).round().astype(np.int64)) if pooled
           else np.arange(len(P)))
    plain = _fit(P, Q, w0, scale)
    c_huber = c if loss == "huber" else None

    def settle(sigma):
        if pooled:
            sigma = np.full(len(sel), np.nanmedian(sigma) if np.isfinite(sigma).any() else np.nan)
        return np.where(np.isnan(sigma), np.nan, np.maximum(sigma, min_sigma))

    sigma = settle(_median_scale(P[sel], Q[sel], w0[sel], scale, n_subsets, seed))
    sub = _irls(P[sel], Q[sel], w0[sel], h[sel], [a[sel] for a in plain], sigma, scale, "huber", c_huber,
                max_iter, tol)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # entries with no visible point
        sigma = settle(np.nanmedian(_studentized(P[sel], Q[sel], sub[:3], w0[sel], h[sel]), axis=-1) / _CHI3_MEDIAN)
    sigma = np.full(len(P), sigma[0]) if pooled else sigma
    *fit, w, n_iter = _irls(P, Q, w0, h, plain, sigma, scale, "huber", c_huber, max_iter, tol)
    if loss != "huber":
        *fit, w, n_iter = _irls(P, Q, w0, h, fit, sigma, scale, loss, c, max_iter, tol)
    if reject is not None:
        u = _studentized(P, Q, fit, w0, h) / np.where(np.isnan(sigma), 1.0, sigma)[:, None]
        w_kept = np.where(u < reject, w0, 0.0)
        clean = ~(w_kept != w0).any(axis=1)
        for old, new in zip(fit, plain):
            old[clean] = new[clean]
        w[clean] = w0[clean]
        cut = np.flatnonzero(~clean)
        refit = _fit(P[cut], Q[cut], w_kept[cut], scale)
        ok = ~np.isnan(refit[0][:, 0, 0])
        w[cut[ok]] = w_kept[cut[ok]]
        for old, new in zip(fit, refit):
            old[cut[ok]] = new[ok]
    R, t, s = fit
    r = np.where(w0 > 0, _residuals(P, Q, R, t, s), np.nan)
    return RobustFit(R.reshape(batch + (3, 3)), t.reshape(batch + (3,)), s.reshape(batch),
                     w.reshape(batch + (n,)), r.reshape(batch + (n,)), sigma.reshape(batch), n_iter)


# -- per-frame head poses -------------------------------------------------------------------
class HeadPoses(NamedTuple):
    """Per-frame head pose: ``X[f] ≈ R[f] @ ref + t[f]`` for head-rigid points.

    Attributes
    ----------
    R : (n_frames, 3, 3) float64
    t : (n_frames, 3) float64
    """

    R: np.ndarray
    t: np.ndarray

    def apply(self, X) -> np.ndarray:
        """Reference-pose points ``X (n_frames, n, 3)`` (or ``(n, 3)``) placed in each frame's pose."""
        return np.einsum("fij,f...j->f...i", self.R, np.broadcast_to(X, (len(self.R),) + np.shape(X)[-2:])) \
            + self.t[:, None]

    def remove(self, X) -> np.ndarray:
        """Frame points ``X (n_frames, n, 3)`` brought back to the reference pose: ``Rᵀ(x − t)``."""
        return np.einsum("fji,fnj->fni", self.R, np.asarray(X, dtype=np.float64) - self.t[:, None])


@dataclass(frozen=True)
class StabilizeDiagnostics:
    """What :func:`stabilize` measured, for a report.

    Attributes
    ----------
    reference_frame : int or None
        The frame that defines the reference pose (None when positions were given).
    rigid_idx : (n_rigid,) int64
        Marker indices used as head-rigid points.
    weights : (n_frames, n_rigid) float64
        Robust weight of each rigid marker per frame (1 trusted, 0 rejected or missing): a
        marker that slid shows up as a run of low weights.
    residuals : (n_frames, n_rigid) float64
        Distance of each rigid marker from where the head pose puts it, capture units; NaN
        where missing.
    rms : (n_frames,) float64
        Weighted RMS rigid residual ``sqrt(Σ w r² / Σ w)`` per frame; NaN with no visible point.
    sigma : (n_frames,) float64
        Robust residual scale of each frame's fit (NaN in interpolated frames).
    n_visible : (n_frames,) int64
        Visible rigid markers per frame.
    interpolated : (n_frames,) bool
        Frames with fewer than three non-collinear visible rigid markers, whose pose was
        interpolated from the neighbouring fitted frames.
    n_iter : int
        IRLS iterations of the final fit.
    """

    reference_frame: int | None
    rigid_idx: np.ndarray
    weights: np.ndarray
    residuals: np.ndarray
    rms: np.ndarray
    sigma: np.ndarray
    n_visible: np.ndarray
    interpolated: np.ndarray
    n_iter: int

    def downweighted(self, threshold: float = 0.5) -> np.ndarray:
        """(n_rigid,) fraction of the frames where each rigid marker is visible but weighted
        below ``threshold`` (NaN for a marker never seen): which marker slid."""
        seen = ~np.isnan(self.residuals)
        low = seen & (self.weights < threshold)
        n = seen.sum(axis=0)
        return np.where(n > 0, low.sum(axis=0) / np.maximum(n, 1), np.nan)


def interpolate_poses(R, t, valid) -> HeadPoses:
    """Fill the frames where ``valid`` is False from their neighbours.

    Rotations are interpolated by SLERP between the nearest valid frames on each side,
    translations linearly; frames before the first (after the last) valid frame hold its pose.

    Parameters
    ----------
    R : (n_frames, 3, 3) float
    t : (n_frames, 3) float
    valid : (n_frames,) bool

    Returns
    -------
    HeadPoses
    """
    R, t = np.array(R, dtype=np.float64), np.array(t, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    keys = np.flatnonzero(valid)
    if len(keys) == 0:
        raise CaptureError("no frame has a head pose to interpolate from")
    fill = np.flatnonzero(~valid)
    if len(fill) == 0:
        return HeadPoses(R, t)
    if len(keys) == 1:
        R[fill], t[fill] = R[keys[0]], t[keys[0]]
        return HeadPoses(R, t)
    at = np.clip(fill, keys[0], keys[-1]).astype(np.float64)
    R[fill] = Slerp(keys.astype(np.float64), Rotation.from_matrix(R[keys]))(at).as_matrix()
    t[fill] = np.column_stack([np.interp(fill, keys, t[keys, d]) for d in range(3)])
    return HeadPoses(R, t)


def choose_reference(X, rigid_idx) -> int:
    """The default reference frame: the least deformed head among the best-covered frames.

    Candidates are the frames in which the most rigid markers are visible (all of them, in a
    clean take). Rigid-motion-invariant signature of a frame: the distances between its rigid
    markers (at most 16, evenly subsampled, so long dense takes stay cheap). The chosen frame is
    the candidate whose distances are closest (mean absolute difference) to their median over
    the candidates: no marker has slid there. Ties go to the earliest frame.

    Parameters
    ----------
    X : (n_frames, n_markers, 3) float
    rigid_idx : (n_rigid,) int

    Returns
    -------
    int
    """
    X, rigid_idx = _check_capture(X, rigid_idx)
    pts = X[:, rigid_idx[np.linspace(0, len(rigid_idx) - 1, min(16, len(rigid_idx))).round().astype(int)]]
    seen = np.isfinite(pts[..., 0])
    count = seen.sum(axis=1)
    if count.max() < 3:
        raise CaptureError(f"no frame shows 3 of the {len(rigid_idx)} head-rigid markers")
    cand = np.flatnonzero(count == count.max())
    i, j = np.triu_indices(pts.shape[1], k=1)
    D = np.linalg.norm(pts[cand][:, i] - pts[cand][:, j], axis=-1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pairs never seen together
        score = np.nanmean(np.abs(D - np.nanmedian(D, axis=0)), axis=1)
    return int(cand[np.argmin(np.where(np.isnan(score), np.inf, score))])


def _check_capture(X, rigid_idx):
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3 or X.shape[0] == 0:
        raise CaptureError(f"X must be (n_frames, n_markers, 3) with n_frames > 0, got {X.shape}")
    idx = np.asarray(rigid_idx)
    if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
        raise CaptureError(f"rigid_idx must be a 1-D array of marker indices, got {idx.dtype} {idx.shape}")
    idx = idx.astype(np.int64)
    if len(idx) < 3:
        raise CaptureError(f"rigid_idx needs at least 3 head-rigid markers, got {len(idx)}")
    if idx.min() < 0 or idx.max() >= X.shape[1]:
        raise CaptureError(f"rigid_idx indexes markers outside [0, {X.shape[1]}): range [{idx.min()}, {idx.max()}]")
    if len(np.unique(idx)) != len(idx):
        raise CaptureError("rigid_idx repeats a marker")
    return X, idx


def _fit_poses(X_rigid, ref_rigid, weights, options):
    """Robust poses, and which frames have them: ``ok`` False where the markers the fit used
    are fewer than three or nearly collinear (their second principal extent, RMS about the
    centroid, below ``NEAR_COLLINEAR`` residual scales: the roll about their line is then
    noise)."""
    fit = robust_rigid_transform(ref_rigid, X_rigid, weights, pooled=True, **options)
    used = np.where(fit.weights > 0, 1.0, 0.0)
    n = np.maximum(used.sum(axis=1), 1.0)[:, None, None]
    P = np.where(np.isnan(ref_rigid), 0.0, ref_rigid)
    centre = (used @ P)[:, None] / n
    Pc = (P[None] - centre) * used[..., None]
    extent = np.sqrt(np.clip(np.linalg.eigvalsh(Pc.swapaxes(1, 2) @ Pc / n)[:, 1], 0.0, None))
    ok = ~np.isnan(fit.R[:, 0, 0]) & (extent >= NEAR_COLLINEAR * np.nan_to_num(fit.sigma))
    if not ok.any():
        raise CaptureError("no frame has 3 non-collinear visible head-rigid markers")
    return fit, ok


def stabilize(X, reference, rigid_idx, *, weights=None, loss: str = "huber", c: float | None = None,
              reject: float | None = 7.0, max_iter: int = 50):
    """Map every frame's markers into the reference head pose.

    Parameters
    ----------
    X : (n_frames, n_markers, 3) float
        Marker positions, NaN where missing.
    reference : int, (n_markers, 3) float or None
        The neutral frame whose head pose becomes the reference, or reference positions (only
        the rigid markers' are used). None chooses a frame (:func:`choose_reference`: the
        least deformed head among frames with the most visible rigid markers). A rigid marker
        missing from the reference gets the median of its first-pass stabilized positions.
    rigid_idx : (n_rigid,) int
        Head-rigid markers (:func:`head_rigid_markers`), at least 3.
    weights : (n_rigid,) or (n_frames, n_rigid) float >= 0, optional
        Prior confidence of each rigid marker.
    loss, c, reject, max_iter
        Robust fit per frame (:func:`robust_rigid_transform`), with one residual scale for
        the take (``pooled``): marker noise does not change from frame to frame.

    Returns
    -------
    X_stable : (n_frames, n_markers, 3) float64
        ``R[f]ᵀ (X[f] − t[f])``: every marker (rigid or not) in the reference head pose; NaN
        stays NaN.
    poses : HeadPoses
        ``R (n_frames, 3, 3)``, ``t (n_frames, 3)`` with ``X[f] ≈ R[f] @ ref + t[f]``.
    diagnostics : StabilizeDiagnostics

    Warns
    -----
    StabilizeWarning
        When frames lack three non-collinear visible rigid markers (collinear: second
        principal extent below ``NEAR_COLLINEAR`` residual scales); their pose is interpolated
        (SLERP / linear) from the neighbouring fitted frames and flagged in the diagnostics.
    """
    X, rigid_idx = _check_capture(X, rigid_idx)
    options = dict(loss=loss, c=c, reject=reject, max_iter=max_iter)
    n_frames = len(X)
    if reference is None:
        ref_frame = choose_reference(X, rigid_idx)
        ref = X[ref_frame]
    elif np.ndim(reference) == 0:
        if not isinstance(reference, (int, np.integer)) or not -n_frames <= reference < n_frames:
            raise CaptureError(f"reference frame must be an integer in [0, {n_frames}), got {reference!r}")
        ref_frame = int(reference) % n_frames
        ref = X[ref_frame]
    else:
        ref_frame = None
        ref = np.asarray(reference, dtype=np.float64)
        if ref.shape != X.shape[1:]:
            raise CaptureError(f"reference positions must be {X.shape[1:]}, got {ref.shape}")
    ref_rigid = ref[rigid_idx].copy()
    X_rigid = X[:, rigid_idx]
    missing = np.isnan(ref_rigid[:, 0])
    if (~missing).sum() < 3:
        raise CaptureError(f"the reference shows only {(~missing).sum()} of the {len(rigid_idx)} "
                           f"head-rigid markers; it needs 3")
    fit, ok = _fit_poses(X_rigid, ref_rigid, weights, options)
    if missing.any():
        poses = interpolate_poses(fit.R, fit.t, ok)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a marker never seen stays NaN
            ref_rigid[missing] = np.nanmedian(poses.remove(X_rigid[:, missing]), axis=0)
        fit, ok = _fit_poses(X_rigid, ref_rigid, weights, options)
    poses = interpolate_poses(fit.R, fit.t, ok)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        shown = ", ".join(map(str, bad[:8])) + (", ..." if len(bad) > 8 else "")
        warnings.warn(f"{len(bad)} of {n_frames} frames have fewer than 3 non-collinear visible head-rigid "
                      f"markers; their head pose is interpolated from neighbouring frames (frames {shown})",
                      StabilizeWarning, stacklevel=2)
    seen = ~np.isnan(X_rigid[..., 0]) & ~np.isnan(ref_rigid[:, 0])
    residuals = np.where(seen, np.linalg.norm(poses.apply(ref_rigid) - X_rigid, axis=-1), np.nan)
    w = np.where(ok[:, None], fit.weights, seen.astype(np.float64))
    wsum = w.sum(axis=1)
    rms = np.where(wsum > 0, np.sqrt(np.nansum(w * residuals ** 2, axis=1) / np.maximum(wsum, 1e-300)), np.nan)
    diagnostics = StabilizeDiagnostics(
        reference_frame=ref_frame, rigid_idx=rigid_idx, weights=w, residuals=residuals, rms=rms,
        sigma=np.where(ok, fit.sigma, np.nan), n_visible=seen.sum(axis=1), interpolated=~ok,
        n_iter=fit.n_iter)
    return poses.remove(X), poses, diagnostics


# -- head-rigid points of a rig ---------------------------------------------------------------
def unmoved_vertices(rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 vertices that no control moves: ``max_k ‖B_k,v‖ <= rtol · rig.diagonal``."""
    moved = np.sqrt((rig.B ** 2).sum(axis=2)).max(axis=0, initial=0.0)
    return np.flatnonzero(moved <= rtol * rig.diagonal).astype(np.int64)


def head_rigid_vertices(rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 head-rigid vertices: the rig's ``head_rigid`` region, else :func:`unmoved_vertices`."""
    region = rig.regions.get("head_rigid")
    if region is not None and len(region):
        return np.asarray(region, dtype=np.int64)
    return unmoved_vertices(rig, rtol)


def _rigid_embedded(faces, bary, rig, rtol) -> np.ndarray:
    """(n,) bool: every corner that carries weight lies on the head-rigid vertex set."""
    rigid = np.zeros(rig.n_verts, dtype=bool)
    rigid[head_rigid_vertices(rig, rtol)] = True
    faces, bary = np.asarray(faces, dtype=np.int64), np.asarray(bary, dtype=np.float64)
    return (rigid[rig.F[faces]] | (np.abs(bary) <= 1e-12)).all(axis=1)


def head_rigid_sites(rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 indices into ``rig.sites`` of the head-rigid marker sites.

    A site is head-rigid when all the corners of its face (those with non-zero barycentric
    weight) are head-rigid vertices (:func:`head_rigid_vertices`). On the authored characters
    these are the ``crossmap.characters.library.HEAD_RIGID_MARKERS`` sites.
    """
    if not len(rig.sites):
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(_rigid_embedded(rig.sites.faces, rig.sites.bary, rig, rtol)).astype(np.int64)


def head_rigid_markers(embedding, rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 capture marker indices whose embedding on ``rig`` is head-rigid.

    Parameters
    ----------
    embedding
        A correspondence (:class:`crossmap.markers.correspond.Embedding`, or anything with ``markers``
        (n,) capture indices, ``faces`` (n,) and ``bary`` (n, corners) on ``rig.F``). Dense
        vertex tracks embed a vertex with a one-hot weight, so this picks the tracked vertices
        of the head-rigid region.
    rig : Rig

    Returns
    -------
    (m,) int64, sorted as in the embedding.
    """
    mask = _rigid_embedded(embedding.faces, embedding.bary, rig, rtol)
    return np.asarray(embedding.markers, dtype=np.int64)[mask]
