"""Batched box-constrained QP kernels for many small independent problems (one per frame).

Each frame ``t`` solves ``min ½ wᵀ H_t w − b_tᵀ w  s.t.  lo ≤ w ≤ hi`` with its own SPD ``H_t
(K, K)``. A working set is coded per variable as ``-1`` (held at ``lo``), ``+1`` (held at ``hi``)
or ``0`` (free). Every step is vectorized over frames: frames are grouped by the size of the
system they need, never looped over one by one.
"""

from __future__ import annotations

import numpy as np

__all__ = ["equality_solve", "pdas", "primal_active_set", "hmatvec"]


def hmatvec(H, x):
    """(n, K): ``H[i] @ x[i]`` for every frame."""
    return np.matmul(H, x[:, :, None])[:, :, 0]


def _held(code, lo, hi):
    """(n, K) bound value of held variables, 0 on free ones."""
    return np.where(code < 0, lo, 0.0) + np.where(code > 0, hi, 0.0)


def _buckets(sizes, K):
    """Group frames by system size, padded up to a multiple of ``K // 4`` (at least 8): few
    LAPACK batches, little padding work."""
    width = max(8, K // 4)
    top = np.minimum(-(-sizes // width) * width, K)
    for S in np.unique(top):
        yield int(S), np.flatnonzero(top == S)


def _padded(sizes, first, S):
    """Indices ``(n, S)`` listing each frame's ``sizes`` chosen variables (``first`` marks them)
    before others, and the (n, S) mask of the chosen ones; the others become identity rows."""
    order = np.argsort(~first, axis=1, kind="stable")[:, :S]
    return order, np.arange(S)[None, :] < sizes[:, None]


def equality_solve(H, b, code, lo, hi, *, G=None, wu=None):
    """Minimizer with the held variables fixed at their bounds, for every frame.

    The free block ``H_FF`` is solved directly; when the inverses ``G`` (n, K, K) and
    unconstrained minimizers ``wu`` (n, K) are given and fewer variables are held than free, the
    held block of the inverse (a Schur complement: ``w = wu − G_:B G_BB⁻¹ (wu_B − c_B)``) is
    solved instead, which is smaller. Frames are batched by system size (padded with identity
    rows), never looped over.

    Returns
    -------
    w : (n, K) float64
    """
    n, K = b.shape
    c = _held(code, lo, hi)
    w = c.copy()
    free = code == 0
    n_free = free.sum(axis=1)
    schur = np.zeros(n, bool) if G is None else (K - n_free) < n_free
    direct = np.flatnonzero(~schur & (n_free > 0))
    if len(direct):
        r0 = b[direct] - hmatvec(H[direct], c[direct])
        for S, sub in _buckets(n_free[direct], K):
            rows = direct[sub]
            if S == K:      # no gather needed: held rows/columns become identity in place
                f = free[rows]
                M = H[rows] * (f[:, :, None] & f[:, None, :])
                M[:, np.arange(K), np.arange(K)] += ~f
                x = np.linalg.solve(M, np.where(f, r0[sub], 0.0)[:, :, None])[:, :, 0]
                w[rows] = np.where(f, x, c[rows])
                continue
            idx, f = _padded(n_free[rows], free[rows], S)
            r = rows[:, None]
            M = H[r[:, :, None], idx[:, :, None], idx[:, None, :]] * (f[:, :, None] & f[:, None, :])
            M[:, np.arange(S), np.arange(S)] += ~f
            x = np.linalg.solve(M, np.where(f, r0[sub[:, None], idx], 0.0)[:, :, None])[:, :, 0]
            w[r, idx] = np.where(f, x, c[r, idx])
    held = np.flatnonzero(schur)
    if len(held):
        w[held] = wu[held]
        m = K - n_free[held]
        for S, sub in _buckets(m, K):
            rows = held[sub[m[sub] > 0]]
            if not len(rows):
                continue
            idx, h = _padded(K - n_free[rows], ~free[rows], S)
            r = rows[:, None]
            M = G[r[:, :, None], idx[:, :, None], idx[:, None, :]] * (h[:, :, None] & h[:, None, :])
            M[:, np.arange(S), np.arange(S)] += ~h
            nu = np.linalg.solve(M, np.where(h, wu[r, idx] - c[r, idx], 0.0)[:, :, None])
            GB = G[r[:, :, None], np.arange(K)[None, :, None], idx[:, None, :]]
            w[rows] = wu[rows] - np.matmul(GB, nu * h[:, :, None])[:, :, 0]
            w[rows] = np.where(free[rows], w[rows], c[rows])
    return w


def _pdas_update(code, w, g, lo, hi):
    """The primal-dual active-set rule: hold a free variable that left its box, free a held one
    whose multiplier has the wrong sign."""
    free_next = np.where(w < lo, -1, np.where(w > hi, 1, 0))
    low_next = np.where(g < 0, 0, -1)
    high_next = np.where(g > 0, 0, 1)
    return np.where(code == 0, free_next, np.where(code < 0, low_next, high_next)).astype(np.int8)


def pdas(H, b, lo, hi, code, *, G=None, wu=None, max_iter=8):
    """Primal-dual active-set (semismooth Newton) iterations from the working set ``code``.

    Returns ``(w, code, iterations, done)``: ``done (n,)`` marks frames whose working set was
    reproduced by a step, so that ``w`` satisfies the KKT conditions; the others (the rule can
    cycle when ``H`` is not an M-matrix) are handed to :func:`primal_active_set`.
    """
    n, K = b.shape
    code = code.astype(np.int8, copy=True)
    w = np.empty_like(b)
    iters = np.zeros(n, np.int64)
    todo = np.arange(n)
    for _ in range(max_iter):
        if not len(todo):
            break
        Ht, ct = H[todo], code[todo]
        wt = equality_solve(Ht, b[todo], ct, lo, hi, G=None if G is None else G[todo],
                            wu=None if wu is None else wu[todo])
        nxt = _pdas_update(ct, wt, hmatvec(Ht, wt) - b[todo], lo, hi)
        w[todo] = wt
        iters[todo] += 1
        changed = (nxt != ct).any(axis=1)
        code[todo] = nxt
        todo = todo[changed]
    done = np.ones(n, bool)
    done[todo] = False
    return np.clip(w, lo, hi), code, iters, done


def primal_active_set(H, b, lo, hi, w, *, max_iter=None):
    """Feasible (primal) active-set method from the feasible points ``w`` (n, K), batched.

    Each step solves the equality problem of the working set; if that point leaves the box, the
    frame moves to the first bound on the way and holds it, otherwise it frees the held variable
    whose multiplier is most wrong. The objective decreases monotonically, so it terminates
    where the primal-dual rule can cycle. Returns ``(w, iterations, done)``.
    """
    n, K = b.shape
    max_iter = 4 * K + 10 if max_iter is None else max_iter
    w = np.clip(w, lo, hi)
    code = np.where(w <= lo, -1, np.where(w >= hi, 1, 0)).astype(np.int8)
    iters = np.zeros(n, np.int64)
    todo = np.arange(n)
    diag = np.sqrt(np.maximum(np.einsum("nii->ni", H), np.finfo(float).tiny))
    for _ in range(max_iter):
        if not len(todo):
            break
        Ht, bt, ct, wt = H[todo], b[todo], code[todo], w[todo]
        target = equality_solve(Ht, bt, ct, lo, hi)
        d = np.where(ct == 0, target - wt, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(d > 0, (hi - wt) / d, np.where(d < 0, (lo - wt) / d, np.inf))
        room = np.where(np.isnan(room), np.inf, np.maximum(room, 0.0))
        block = room.argmin(axis=1)
        alpha = room[np.arange(len(todo)), block]
        iters[todo] += 1
        moving = alpha < 1.0
        # Blocked: step to the first bound and hold it (exactly, so the box is never left).
        mv = np.flatnonzero(moving)
        wt[mv] += alpha[mv, None] * d[mv]
        side = np.sign(d[mv, block[mv]]).astype(np.int8)
        ct[mv, block[mv]] = side
        wt[mv, block[mv]] = np.where(side > 0, hi[block[mv]], lo[block[mv]])
        wt[mv] = np.clip(wt[mv], lo, hi)
        # Reached: check the multipliers of the held variables, free the worst one.
        st = np.flatnonzero(~moving)
        wt[st] = np.clip(target[st], lo, hi)
        g = hmatvec(Ht[st], wt[st]) - bt[st]
        scale = np.abs(bt[st]).max(axis=1, keepdims=True) + np.abs(hmatvec(Ht[st], wt[st])).max(axis=1, keepdims=True)
        wrong = np.where(ct[st] < 0, -g, np.where(ct[st] > 0, g, 0.0)) / diag[todo[st]]
        wrong = np.where(wrong * diag[todo[st]] > 1e-13 * scale, wrong, 0.0)
        worst = wrong.argmax(axis=1)
        release = wrong[np.arange(len(st)), worst] > 0
        ct[st[release], worst[release]] = 0
        w[todo], code[todo] = wt, ct
        finished = np.zeros(len(todo), bool)
        finished[st[~release]] = True
        todo = todo[~finished]
    done = np.ones(n, bool)
    done[todo] = False
    return w, iters, done
