"""Compiled kernels of the hot loops: which phones each frame sees, training's Gram matrix and
synthesis's concatenation (numba; cached on disk after the first run, but for the Gram kernel,
compiled per process)."""

import functools

import numpy as np
from numba import njit


@njit(cache=True)
def frame_major(f0, f1, n_frames):
    """CSR pattern (rows, cols, indptr) of phone ``j`` seen by frames ``f0[j]:f1[j]``: a counting
    sort into frame-major order, phones increasing within a frame (no comparison sort)."""
    indptr = np.zeros(n_frames + 1, dtype=np.int64)
    for j in range(len(f0)):
        for i in range(f0[j], f1[j]):
            indptr[i + 1] += 1
    for i in range(n_frames):
        indptr[i + 1] += indptr[i]
    fill = indptr[:-1].copy()
    rows = np.empty(indptr[-1], dtype=np.int64)
    cols = np.empty(indptr[-1], dtype=np.int64)
    for j in range(len(f0)):
        for i in range(f0[j], f1[j]):
            rows[fill[i]] = i
            cols[fill[i]] = j
            fill[i] += 1
    return rows, cols, indptr


@functools.lru_cache(maxsize=None)
def gram_blocks(g: int):
    """The kernel ``(indptr, indices, data, n, c) -> (G, b)``: ``XᵀX`` and ``Xᵀc`` for CSR
    ``X (·, n)`` whose rows hold runs of ``g`` entries with consecutive columns (one phone's
    ``u^0 .. u^M``), ``G`` in block-upper form: block ``(a, b)`` of each pair of runs goes where
    ``a <= b`` (the caller mirrors the strictly upper blocks).

    Compiled once per run length (``g`` is a constant of the closure, so the ``g x g`` products
    unroll; measured 1.6x faster than ``g`` as an argument), in memory only: numba caches no closures.
    """
    @njit
    def kernel(indptr, indices, data, n, c):
        G, b_ = np.zeros((n, n)), np.zeros(n)
        for i in range(len(indptr) - 1):
            e1, ci = indptr[i + 1], c[i]
            for p in range(indptr[i], e1, g):
                a, x = indices[p], data[p:p + g]
                for m in range(g):
                    b_[a + m] += x[m] * ci
                for q in range(p, e1, g):
                    b, y = indices[q], data[q:q + g]
                    if a < b:
                        for m in range(g):
                            for k in range(g):
                                G[a + m, b + k] += x[m] * y[k]
                    elif b < a:
                        for m in range(g):
                            for k in range(g):
                                G[b + m, a + k] += y[m] * x[k]
                    else:                           # one unit, twice in a frame: both orders
                        both = 1.0 if q != p else 0.0
                        for m in range(g):
                            for k in range(g):
                                G[a + m, a + k] += x[m] * y[k] + both * y[m] * x[k]
        return G, b_

    return kernel


@njit(cache=True)
def concatenate_frames(indptr, label_of, unit_of, u, dist, near, inv_t, log_mag, per_degree, clamp, log_cutoff,
                       delta):
    """``C*`` of every frame and control: the fused loop of :func:`dam.model.dominance.concatenation`.

    A frame's entries ``indptr[i]:indptr[i+1]`` are the phones it sees; an entry whose dominance is
    below the cut-off and that is not nearby counts as unseen, and so does one below the cut-off
    relative to the frame's strongest phone (it would change the weights by less than the
    cut-off). Weights are relative to the strongest phone, so δ is too (as the module docstring of
    :mod:`dam.model.dominance` says).

    inv_t : (n_labels, n_controls) ``1 / (σ² + ε)``; log_mag : (n_labels, n_controls) ``log α``;
    per_degree : (n_units, M+1, n_controls)
    """
    n, K, M1 = len(indptr) - 1, inv_t.shape[1], per_degree.shape[1]
    out = np.empty((n, K))
    logd = np.empty((np.max(indptr[1:] - indptr[:-1]), K))
    top, num, den = np.empty(K), np.empty(K), np.empty(K)
    for i in range(n):
        e0, e1 = indptr[i], indptr[i + 1]
        top[:] = -1e300
        for e in range(e0, e1):
            l, de, ne = label_of[e], dist[e], near[e]
            for k in range(K):
                v = log_mag[l, k] - inv_t[l, k] * de
                if v < log_cutoff and not ne:
                    v -= 1e30
                logd[e - e0, k] = v
                top[k] = max(top[k], v)
        num[:] = 0.0
        den[:] = 0.0
        for e in range(e0, e1):
            x = min(max(u[e], -clamp), 1.0 + clamp)
            c = per_degree[unit_of[e]]
            for k in range(K):
                rel = logd[e - e0, k] - top[k]
                if rel < log_cutoff:      # below the cut-off of the strongest: out of the sum, as in training
                    continue
                w = np.exp(rel)
                a = c[M1 - 1, k]
                for m in range(M1 - 2, -1, -1):
                    a = a * x + c[m, k]
                num[k] += w * a
                den[k] += w
        for k in range(K):
            out[i, k] = num[k] / (den[k] + delta)
    return out
