"""Smoothing of sampled signals with the amount chosen from the data, and of head-pose tracks.

:func:`whittaker_smooth` is the penalized least-squares (Whittaker–Henderson) smoother: for a
signal ``y (n,)`` it minimizes ``‖z − y‖² + s‖D₂z‖²``, ``D₂ ((n−2)×n)`` the second difference, so
straight lines pass unchanged and the ends are not pulled flat; ``H = (I + s D₂ᵀD₂)⁻¹`` is the
inverse of a pentadiagonal matrix, applied by banded Cholesky in O(n) (a compiled loop). The weight ``s`` is chosen
by generalized cross-validation, ``GCV(s) = n·RSS / (n − tr H)²`` (Craven and Wahba 1979), with the
trace exact: the diagonal of the inverse of a banded matrix follows from its Cholesky factor by
the Takahashi recurrences in O(n) (a compiled loop), so every ``GCV(s)`` costs O(n).

:func:`smooth_poses` applies it to a take's head poses. A pose fitted to a few head-rigid markers
per frame carries their noise (0.2 mm on six markers moves the lips' stabilized positions by
about 0.1 mm, in the same rigid pattern for every marker of a frame), while the head itself moves
smoothly at 60 fps; smoothing the six pose parameters over time removes most of that noise before
the controls are solved.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

from crossmap.errors import CrossmapError
from crossmap.headframe.stabilize import HeadPoses

__all__ = ["whittaker_smooth", "gcv_smoothing", "smooth_poses"]

#: Search range of log10(s).
_LOG_S = (-6.0, 12.0)


@njit(cache=True)
def _whittaker(y: np.ndarray, s: float):
    """Smooth ``y (n,)`` with weight ``s``: ``z = (I + s D₂ᵀD₂)⁻¹ y`` and ``tr (I + s D₂ᵀD₂)⁻¹``.

    Cholesky ``A = L Lᵀ`` of the pentadiagonal matrix (``L`` lower, two subdiagonals), forward and
    back substitution, then the Takahashi recurrences from ``Lᵀ Σ = L⁻¹`` for the band of
    ``Σ = A⁻¹``, last row first: ``Σ_ij = (δ_ij / L_ii − Σ_{k=i+1}^{i+2} L_ki Σ_kj) / L_ii``
    for ``j = i+2, i+1, i``."""
    n = len(y)
    d = np.zeros(n)   # L_ii
    e = np.zeros(n)   # L_{i, i-1}
    f = np.zeros(n)   # L_{i, i-2}
    for i in range(n):
        main = 6.0 if 1 < i < n - 2 else (1.0 if i == 0 or i == n - 1 else 5.0)
        off1 = -4.0 if 1 < i < n - 1 else -2.0   # A_{i, i-1}
        if i >= 2:
            f[i] = s / d[i - 2]
        if i >= 1:
            e[i] = (s * off1 - (f[i] * e[i - 1] if i >= 2 else 0.0)) / d[i - 1]
        d[i] = np.sqrt(1.0 + s * main - e[i] ** 2 - f[i] ** 2)
    u = np.zeros(n)
    for i in range(n):
        acc = y[i]
        if i >= 1:
            acc -= e[i] * u[i - 1]
        if i >= 2:
            acc -= f[i] * u[i - 2]
        u[i] = acc / d[i]
    z = np.zeros(n + 2)
    s0 = np.zeros(n + 2)  # Σ_ii
    s1 = np.zeros(n + 2)  # Σ_{i, i+1}
    s2 = np.zeros(n + 2)  # Σ_{i, i+2}
    trace = 0.0
    for i in range(n - 1, -1, -1):
        a1 = e[i + 1] if i + 1 < n else 0.0    # L_{i+1, i}
        a2 = f[i + 2] if i + 2 < n else 0.0    # L_{i+2, i}
        z[i] = (u[i] - a1 * z[i + 1] - a2 * z[i + 2]) / d[i]
        s2[i] = -(a1 * s1[i + 1] + a2 * s0[i + 2]) / d[i]
        s1[i] = -(a1 * s0[i + 1] + a2 * s1[i + 1]) / d[i]
        s0[i] = (1.0 / d[i] - a1 * s1[i] - a2 * s2[i]) / d[i]
        trace += s0[i]
    return z[:n], trace


def gcv_smoothing(y) -> float:
    """The ``s`` minimizing GCV (exact trace) for one finite series ``y (n,)``, n >= 4."""
    y = np.ascontiguousarray(y, dtype=np.float64)
    n = len(y)

    def gcv(log_s):
        z, trace = _whittaker(y, 10.0 ** log_s)
        r = y - z
        return n * float(r @ r) / max(n - trace, 1e-12) ** 2

    grid = np.linspace(*_LOG_S, 19)
    i = int(np.argmin([gcv(g) for g in grid]))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    return float(10.0 ** minimize_scalar(gcv, bounds=(lo, hi), method="bounded", options={"xatol": 0.01}).x)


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
    z = np.column_stack([_whittaker(np.ascontiguousarray(flat[:, j]), sj)[0] for j, sj in enumerate(weights)])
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
