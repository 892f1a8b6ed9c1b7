"""Smoothing of sampled signals with the amount chosen from the data, and of head-pose tracks.

:func:`whittaker_smooth` is the penalized least-squares (Whittaker–Henderson) smoother: for a
signal ``y (n,)`` it minimizes ``‖z − y‖² + s‖D₂z‖²``, ``D₂ ((n−2)×n)`` the second difference, so
straight lines pass unchanged and the ends are not pulled flat; ``(I + s D₂ᵀD₂) z = y`` is
pentadiagonal and solved by banded Cholesky in O(n). The weight ``s`` is chosen by generalized
cross-validation, ``GCV(s) = n·RSS / (n − tr H)²``, evaluated as Garcia (2010, "Robust smoothing
of gridded data in one and higher dimensions with missing values", CSDA 54) does: with reflective
ends the discrete cosine transform (DCT-II) diagonalizes the penalty, with eigenvalues
``λ_k = (2 − 2cos(kπ/n))²``, so ``H`` has eigenvalues ``1/(1 + s λ_k)`` and every ``GCV(s)`` costs
O(n) after one DCT. (The reflective penalty differs from ``D₂ᵀD₂`` only in its two end rows: it
picks practically the same ``s``, but smoothing with it would flatten the ends.)

:func:`smooth_poses` applies it to a take's head poses. A pose fitted to a few head-rigid markers
per frame carries their noise (0.2 mm on six markers moves the lips' stabilized positions by
about 0.1 mm, in the same rigid pattern for every marker of a frame), while the head itself moves
smoothly at 60 fps; smoothing the six pose parameters over time removes most of that noise before
the controls are solved.
"""

from __future__ import annotations

import numpy as np
from scipy.fft import dct
from scipy.linalg import solveh_banded
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

from .errors import CrossmapError
from .stabilize import HeadPoses

__all__ = ["whittaker_smooth", "gcv_smoothing", "smooth_poses"]

#: Search range of log10(s).
_LOG_S = (-6.0, 12.0)


def gcv_smoothing(y) -> float:
    """The ``s`` minimizing Garcia's DCT form of GCV for one finite series ``y (n,)``, n >= 3."""
    y = np.asarray(y, dtype=np.float64)
    n = len(y)
    lam = (2.0 - 2.0 * np.cos(np.pi * np.arange(n) / n)) ** 2
    power = dct(y, type=2, norm="ortho") ** 2

    def gcv(log_s):
        gamma = 1.0 / (1.0 + 10.0 ** log_s * lam)
        rss = float(np.dot((1.0 - gamma) ** 2, power))
        return n * rss / max(n - gamma.sum(), 1e-12) ** 2

    grid = np.linspace(*_LOG_S, 37)
    i = int(np.argmin([gcv(g) for g in grid]))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    return float(10.0 ** minimize_scalar(gcv, bounds=(lo, hi), method="bounded", options={"xatol": 1e-3}).x)


def _banded(n: int, s: float) -> np.ndarray:
    """Upper banded form of ``I + s D₂ᵀD₂`` for :func:`scipy.linalg.solveh_banded`."""
    main = np.full(n, 6.0)
    main[[0, -1]], main[[1, -2]] = 1.0, 5.0
    off = np.full(n - 1, -4.0)
    off[[0, -1]] = -2.0
    ab = np.zeros((3, n))
    ab[0, 2:] = s
    ab[1, 1:] = s * off
    ab[2] = 1.0 + s * main
    return ab


def whittaker_smooth(y, s=None, *, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth finite samples along ``axis``, each series with its own ``s``.

    Parameters
    ----------
    y : (n, ...) float
        Finite samples at a constant rate; every series along ``axis`` is smoothed on its own.
    s : float, optional
        Smoothing weight ``>= 0`` for every series; default: each series' GCV choice
        (:func:`gcv_smoothing`).
    axis : int

    Returns
    -------
    z : ndarray, the shape of ``y``
    s : ndarray, ``y``'s shape without ``axis``: the weight used for each series.
    """
    y = np.moveaxis(np.asarray(y, dtype=np.float64), axis, 0)
    if y.ndim == 0 or not np.isfinite(y).all():
        raise CrossmapError("whittaker_smooth needs finite samples along an axis")
    n = y.shape[0]
    flat = y.reshape(n, -1)
    if s is not None and not (np.isfinite(s) and s >= 0):
        raise CrossmapError(f"s must be a finite number >= 0, got {s!r}")
    if n < 4:
        return np.moveaxis(y.copy(), 0, axis), np.zeros(flat.shape[1]).reshape(y.shape[1:])
    weights = np.array([gcv_smoothing(flat[:, j]) if s is None else float(s) for j in range(flat.shape[1])])
    z = np.column_stack([solveh_banded(_banded(n, sj), flat[:, j]) for j, sj in enumerate(weights)])
    return np.moveaxis(z.reshape(y.shape), 0, axis), weights.reshape(y.shape[1:])


def smooth_poses(poses: HeadPoses) -> HeadPoses:
    """A take's head poses smoothed over time, the amount chosen per pose parameter by GCV.

    Rotations are smoothed as rotation vectors about their mean rotation (a take's head
    rotations span a few degrees, far from the rotation vector's wrap-around), translations
    as they are.

    Parameters
    ----------
    poses : HeadPoses
        ``R (n_frames, 3, 3)``, ``t (n_frames, 3)``.

    Returns
    -------
    HeadPoses
    """
    R = Rotation.from_matrix(poses.R)
    mean = R.mean()
    params = np.column_stack([(mean.inv() * R).as_rotvec(), poses.t])
    smoothed, _ = whittaker_smooth(params)
    return HeadPoses((mean * Rotation.from_rotvec(smoothed[:, :3])).as_matrix(), smoothed[:, 3:])
