"""Rigid head stabilization: every frame of a take brought into one head pose.

Each frame's head pose is the rigid transform that best maps the reference (neutral-frame)
positions of the head-rigid markers onto that frame's positions (:mod:`crossmap.maths.rigid`),
fitted robustly (:func:`crossmap.maths.robust.robust_rigid_transform`, one residual scale for the
whole take: marker noise does not change from frame to frame), so one marker that slides loses
its say instead of dragging the head. Frames without three non-collinear visible head-rigid
markers get their pose interpolated from their neighbours. All fits are vectorized over frames
(batched 3×3 SVDs), never a Python loop per frame.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from crossmap.errors import CaptureError, StabilizeWarning
from crossmap.maths.poses import interpolate_poses
from crossmap.maths.robust import robust_rigid_transform

__all__ = ["NEAR_COLLINEAR", "StabilizeDiagnostics", "stabilize", "choose_reference"]


#: :func:`stabilize` treats a frame's rigid markers as collinear when their second principal
#: extent is below this many residual scales (for three markers; ``n`` markers pin the roll
#: ``sqrt(n / 3)`` times better, its standard error being ``σ / (extent · sqrt(n))``): the head's
#: roll about their line would be noise.
NEAR_COLLINEAR = 10.0


@dataclass(frozen=True)
class StabilizeDiagnostics:
    """What :func:`stabilize` measured, for a report.

    Attributes
    ----------
    reference_frame : int or None
        The frame that defines the reference pose (None when positions were given).
    rigid_idx : (n_rigid,) int64
        Marker indices used as head-rigid points.
    confidence : (n_frames, n_rigid) float64
        Robust weight of each rigid marker per frame (1 trusted, 0 rejected or missing): a
        marker that slid shows up as a run of low confidence.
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
    confidence: np.ndarray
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
        low = seen & (self.confidence < threshold)
        n = seen.sum(axis=0)
        return np.where(n > 0, low.sum(axis=0) / np.maximum(n, 1), np.nan)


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


def _fit_poses(X_rigid, ref_rigid, confidence, options):
    """Robust poses, and which frames have them: ``ok`` False where the markers the fit used
    are fewer than three or nearly collinear (their second principal extent, RMS about the
    centroid, below ``NEAR_COLLINEAR · sqrt(3 / n)`` residual scales for ``n`` markers: the roll
    about their line is then noise; a tracker's dozen head-rigid landmarks span only 1.5 cm, and at
    about 1 mm of jitter the test without the ``sqrt(n / 3)`` rejected every frame)."""
    fit = robust_rigid_transform(ref_rigid, X_rigid, confidence, pooled=True, **options)
    used = np.where(fit.confidence > 0, 1.0, 0.0)
    n = np.maximum(used.sum(axis=1), 1.0)[:, None, None]
    P = np.where(np.isnan(ref_rigid), 0.0, ref_rigid)
    centre = (used @ P)[:, None] / n
    Pc = (P[None] - centre) * used[..., None]
    extent = np.sqrt(np.clip(np.linalg.eigvalsh(Pc.swapaxes(1, 2) @ Pc / n)[:, 1], 0.0, None))
    ok = ~np.isnan(fit.R[:, 0, 0]) & (extent * np.sqrt(n[:, 0, 0] / 3) >= NEAR_COLLINEAR * np.nan_to_num(fit.sigma))
    if not ok.any():
        raise CaptureError("no frame has 3 non-collinear visible head-rigid markers")
    return fit, ok


def stabilize(X, reference, rigid_idx, *, confidence=None, loss: str = "huber", c: float | None = None,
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
    confidence : (n_rigid,) or (n_frames, n_rigid) float >= 0, optional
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
    fit, ok = _fit_poses(X_rigid, ref_rigid, confidence, options)
    if missing.any():
        poses = interpolate_poses(fit.R, fit.t, ok)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a marker never seen stays NaN
            ref_rigid[missing] = np.nanmedian(poses.remove(X_rigid[:, missing]), axis=0)
        fit, ok = _fit_poses(X_rigid, ref_rigid, confidence, options)
    poses = interpolate_poses(fit.R, fit.t, ok)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        shown = ", ".join(map(str, bad[:8])) + (", ..." if len(bad) > 8 else "")
        warnings.warn(f"{len(bad)} of {n_frames} frames have fewer than 3 non-collinear visible head-rigid "
                      f"markers; their head pose is interpolated from neighbouring frames (frames {shown})",
                      StabilizeWarning, stacklevel=2)
    seen = ~np.isnan(X_rigid[..., 0]) & ~np.isnan(ref_rigid[:, 0])
    residuals = np.where(seen, np.linalg.norm(poses.apply(ref_rigid) - X_rigid, axis=-1), np.nan)
    w = np.where(ok[:, None], fit.confidence, seen.astype(np.float64))
    wsum = w.sum(axis=1)
    rms = np.where(wsum > 0, np.sqrt(np.nansum(w * residuals ** 2, axis=1) / np.maximum(wsum, 1e-300)), np.nan)
    diagnostics = StabilizeDiagnostics(
        reference_frame=ref_frame, rigid_idx=rigid_idx, confidence=w, residuals=residuals, rms=rms,
        sigma=np.where(ok, fit.sigma, np.nan), n_visible=seen.sum(axis=1), interpolated=~ok,
        n_iter=fit.n_iter)
    return poses.remove(X), poses, diagnostics
