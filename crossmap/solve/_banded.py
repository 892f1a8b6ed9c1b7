"""The whole-take system as a banded matrix, and a box-constrained QP solver on it.

Variables are ordered frame-major (``w[t, k]`` at ``t·K + k``). The data blocks ``C_t (K, K)``
couple a frame's controls; the temporal terms ``μ1 D1ᵀD1 + μ2 D2ᵀD2`` couple one control across
up to two frames, at offsets ``K`` and ``2K``. So the Hessian is a symmetric band of half-width
``2K`` with only ``K + 2`` nonzero diagonals, factored by LAPACK's banded Cholesky (``dpbtrf``).
Held (bound) variables keep the band: their rows and columns become identity rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg import lapack

from crossmap.maths.smoothing import difference_gram

__all__ = ["hmatvec", "temporal_diagonals", "TakeSystem", "pdas_take", "scaled_residual"]

# Frames per chunk when a data block is gathered per frame: bounds memory at ~32 MB.
_CHUNK_ENTRIES = 1 << 22


def hmatvec(H, x):
    """(n, K): ``H[i] @ x[i]`` for every frame."""
    return np.matmul(H, x[:, :, None])[:, :, 0]


def temporal_diagonals(T: int, mu1: float, mu2: float) -> np.ndarray:
    """(3, T) diagonals 0, 1, 2 of ``μ1 D1ᵀD1 + μ2 D2ᵀD2`` (the tails of diagonals 1, 2 are 0)."""
    out = np.zeros((3, T))
    out[:2] += mu1 * difference_gram(T, 1)
    out += mu2 * difference_gram(T, 2)
    return out


class TakeSystem:
    """``Q = blockdiag(H[inv[t]]) + L ⊗ I`` and ``c`` of ``min ½wᵀQw − cᵀw`` over a take.

    Parameters
    ----------
    H : (n_patterns, K, K) float64
        Per-visibility-pattern data blocks (with the L2 term).
    inv : (T,) int64
        Pattern of each frame.
    c : (T, K) float64
        Linear term per frame.
    Ldiag : (3, T) float64
        From :func:`temporal_diagonals`.
    """

    def __init__(self, H, inv, c, Ldiag):
        self.H, self.inv, self.c, self.L = H, inv, c, Ldiag
        self.T, self.K = c.shape
        self.reach = 2 if Ldiag[2].any() else (1 if Ldiag[1].any() else 0)
        self._base = None

    def matvec(self, W):
        """(T, K): ``Q`` applied to ``W (T, K)``."""
        out = np.empty_like(W)
        step = max(1, _CHUNK_ENTRIES // (self.K * self.K))
        for a in range(0, self.T, step):
            out[a:a + step] = hmatvec(self.H[self.inv[a:a + step]], W[a:a + step])
        return out + self.temporal(W)

    def temporal(self, W):
        """(T, K): ``(L ⊗ I) W``."""
        out = self.L[0][:, None] * W
        for s in (1, 2):
            if self.T > s:
                ls = self.L[s][:self.T - s, None]
                out[s:] += ls * W[:-s]
                out[:-s] += ls * W[s:]
        return out

    def objective(self, W):
        """``½ wᵀQw − cᵀw`` (half the objective of :func:`crossmap.solve.solve`, less a constant)."""
        return float(0.5 * np.vdot(W, self.matvec(W)) - np.vdot(self.c, W))

    def _nonzero_diagonals(self):
        """(K + reach, T·K): the diagonals 0..K−1, K, 2K of ``Q`` that are not all zero, formed once."""
        if self._base is None:
            T, K = self.T, self.K
            base = np.zeros((K + self.reach, T * K))
            ar = np.arange(K)
            for d in range(K):
                base[d].reshape(T, K)[:, :K - d] = self.H[self.inv[:, None], ar[None, d:], ar[None, :K - d]]
            base[0] += np.repeat(self.L[0], K)
            for s in range(1, self.reach + 1):
                base[K - 1 + s].reshape(T, K)[:T - s] = self.L[s][:T - s, None]
            self._base = base
        return self._base

    def reduced_band(self, free, ridge: float = 0.0):
        """Lower band storage ``(u + 1, T·K)`` of ``Q`` with held rows/columns set to identity
        (column-major, so LAPACK factors it in place)."""
        u = self.reach * self.K if self.reach else self.K - 1
        ab = _fortran((u + 1, self.T * self.K), np.zeros)
        _fill_identity_rows(self._nonzero_diagonals(), np.array(self._offsets()), free.ravel(), ridge, ab)
        return ab

    def _offsets(self):
        return list(range(self.K)) + [s * self.K for s in range(1, self.reach + 1)]

    COMPRESS = 0.7     # compress when that factorization costs less than this share of the full one

    def _compressed_width(self, free):
        """Half-bandwidth of :meth:`compressed_band`: the widest coupling between free variables."""
        f = free.ravel()
        pos = np.cumsum(f)
        d = self.reach * self.K if self.reach else self.K - 1
        pair = f[:len(f) - d] & f[d:]
        return int((pos[d:] - pos[:len(f) - d])[pair].max()) if pair.any() else self.K - 1

    def compressed_band(self, free, ridge: float = 0.0):
        """Lower band storage of ``Q`` restricted to the free variables (frame-major): the band
        narrows to about twice the free controls per frame, so a take where many controls sit
        on a bound factors much faster."""
        f = free.ravel()
        ab = _fortran((self._compressed_width(free) + 1, int(f.sum())), np.zeros)
        _fill_compressed(self._nonzero_diagonals(), np.array(self._offsets()), f, ab)
        ab[0] += ridge
        return ab

    def held_gradient(self, W, held):
        """(T, K) ``Q W − c`` on the ``held`` variables, 0 elsewhere (cheap when few are held)."""
        w, base = W.ravel(), self._nonzero_diagonals()
        n = len(w)
        i = np.flatnonzero(held.ravel())
        g = -self.c.ravel()[i]
        for row, d in enumerate(self._offsets()):
            up = i + d < n
            g[up] += base[row, i[up]] * w[i[up] + d]
            if d:
                down = i >= d
                g[down] += base[row, i[down] - d] * w[i[down] - d]
        out = np.zeros(n)
        out[i] = g
        return out.reshape(W.shape)

    def reduced_solve(self, free, rhs, ridge: float = 0.0):
        """Solve the system of :meth:`reduced_band` for ``rhs (T, K)``; None if not positive definite.

        When the free variables are few enough that :meth:`compressed_band` is cheaper (its
        factorization costs ``n_free·u²`` against ``T·K·(2K)²``), it is used instead; the held
        rows are identity either way, so the solution on them is ``rhs``."""
        T, K = self.T, self.K
        rhs = np.ascontiguousarray(rhs, dtype=np.float64).ravel()
        u_full = self.reach * K if self.reach else K - 1
        # Flops of each factorization, plus ~10 per candidate entry for building the compressed band.
        full = T * K * float(u_full + 1) ** 2
        compressed = free.sum() * float(self._compressed_width(free) + 1) ** 2 + 10.0 * (K + self.reach) * T * K
        if compressed < self.COMPRESS * full:
            f = free.ravel()
            if not f.any():
                return rhs.reshape(T, K)
            factor, info = lapack.dpbtrf(self.compressed_band(free, ridge), lower=1, overwrite_ab=1)
            if info:
                return None
            x = rhs.copy()
            x[f], info = lapack.dpbtrs(factor, rhs[f], lower=1, overwrite_b=1)
            return x.reshape(T, K)
        factor, info = lapack.dpbtrf(self.reduced_band(free, ridge), lower=1, overwrite_ab=1)
        if info:
            return None
        x, info = lapack.dpbtrs(factor, rhs, lower=1, overwrite_b=1)
        return x.reshape(T, K)

    def solve_columns(self, rhs):
        """``Q⁻¹`` (no variable held) applied to ``rhs (T, K·r)``, laid out per frame as r blocks
        of K; None if ``Q`` is not positive definite."""
        T, K = self.T, self.K
        r = rhs.shape[1] // K
        factor, info = lapack.dpbtrf(self.reduced_band(np.ones((T, K), bool)), lower=1, overwrite_ab=1)
        if info:
            return None
        B = rhs.reshape(T, r, K).transpose(0, 2, 1).reshape(T * K, r)
        X, info = lapack.dpbtrs(factor, np.asfortranarray(B), lower=1, overwrite_b=1)
        return X.reshape(T, K, r).transpose(0, 2, 1).reshape(T, K * r)

    def diagonal(self):
        """(T, K) diagonal of ``Q``."""
        ar = np.arange(self.K)
        return self.H[self.inv[:, None], ar[None, :], ar[None, :]] + self.L[0][:, None]


def _fortran(shape, alloc):
    """A column-major array, so LAPACK factors it in place instead of copying it."""
    return alloc(shape[::-1]).T


@njit(cache=True)
def _fill_identity_rows(base, offsets, f, ridge, ab):
    """Copy ``base`` into the band ``ab``, with identity rows and columns for the held variables."""
    n = len(f)
    for j in range(n):
        if not f[j]:
            ab[0, j] = 1.0
            continue
        for row in range(len(offsets)):
            d = offsets[row]
            if j + d < n and f[j + d]:
                ab[d, j] = base[row, j]
        ab[0, j] += ridge


@njit(cache=True)
def _fill_compressed(base, offsets, f, ab):
    """Copy the entries of ``base`` between free variables into the compressed band ``ab``."""
    n = len(f)
    col = -1
    pos = np.empty(n, np.int64)
    for j in range(n):
        if f[j]:
            col += 1
        pos[j] = col
    for j in range(n):
        if not f[j]:
            continue
        for row in range(len(offsets)):
            d = offsets[row]
            if j + d < n and f[j + d]:
                ab[pos[j + d] - pos[j], pos[j]] = base[row, j]


def held_values(code, lo, hi):
    return np.where(code < 0, lo, 0.0) + np.where(code > 0, hi, 0.0)


def _update(code, w, g, lo, hi):
    free_next = np.where(w < lo, -1, np.where(w > hi, 1, 0))
    return np.where(code == 0, free_next,
                    np.where(code < 0, np.where(g < 0, 0, -1), np.where(g > 0, 0, 1))).astype(np.int8)


def _reduced_solve(system, free, rhs, ridge):
    x = system.reduced_solve(free, rhs, ridge)
    if x is None:
        # Numerically singular (a control that no frame determines, and no L2): a tiny ridge
        # picks the smallest solution.
        ridge = 1e-10 * max(float(np.abs(system.H).max()), 1.0)
        x = system.reduced_solve(free, rhs, ridge)
    return x, ridge


def scaled_residual(system, w, g, lo, hi):
    """(T, K) ``d·|w − P(w − g/d)|`` with ``d`` the diagonal of ``Q``: ``|g|`` on free variables,
    the wrong-signed part of ``g`` on bound ones, continuous near the bounds."""
    d = np.maximum(system.diagonal(), np.finfo(float).tiny)
    return d * np.abs(w - np.clip(w - g / d, lo, hi))


def pdas_take(system: TakeSystem, lo, hi, code, *, tol: float = 1e-10, max_iter: int = 60,
              pdas_iter: int = 25, progress=None):
    """Box-constrained minimizer over the whole take.

    Primal-dual active-set steps (one banded factorization each) from the working set ``code``;
    if the rule has not settled after ``pdas_iter`` steps (it can cycle), projected-Newton steps
    with an Armijo search on the objective (Bertsekas 1982) take over from the clipped iterate,
    decreasing the objective monotonically until the relative KKT residual is below ``tol``.
    Returns ``(w, iterations, ridge)``.
    """
    code = code.astype(np.int8, copy=True)
    ridge, it, w = 0.0, 0, None
    for it in range(1, min(pdas_iter, max_iter) + 1):
        held = held_values(code, lo, hi)
        free = code == 0
        rhs = np.where(free, system.c - system.matvec(held), held) if held.any() else np.where(free, system.c, 0.0)
        w, ridge = _reduced_solve(system, free, rhs, ridge)
        # The free rows of the gradient vanish by construction: only the held ones are formed.
        nxt = _update(code, w, system.held_gradient(w, ~free), lo, hi)
        if progress is not None:
            progress()
        if np.array_equal(nxt, code):
            return np.clip(w, lo, hi), it, ridge
        code = nxt
    w = np.clip(w, lo, hi)
    f = system.objective(w)
    while it < max_iter:
        it += 1
        Qw = system.matvec(w)
        g = Qw - system.c
        res = scaled_residual(system, w, g, lo, hi)
        scale = max(float(np.abs(system.c).max()), float(np.abs(Qw).max()), np.finfo(float).tiny)
        if res.max() <= tol * scale:
            break
        d = np.maximum(system.diagonal(), np.finfo(float).tiny)
        eps = min(1e-3, float(np.abs(w - np.clip(w - g / d, lo, hi)).max()))
        held = ((w <= lo + eps) & (g > 0)) | ((w >= hi - eps) & (g < 0))
        step, ridge = _reduced_solve(system, ~held, np.where(held, 0.0, -g), ridge)
        step = np.where(held, -g / d, step)
        alpha = 1.0
        while True:
            trial = np.clip(w + alpha * step, lo, hi)
            ft = system.objective(trial)
            if ft <= f + 1e-4 * float(np.vdot(g, trial - w)) or alpha < 1e-12:
                break
            alpha *= 0.5
        w, f = trial, ft
        if progress is not None:
            progress()
    return w, it, ridge
