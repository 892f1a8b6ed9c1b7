"""The animeme graph and the choice of one mode per phone: A* (used) and Viterbi (reference).

Nodes are ``(j, g)``: occurrence ``j`` of the sequence played in mode ``g``. Choosing ``g_j``
after ``g_{j-1}`` costs ``E = w_c·E_c(j, g_j) + w_s·E_s(j, g_{j-1}, g_j)``:

- ``E_c = −log P(g | p_j, context)`` from the training statistics (:func:`dam.model.modes.context_costs`);
- ``E_s = Σ_k Σ_{r=0..2} (d^r/dt^r A_{j−1}(1) − d^r/dt^r A_j(0))²``, the C2 mismatch where the
  two animemes meet, with derivatives in absolute time (``d/dt = (1/d_j) d/du``), time counted
  in the model's training frames.

A* expands partial paths by ``cost + h(j)``, ``h(j) = Σ_{j' > j} min_g w_c·E_c(j', g)``; since
``E_s >= 0`` the heuristic never overestimates and is consistent, so the first complete path
popped is optimal, as the Viterbi programme confirms.

A phone with a single mode cuts the graph: the best path before it does not depend on the one
after it. :func:`select_modes` therefore runs A* on each run of consecutive several-mode phones
(with the fixed neighbours' joint costs folded in), and settles runs of one phone by a
vectorized minimum; the path is the same.
"""

from __future__ import annotations

import heapq

import numpy as np


__all__ = ["node_costs", "astar", "viterbi", "select_modes"]


def node_costs(unit_table, context_cost, durations, start, end, *, w_c: float = 1000.0, w_s: float = 1.0,
               time_unit: float = 1.0):
    """Costs of the animeme graph of one sequence.

    Parameters
    ----------
    unit_table : (n_phones, G) int
        Unit (phone, mode) of each occurrence's mode ``g``; any valid index where the mode does not exist.
    context_cost : (n_phones, G) float
        ``E_c`` of each occurrence's modes; +inf where the mode does not exist.
    durations : (n_phones,) d_j in seconds
    start, end : (n_units, 3, n_controls) from :func:`dam.model.animeme.joint_derivatives`
    w_c, w_s : float
    time_unit : float
        Seconds per unit of absolute time in the derivatives; synthesis uses the model's training
        frame (``1/fps``), so ``E_s`` is on the scale of per-frame changes, comparable to
        ``w_c·E_c`` (in seconds the acceleration terms alone reach 1e8 and decide every choice).

    Returns
    -------
    unary : (n_phones, G) ``w_c·E_c``
    pair : (n_phones - 1, G, G) ``w_s·E_s`` between occurrence ``j`` in mode ``g'`` and ``j+1`` in mode ``g``
    """
    d = np.asarray(durations, dtype=np.float64) / time_unit
    per_t = d[:, None] ** -np.arange(3.0)[None, :]                           # (n_phones, 3): 1/d^r
    tail = end[unit_table] * per_t[:, None, :, None]                       # (n_phones, G, 3, K)
    head = start[unit_table] * per_t[:, None, :, None]
    diff = tail[:-1, :, None] - head[1:, None, :]                          # (n_phones-1, G, G, 3, K)
    pair = w_s * np.einsum("jabrk,jabrk->jab", diff, diff)
    return w_c * np.asarray(context_cost, dtype=np.float64), pair


def viterbi(unary, pair):
    """Cheapest mode path by dynamic programming (the reference for :func:`astar`).

    Parameters
    ----------
    unary : (n_phones, G), +inf for missing modes
    pair : (n_phones - 1, G, G)

    Returns
    -------
    path : (n_phones,) int
    cost : float
    """
    unary = np.asarray(unary, dtype=np.float64)
    n, G = unary.shape
    best = unary[0].copy()
    back = np.zeros((n, G), dtype=np.int64)
    for j in range(1, n):
        total = best[:, None] + pair[j - 1]
        back[j] = np.argmin(total, axis=0)
        best = total[back[j], np.arange(G)] + unary[j]
    path = np.empty(n, dtype=np.int64)
    path[-1] = int(np.argmin(best))
    for j in range(n - 1, 0, -1):
        path[j - 1] = back[j, path[j]]
    return path, float(best[path[-1]])


