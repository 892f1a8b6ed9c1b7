"""Compiled kernel for many small box-constrained QPs, one per frame.

Each frame ``t`` solves ``min ½ wᵀ H w − bᵀ w  s.t.  lo ≤ w ≤ hi`` with ``H = H[p[t]]`` (SPD, one
per visibility pattern). A working set is coded per variable as ``-1`` (held at ``lo``), ``+1``
(held at ``hi``) or ``0`` (free).

Why compiled: the per-frame problems are tiny (``K ≤ ~60``) and need a few active-set steps each,
so numpy's per-call overhead dominates any batched formulation (measured with
``benchmarks/bench_crossmap.py``: a batched numpy version of this method ran at 5-7x the
unconstrained ridge floor on the same frames; this kernel runs at 1-2.5x).
Frames are visited in time order, so each starts from the previous frame's final working set.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["solve_frames_kernel"]


@njit(cache=True)
def _equality_solve(H, ridge, b, code, lo, hi, w, M, r, F):
    """Minimizer with the held variables at their bounds (Cholesky of the free block)."""
    K = len(b)
    nf = 0
    for i in range(K):
        if code[i] == 0:
            F[nf] = i
            nf += 1
            w[i] = 0.0
        else:
            w[i] = lo[i] if code[i] < 0 else hi[i]
    for a in range(nf):
        i = F[a]
        s = b[i]
        for j in range(K):
            if code[j] != 0:
                s -= H[i, j] * w[j]
        r[a] = s
        for c in range(a + 1):
            M[a, c] = H[i, F[c]]
        M[a, a] += ridge
    for j in range(nf):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        M[j, j] = d
        for i in range(j + 1, nf):
            s = M[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s / d
    for i in range(nf):
        s = r[i]
        for k in range(i):
            s -= M[i, k] * r[k]
        r[i] = s / M[i, i]
    for i in range(nf - 1, -1, -1):
        s = r[i]
        for k in range(i + 1, nf):
            s -= M[k, i] * r[k]
        r[i] = s / M[i, i]
    for a in range(nf):
        w[F[a]] = r[a]
    return True


@njit(cache=True)
def _gradient(H, ridge, b, w, g):
    K = len(b)
    for i in range(K):
        s = ridge * w[i] - b[i]
        for j in range(K):
            s += H[i, j] * w[j]
        g[i] = s


@njit(cache=True)
def _pdas(H, ridge, b, lo, hi, code, max_iter, w, M, r, F, new):
    """Primal-dual active-set steps from ``code``; True when a step reproduces its working set
    (then ``w`` is a KKT point). Returns ``(converged, steps)``."""
    K = len(b)
    for it in range(max_iter):
        if not _equality_solve(H, ridge, b, code, lo, hi, w, M, r, F):
            return False, it + 1
        same = True
        for i in range(K):
            if code[i] == 0:
                n = -1 if w[i] < lo[i] else (1 if w[i] > hi[i] else 0)
            else:   # the multiplier of a held variable: its gradient row
                gi = ridge * w[i] - b[i]
                for j in range(K):
                    gi += H[i, j] * w[j]
                if code[i] < 0:
                    n = 0 if gi < 0 else -1
                else:
                    n = 0 if gi > 0 else 1
            new[i] = n
            same = same and n == code[i]
        code[:] = new
        if same:
            return True, it + 1
    return False, max_iter


@njit(cache=True)
def _primal(H, ridge, b, lo, hi, code, max_iter, w, g, M, r, F, target):
    """Feasible active-set method from the clipped ``w``: monotone, so it terminates where the
    primal-dual rule cycles. Returns ``(converged, steps)``."""
    K = len(b)
    for i in range(K):
        w[i] = min(max(w[i], lo[i]), hi[i])
        code[i] = -1 if w[i] <= lo[i] else (1 if w[i] >= hi[i] else 0)
    for it in range(max_iter):
        if not _equality_solve(H, ridge, b, code, lo, hi, target, M, r, F):
            return False, it + 1
        alpha, block = 1.0, -1
        for i in range(K):
            if code[i] == 0:
                d = target[i] - w[i]
                if d < 0 and w[i] + d < lo[i]:
                    a = (lo[i] - w[i]) / d
                elif d > 0 and w[i] + d > hi[i]:
                    a = (hi[i] - w[i]) / d
                else:
                    continue
                if a < alpha:
                    alpha, block = max(a, 0.0), i
        if block >= 0:
            for i in range(K):
                if code[i] == 0:
                    w[i] = min(max(w[i] + alpha * (target[i] - w[i]), lo[i]), hi[i])
            up = target[block] > w[block]
            code[block] = 1 if up else -1
            w[block] = hi[block] if up else lo[block]
            continue
        for i in range(K):
            w[i] = target[i] if code[i] == 0 else w[i]
        _gradient(H, ridge, b, w, g)
        scale = 0.0
        for i in range(K):
            scale = max(scale, abs(b[i]), abs(g[i] + b[i]))
        worst, pick = 1e-13 * scale, -1
        for i in range(K):
            wrong = -g[i] if code[i] < 0 else (g[i] if code[i] > 0 else 0.0)
            if wrong > worst:
                worst, pick = wrong, i
        if pick < 0:
            return True, it + 1
        code[pick] = 0
    return False, max_iter


@njit(cache=True)
def solve_frames_kernel(H, ridge, p, b, lo, hi, code_in, use_code_in, max_pdas, max_primal):
    """Solve every frame; each starts from ``code_in[t]`` or else the previous frame's result.

    Parameters
    ----------
    H : (n_patterns, K, K) float64
        Hessian of each pattern (the KKT residual and objective use it as is).
    ridge : (n_patterns,) float64
        Extra diagonal used only in the solves (rank-deficient patterns).
    p : (T,) int64
    b : (T, K) float64
    lo, hi : (K,) float64
    code_in : (T, K) int8
    use_code_in : bool
    max_pdas, max_primal : int

    Returns
    -------
    W : (T, K) weights; steps : (T,) active-set steps; done : (T,) converged;
    res : (T,) largest ``d·|w − clip(w − g/d)|``; mag : (T,) ``max(‖b‖∞, ‖Hw‖∞)``;
    quad : (T,) ``wᵀHw − 2bᵀw``.
    """
    T, K = b.shape
    W = np.empty((T, K))
    steps = np.zeros(T, np.int64)
    done = np.zeros(T, np.bool_)
    res = np.empty(T)
    mag = np.empty(T)
    quad = np.empty(T)
    code = np.zeros(K, np.int8)
    new = np.empty(K, np.int8)
    w, g, r, target = np.empty(K), np.empty(K), np.empty(K), np.empty(K)
    M = np.empty((K, K))
    F = np.empty(K, np.int64)
    for t in range(T):
        Ht, bt, rt = H[p[t]], b[t], ridge[p[t]]
        if use_code_in:
            code[:] = code_in[t]
        ok, n = _pdas(Ht, rt, bt, lo, hi, code, max_pdas, w, M, r, F, new)
        if not ok:
            ok, n2 = _primal(Ht, rt, bt, lo, hi, code, max_primal, w, g, M, r, F, target)
            n += n2
        done[t], steps[t] = ok, n
        for i in range(K):
            w[i] = min(max(w[i], lo[i]), hi[i])
            W[t, i] = w[i]
        _gradient(Ht, 0.0, bt, w, g)
        worst, big, q = 0.0, 0.0, 0.0
        for i in range(K):
            big = max(big, abs(bt[i]), abs(g[i] + bt[i]))
            q += w[i] * (g[i] - bt[i])
            d = max(Ht[i, i], 1e-300)
            worst = max(worst, d * abs(w[i] - min(max(w[i] - g[i] / d, lo[i]), hi[i])))
        res[t], mag[t], quad[t] = worst, big, q
    return W, steps, done, res, mag, quad
