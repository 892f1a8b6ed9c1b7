"""Penalized smoothing of sampled signals, with the amount chosen from the data.

:func:`difference_gram` is the one roughness penalty of the project: the band of ``DᵀD`` for the
``r``-th difference operator ``D``, which the whole-take solve (:mod:`crossmap.solve`), this
module's smoother and dam's MMM trajectories all add to their systems.

:func:`whittaker_smooth` is the penalized least-squares (Whittaker–Henderson) smoother: for a
signal ``y (n,)`` it minimizes ``‖z − y‖² + s‖D₂z‖²``, so straight lines pass unchanged and the
ends are not pulled flat; ``H = (I + s D₂ᵀD₂)⁻¹`` is the inverse of a pentadiagonal matrix,
applied by banded Cholesky in O(n) (a compiled loop). The weight ``s`` is chosen by generalized
cross-validation, ``GCV(s) = n·RSS / (n − tr H)²`` (Craven and Wahba 1979), with the trace exact:
the diagonal of the inverse of a banded matrix follows from its Cholesky factor by the Takahashi
recurrences in O(n) (a compiled loop), so every ``GCV(s)`` costs O(n).

:func:`minimize_log_grid` is the one search for such a weight: the best of a grid of log10
values, refined by bounded Brent between its neighbours (GCV curves are smooth but not convex
far from their minimum, so a grid first).
"""

from __future__ import annotations

from math import comb

import numpy as np
from numba import njit
from scipy.optimize import minimize_scalar

from crossmap.errors import CrossmapError

__all__ = ["difference_gram", "minimize_log_grid", "whittaker_smooth", "gcv_smoothing"]


def difference_gram(n: int, order: int) -> np.ndarray:
    """The band of ``DᵀD``, ``D ((n−order) × n)`` the ``order``-th difference operator.

    Returns
    -------
    (order + 1, n) float64
        Row ``b`` holds the ``b``-th subdiagonal: ``G[b, j] = (DᵀD)[j + b, j]`` (its last ``b``
        entries are 0). All zero when ``n <= order`` (no difference to take).
    """
    G = np.zeros((order + 1, n))
    rows = n - order
    if rows <= 0:
        return G
    c = np.array([(-1.0) ** (order - i) * comb(order, i) for i in range(order + 1)])
    # row i of D holds c at columns i .. i+order: (DᵀD)[j+b, j] = Σ_k c_k c_{k+b} over rows i = j-k
    for b in range(order + 1):
        for k in range(order + 1 - b):
            G[b, k:k + rows] += c[k] * c[k + b]
    return G


def minimize_log_grid(f, grid, *, xatol: float = 0.01) -> float:
    """The ``x`` (a log10 weight) minimizing ``f``: the best point of ``grid`` (ascending), refined
    by bounded Brent search (scipy) between its two neighbours."""
    grid = np.asarray(grid, dtype=np.float64)
    values = np.array([f(x) for x in grid])
    i = int(np.argmin(values))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    found = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
    return float(found.x if found.fun <= values[i] else grid[i])


#: Search range of log10(s).
_LOG_S = (-6.0, 12.0)


@njit(cache=True)
def _whittaker(y: np.ndarray, G: np.ndarray, s: float):
    """Smooth ``y (n,)`` with weight ``s``: ``z = (I + s D₂ᵀD₂)⁻¹ y`` and ``tr (I + s D₂ᵀD₂)⁻¹``,
    ``G`` the band of ``D₂ᵀD₂`` (:func:`difference_gram`).

    Cholesky ``A = L Lᵀ`` of the pentadiagonal matrix (``L`` lower, two subdiagonals), forward and
    back substitution, then the Takahashi recurrences from ``Lᵀ Σ = L⁻¹`` for the band of
    ``Σ = A⁻¹``, last row first: ``Σ_ij = (δ_ij / L_ii − Σ_{k=i+1}^{i+2} L_ki Σ_kj) / L_ii``
    for ``j = i+2, i+1, i``."""
    n = len(y)
    d = np.zeros(n)   # L_ii
    e = np.zeros(n)   # L_{i, i-1}
    f = np.zeros(n)   # L_{i, i-2}
    for i in range(n):
        if i >= 2:
            f[i] = s * G[2, i - 2] / d[i - 2]
        if i >= 1:
            e[i] = (s * G[1, i - 1] - (f[i] * e[i - 1] if i >= 2 else 0.0)) / d[i - 1]
        d[i] = np.sqrt(1.0 + s * G[0, i] - e[i] ** 2 - f[i] ** 2)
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
    G = difference_gram(n, 2)

    def gcv(log_s):
        z, trace = _whittaker(y, G, 10.0 ** log_s)
        r = y - z
        return n * float(r @ r) / max(n - trace, 1e-12) ** 2

    return 10.0 ** minimize_log_grid(gcv, np.linspace(*_LOG_S, 19))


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
    G = difference_gram(n, 2)
    z = np.column_stack([_whittaker(np.ascontiguousarray(flat[:, j]), G, sj)[0] for j, sj in enumerate(weights)])
    return np.moveaxis(z.reshape(y.shape), 0, axis), weights.reshape(y.shape[1:])