def astar(unary, pair):
    """Cheapest mode path by A* over the animeme graph.

    Parameters
    ----------
    unary : (n_phones, G), +inf for missing modes
    pair : (n_phones - 1, G, G), >= 0

    Returns
    -------
    path : (n_phones,) int
    cost : float
    """
    unary = np.asarray(unary, dtype=np.float64)
    n, G = unary.shape
    finite = np.isfinite(unary)
    mins = unary.min(axis=1)
    h = np.r_[np.cumsum(mins[::-1])[::-1][1:], 0.0].tolist()            # h(j) = Σ_{j' > j} min_g unary
    U = unary.tolist()
    P = np.asarray(pair, dtype=np.float64).tolist()
    options = [np.flatnonzero(row).tolist() for row in finite]
    inf = float("inf")
    best = [[inf] * G for _ in range(n)]     # cheapest known cost of each node
    parent = [[-1] * G for _ in range(n)]
    done = [[False] * G for _ in range(n)]
    heap = []
    push, pop = heapq.heappush, heapq.heappop
    for g in options[0]:
        best[0][g] = U[0][g]
        push(heap, (U[0][g] + h[0], 0, g))
    last = n - 1
    while heap:
        _, j, g = pop(heap)
        if done[j][g]:
            continue
        done[j][g] = True
        c = best[j][g]
        if j == last:
            path = [g]
            for i in range(last, 0, -1):
                g = parent[i][g]
                path.append(g)
            return np.array(path[::-1], dtype=np.int64), c
        pj, uj, hj, bj, dj, parj = P[j][g], U[j + 1], h[j + 1], best[j + 1], done[j + 1], parent[j + 1]
        for g2 in options[j + 1]:
            c2 = c + pj[g2] + uj[g2]
            if c2 < bj[g2] and not dj[g2]:
                bj[g2] = c2
                parj[g2] = g
                push(heap, (c2 + hj, j + 1, g2))
    raise ValueError("the animeme graph has no complete path (a phone without any mode)")


def select_modes(unary, pair):
    """Cheapest mode path, A* on each stretch of several-mode phones (see the module docstring).

    Parameters and returns as :func:`astar`.
    """
    unary = np.asarray(unary, dtype=np.float64)
    pair = np.asarray(pair, dtype=np.float64)
    n = len(unary)
    finite = np.isfinite(unary)
    if not finite.any(axis=1).all():
        raise ValueError("the animeme graph has no complete path (a phone without any mode)")
    path = np.argmin(unary, axis=1)                       # the only mode of single-mode phones
    multi = np.flatnonzero(finite.sum(axis=1) > 1)
    if len(multi):
        runs = np.split(multi, np.flatnonzero(np.diff(multi) > 1) + 1)
        lone = np.array([r[0] for r in runs if len(r) == 1], dtype=np.int64)
        if len(lone):                                     # one free phone between fixed ones
            cost = unary[lone].copy()
            inner = lone > 0
            cost[inner] += pair[lone[inner] - 1, path[lone[inner] - 1], :]
            outer = lone < n - 1
            cost[outer] += pair[lone[outer], :, path[lone[outer] + 1]]
            path[lone] = np.argmin(cost, axis=1)
        for r in runs:
            if len(r) > 1:
                a, b = r[0], r[-1]
                U = unary[a:b + 1].copy()
                if a > 0:
                    U[0] += pair[a - 1, path[a - 1], :]
                if b < n - 1:
                    U[-1] += pair[b, :, path[b + 1]]
                path[a:b + 1] = astar(U, pair[a:b])[0]
    total = unary[np.arange(n), path].sum() + pair[np.arange(n - 1), path[:-1], path[1:]].sum()
    return path.astype(np.int64), float(total)
