"""Robust rigid fits: M-estimation of a pose when some points slide, swap or glitch.

Skin slides over the skull and optical markers drop out or swap, so a head pose fitted to a few
markers must not follow one that moved. :func:`robust_rigid_transform` takes a residual scale
from least-median 3-point fits, then a Huber fit on leverage-corrected residual distances
(iteratively reweighted least squares; Tukey's biweight or Geman–McClure on request), then a
least-squares refit without the points whose residual is beyond any noise. A clean frame gets
exactly the plain least-squares pose; a NaN point has no say.
"""

from __future__ import annotations

import warnings
from itertools import combinations
from math import comb
from typing import NamedTuple

import numpy as np

from crossmap.errors import CrossmapError
from crossmap.maths.rigid import _prepare, rigid_transform

__all__ = ["LOSSES", "robust_confidence", "robust_loss", "RobustFit", "robust_rigid_transform"]


#: Tuning constant of each loss in units of the residual scale σ, for 95% asymptotic efficiency
#: under isotropic Gaussian noise. The residual is a 3-D distance, so these are computed from
#: the efficiency of a radial M-estimator of 3-D location (numerical quadrature over the chi
#: distribution with 3 degrees of freedom), not the 1-D regression constants (Huber 1.345,
#: Tukey 4.685, which would give Tukey 91% here).
LOSSES = {"huber": 1.628, "tukey": 5.490, "geman-mcclure": 4.337}


#: Median of the chi distribution with 3 degrees of freedom: median(‖r‖) = 1.5382 σ for
#: isotropic Gaussian residuals of per-coordinate deviation σ.
_CHI3_MEDIAN = 1.5381722


def _tuning(loss, c) -> float:
    if loss not in LOSSES:
        raise CrossmapError(f"loss must be one of {', '.join(LOSSES)}, got {loss!r}")
    c = LOSSES[loss] if c is None else float(c)
    if not c > 0:
        raise CrossmapError(f"the tuning constant c must be > 0, got {c}")
    return c


def robust_confidence(u, loss: str = "huber", c: float | None = None) -> np.ndarray:
    """IRLS weight function ``ψ(u)/u`` (here: confidence) of a robust loss at residuals ``u`` in units of the scale.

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
    """The loss ``ρ(u)`` whose IRLS confidence are :func:`robust_confidence` (``ρ'(u) = u·w(u)``).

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
    confidence : (..., n_points) float64
        Weight of each point in the final fit, in [0, 1] times the prior; 0 for NaN points.
    residuals : (..., n_points) float64
        Distance ``‖s R P_i + t − Q_i‖``; NaN for NaN points.
    sigma : (...,) float64
        Residual scale σ the confidence were computed with (NaN where nothing was visible).
    n_iter : int
        IRLS iterations of the final pass.
    """

    R: np.ndarray
    t: np.ndarray
    s: np.ndarray
    confidence: np.ndarray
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

    An entry stops as soon as its confidence settle (no change above ``tol``; a clean frame
    settles before any refit), so the cost follows the typical entry, not the slowest one.
    """
    R, t, s = (np.array(a) for a in start)
    w = np.array(w0)
    active = np.flatnonzero(~np.isnan(sigma) & ~np.isnan(R[:, 0, 0]))
    n_iter = 0
    while len(active) and n_iter < max_iter:
        a = active
        u = _studentized(P[a], Q[a], (R[a], t[a], s[a]), w0[a], h[a]) / sigma[a, None]
        w_new = w0[a] * robust_confidence(u, loss, c)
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


def robust_rigid_transform(P, Q, confidence=None, *, scale: bool = False, loss: str = "huber",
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
    2. **Huber IRLS** at that fixed ``σ``, from the plain fit: confidence
       ``w_i · robust_confidence(u_i)`` with ``u_i = r_i / (σ sqrt(1 − h_i))`` the studentized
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
    confidence : (..., n_points) float >= 0, optional
        Prior confidence of each point (e.g. of a marker); NaN points get 0.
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
        ``confidence`` are the final fit's: the prior times 0 or 1 after rejection, the IRLS
        confidence when ``reject`` is None.
    """
    if max_iter < 1:
        raise CrossmapError(f"max_iter must be >= 1, got {max_iter}")
    if n_subsets < 1:
        raise CrossmapError(f"n_subsets must be >= 1, got {n_subsets}")
    if reject is not None and not reject > 0:
        raise CrossmapError(f"reject must be > 0 (in units of sigma) or None, got {reject}")
    _tuning(loss, c)
    P, Q = np.broadcast_arrays(np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64))
    P, Q, w0 = _prepare(P, Q, confidence)  # invisible points are zero with weight 0 from here on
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
