"""Vertex-to-control training: the linear map between known controls and stabilized displacements.

:func:`fit_forward_model` learns ``d = A w + c`` per marker from paired frames (``w`` known
controls, ``d`` a marker's stabilized displacement, 3 coordinates) by ridge regression. The ridge
weight is chosen by scikit-learn's ``RidgeCV`` with folds of whole takes (``GroupKFold``: frames of
one take are strongly correlated, so leaving single frames out would choose too little
regularization) and mean squared error, on the frames where every marker is seen; each marker is
then refitted at that weight on every frame where it is seen (ridge with an intercept, in closed
form, vectorized over markers), so dropouts cost no data. :class:`crossmap.mapper.estimator.CrossMapper`
inverts the model with the bounded solver.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from sklearn.linear_model import RidgeCV
from sklearn.model_selection import GroupKFold, KFold
from threadpoolctl import threadpool_limits

from crossmap.errors import CrossmapError

__all__ = ["ForwardModel", "InverseModel", "check_takes", "fit_forward_model", "fit_inverse_model", "predict_inverse",
           "DEFAULT_ALPHAS"]

#: Candidate ridge weights, relative to the centred controls' mean sum of squares per control.
DEFAULT_ALPHAS = np.logspace(-7, 0, 15)

#: Most frames the ridge weight is cross-validated on.
CV_FRAMES = 3000


@dataclass(frozen=True, eq=False)
class ForwardModel:
    """``d ≈ coef @ w[solved] + intercept`` per marker.

    Attributes
    ----------
    coef : (n_markers, 3, n_solved) float64
    intercept : (n_markers, 3) float64
    solved : (n_solved,) int64
        Controls that vary in the training curves (the others cannot be learned).
    fitted_markers : (n_markers,) bool
        Markers seen in enough frames to fit (others have zero rows).
    alpha : float
        The chosen ridge weight, relative (see :data:`DEFAULT_ALPHAS`).
    cv_mse : float
        Its cross-validated mean squared error per coordinate (squared rig units).
    """

    coef: np.ndarray
    intercept: np.ndarray
    solved: np.ndarray
    fitted_markers: np.ndarray
    alpha: float
    cv_mse: float


def check_takes(captures, curves, names) -> tuple[list, list]:
    """Training pairs as two lists, each capture matched frame for frame by curves that hold the
    controls ``names``; :class:`CrossmapError` naming the pair otherwise."""
    from crossmap.core.capture import Capture
    from crossmap.core.curves import Curves

    if isinstance(captures, Capture) or isinstance(curves, Curves):
        captures, curves = [captures], [curves]
    captures, curves = list(captures or []), list(curves or [])
    if not captures or len(captures) != len(curves):
        raise CrossmapError(f"the trained route fits paired captures and curves; got {len(captures)} "
                            f"captures and {len(curves)} curves")
    for i, (cap, cur) in enumerate(zip(captures, curves)):
        if not isinstance(cap, Capture) or not isinstance(cur, Curves):
            raise CrossmapError(f"pair {i}: expected (Capture, Curves), got ({type(cap).__name__}, "
                                f"{type(cur).__name__})")
        if cap.n_frames != cur.n_frames or abs(cap.fps - cur.fps) > 1e-6 * cap.fps:
            raise CrossmapError(f"pair {i}: the capture has {cap.n_frames} frames at {cap.fps:g} fps but the "
                                f"curves {cur.n_frames} at {cur.fps:g} fps; they must match frame for frame")
        missing = [n for n in names if n not in cur.controls]
        if missing:
            raise CrossmapError(f"pair {i}: the curves lack the rig's controls {', '.join(missing)}")
    return captures, curves


def _splits(groups: np.ndarray, cv: int):
    n_groups = len(np.unique(groups))
    if n_groups >= 2:
        return GroupKFold(n_splits=min(cv, n_groups)), groups
    return KFold(n_splits=cv, shuffle=False), None


def fit_forward_model(W, D, groups, *, alphas=None, cv: int = 5) -> ForwardModel:
    """Ridge regression of displacements on controls, the weight chosen by grouped cross-validation.

    Parameters
    ----------
    W : (n_frames, n_controls) float
        Known controls of every training frame (all takes stacked).
    D : (n_frames, n_markers, 3) float
        Stabilized displacements, NaN where a marker is unseen.
    groups : (n_frames,) int
        Take of each frame (the folds).
    alphas : sequence of float, optional
        Relative candidates (default :data:`DEFAULT_ALPHAS`).
    cv : int >= 2
        Folds (at most one per take).

    Returns
    -------
    ForwardModel
    """
    W = np.asarray(W, dtype=np.float64)
    D = np.asarray(D, dtype=np.float64)
    groups = np.asarray(groups)
    N, K = W.shape
    if D.shape[:1] != (N,) or D.ndim != 3 or D.shape[2] != 3 or groups.shape != (N,):
        raise CrossmapError(f"W (n_frames, n_controls), D (n_frames, n_markers, 3) and groups (n_frames,) must "
                            f"agree; got {W.shape}, {D.shape}, {groups.shape}")
    solved = np.flatnonzero(W.std(axis=0) > 1e-9)
    if not len(solved):
        raise CrossmapError("no control varies in the training curves; nothing can be learned")
    Ws = W[:, solved]
    Ks, n = len(solved), D.shape[1]
    seen = np.isfinite(D[..., 0])
    complete = seen.all(axis=1)
    need = 5 * (Ks + 1)
    if complete.sum() < need:
        raise CrossmapError(f"the training captures have {int(complete.sum())} frames in which every marker is "
                            f"seen; choosing the ridge weight needs at least {need}")
    # Neighbouring frames at 60 fps are near duplicates: choosing the weight on every k-th of them
    # (at most CV_FRAMES) costs a fraction and loses nothing; the final fit uses every frame.
    rows = np.flatnonzero(complete)[::max(1, -(-int(complete.sum()) // CV_FRAMES))]
    Wc = Ws[rows] - Ws[rows].mean(axis=0)
    unit = float(np.einsum("ij,ij->", Wc, Wc)) / Ks
    rel = DEFAULT_ALPHAS if alphas is None else np.asarray(alphas, dtype=np.float64)
    splitter, g = _splits(groups[rows], cv)
    splits = list(splitter.split(Ws[rows], groups=g))
    search = RidgeCV(alphas=rel * unit, cv=splits, scoring="neg_mean_squared_error", fit_intercept=True)
    # Dozens of small products (K columns): one BLAS thread is faster than several, and on a busy
    # machine several spin against other work (measured 20x slower on two shared cores).
    with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="blas"):
        warnings.simplefilter("ignore", UserWarning)  # sklearn: a fold's ill-conditioned solve
        search.fit(Ws[rows], D[rows].reshape(len(rows), 3 * n))
    alpha = float(search.alpha_) * (len(seen) / len(rows))  # the same weight per frame on all frames
    coef, intercept, fitted = _ridge_per_marker(Ws, D, seen, alpha, min_rows=2 * (Ks + 1))
    return ForwardModel(coef, intercept, solved.astype(np.int64), fitted, float(search.alpha_) / unit,
                        float(-search.best_score_))


def _ridge_per_marker(W, D, seen, alpha, min_rows):
    """Ridge with an intercept for every marker on the frames where it is seen, in closed form.

    For marker ``m`` with rows ``S_m``: centre ``W`` and ``D_m`` on ``S_m``, then
    ``β_m = (W̃ᵀW̃ + αI)⁻¹ W̃ᵀD̃_m`` and ``c_m = mean(D_m) − β_mᵀ mean(W)``, as
    :class:`sklearn.linear_model.Ridge` computes it. Sums over frames for every marker at once.
    """
    K = W.shape[1]
    S = seen.astype(np.float64)                                  # (N, n)
    count = S.sum(axis=0)
    fitted = count >= min_rows
    Dz = np.where(seen[..., None], D, 0.0)
    safe = np.maximum(count, 1.0)
    w_mean = (S.T @ W) / safe[:, None]                          # (n, K)
    d_mean = Dz.sum(axis=0) / safe[:, None]                     # (n, 3)
    WW = np.einsum("tm,tk,tl->mkl", S, W, W) - count[:, None, None] * np.einsum("mk,ml->mkl", w_mean, w_mean)
    WD = np.einsum("tk,tmd->mkd", W, Dz) - count[:, None, None] * np.einsum("mk,md->mkd", w_mean, d_mean)
    WW[:, np.arange(K), np.arange(K)] += alpha
    beta = np.linalg.solve(WW, WD)                               # (n, K, 3)
    coef = np.where(fitted[:, None, None], beta.transpose(0, 2, 1), 0.0)
    intercept = np.where(fitted[:, None], d_mean - np.einsum("mkd,mk->md", beta, w_mean), 0.0)
    return coef, intercept, fitted


@dataclass(frozen=True, eq=False)
class InverseModel:
    """Ridge regression ``w ≈ m_w + (d − m_d) β`` from displacements to controls, in moment form so
    that any subset of markers can predict (:func:`predict_inverse`).

    Attributes
    ----------
    mean_d : (3·n_markers,) float64
    mean_w : (n_solved,) float64
    sdd : (3·n_markers, 3·n_markers) float64
        Centred sum of squares of the displacements (frames where every marker is seen).
    sdw : (3·n_markers, n_solved) float64
        Centred cross products with the controls.
    alpha : float
        Ridge weight for ``sdd`` (absolute; relative to its mean diagonal: ``alpha_rel``).
    alpha_rel : float
    residual_cov : (n_solved, n_solved) float64
        Covariance of the cross-validated prediction errors.
    cv_mse : float
        Their mean square (weight² per control).
    """

    mean_d: np.ndarray
    mean_w: np.ndarray
    sdd: np.ndarray
    sdw: np.ndarray
    alpha: float
    alpha_rel: float
    residual_cov: np.ndarray
    cv_mse: float


#: Most displacement coordinates the inverse model keeps moments of (a (3n)² matrix).
MAX_COORDINATES = 3000


def fit_inverse_model(D, W, groups, *, alphas=None, cv: int = 5) -> InverseModel:
    """Ridge regression of controls on displacements, the weight chosen by grouped cross-validation.

    Parameters
    ----------
    D : (n_frames, n_markers, 3) float
        Stabilized displacements, NaN where unseen (only frames where every marker is seen are used).
    W : (n_frames, n_solved) float
        The controls to predict.
    groups : (n_frames,) int
        Take of each frame.
    alphas : sequence of float, optional
        Candidates relative to the centred displacements' mean sum of squares per coordinate
        (default :data:`DEFAULT_ALPHAS`).
    cv : int >= 2

    Returns
    -------
    InverseModel
    """
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import cross_val_predict

    D = np.asarray(D, dtype=np.float64)
    W = np.asarray(W, dtype=np.float64)
    N, n = D.shape[:2]
    if 3 * n > MAX_COORDINATES:
        raise CrossmapError(f"the trained route keeps a ({3 * n})² matrix for {n} markers; it is meant for "
                            f"marker sets (at most {MAX_COORDINATES // 3} markers); retarget dense tracks by "
                            "the geometric route")
    complete = np.isfinite(D[..., 0]).all(axis=1)
    K = W.shape[1]
    need = 5 * (K + 1)
    if complete.sum() < need:
        raise CrossmapError(f"the training captures have {int(complete.sum())} frames in which every marker is "
                            f"seen; the regression needs at least {need}")
    X, Y = D[complete].reshape(int(complete.sum()), 3 * n), W[complete]
    mean_d, mean_w = X.mean(axis=0), Y.mean(axis=0)
    Xc = X - mean_d
    sdd, sdw = Xc.T @ Xc, Xc.T @ (Y - mean_w)
    rows = np.arange(0, len(X), max(1, -(-len(X) // CV_FRAMES)))
    unit = float(np.trace(np.cov(X[rows], rowvar=False))) * (len(rows) - 1) / (3 * n)
    rel = DEFAULT_ALPHAS if alphas is None else np.asarray(alphas, dtype=np.float64)
    splitter, g = _splits(groups[complete][rows], cv)
    splits = list(splitter.split(X[rows], groups=g))
    search = RidgeCV(alphas=rel * unit, cv=splits, scoring="neg_mean_squared_error", fit_intercept=True)
    with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="blas"):
        warnings.simplefilter("ignore", UserWarning)
        search.fit(X[rows], Y[rows])
        errors = cross_val_predict(Ridge(alpha=search.alpha_), X[rows], Y[rows], cv=splits) - Y[rows]
    cov = np.atleast_2d(np.cov(errors, rowvar=False))
    cov[np.diag_indices_from(cov)] += 1e-6 * max(float(np.trace(cov)) / K, 1e-12)
    alpha_rel = float(search.alpha_) / unit
    # the same weight per frame on every complete frame as on the cross-validated subsample
    alpha = float(search.alpha_) * len(X) / len(rows)
    return InverseModel(mean_d, mean_w, sdd, sdw, alpha, alpha_rel, cov, float(np.mean(errors ** 2)))


def predict_inverse(model: InverseModel, D) -> np.ndarray:
    """(n_frames, n_solved) predictions from displacements ``D (n_frames, n_markers, 3)`` (NaN unseen).

    A frame that misses markers is predicted from the ones it has: the ridge regression on that
    subset, from the same moments (for jointly Gaussian data, the conditional mean given what is
    seen), one solve per visibility pattern. Frames with no marker are NaN.
    """
    D = np.asarray(D, dtype=np.float64)
    T = len(D)
    X = D.reshape(T, -1)
    seen = np.isfinite(X)
    out = np.full((T, len(model.mean_w)), np.nan)
    patterns, inverse = np.unique(seen, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    for p, pattern in enumerate(patterns):
        o = np.flatnonzero(pattern)
        if not len(o):
            continue
        frames = np.flatnonzero(inverse == p)
        S = model.sdd[np.ix_(o, o)]
        S[np.diag_indices_from(S)] += model.alpha
        beta = np.linalg.solve(S, model.sdw[o])
        out[frames] = model.mean_w + (X[frames][:, o] - model.mean_d[o]) @ beta
    return out
