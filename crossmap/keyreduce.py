"""Key reduction: the fewest samples whose linear interpolation reproduces a curve within a tolerance.

A dense curve sampled every frame becomes a few keys for a DCC or a viewer: sample ``k`` may be
dropped when the straight line between the kept keys around it passes within ``tol`` of it.
:func:`reduce_keys` returns a **minimum** set of kept samples (the first and last are always
kept), not a greedy one: greedy "extend the segment as far as it goes" can keep more keys than
needed, because a farther key is not always a better place to start the next segment.

The minimum is a shortest path from the first sample to the last in the graph whose edges
``i -> j`` are the segments that reproduce every sample between them, found breadth first.
Whether ``i -> j`` is an edge is an interval test: the segment's slope must lie inside the
intersection of the slope intervals ``[(y_k - y_i - tol) / (t_k - t_i), (y_k - y_i + tol) / (t_k - t_i)]``
of the samples ``i < k < j`` (the "cone" from ``i``); a running max/min over ``k`` gives every
``j`` at once, and the cone only shrinks, so once it is empty no farther ``j`` can be reached.
Several curves given as columns share one key set (glTF's single sampler animates every morph
target at the same times): an edge must hold for every column.
"""

from __future__ import annotations

import numpy as np

from .errors import CrossmapError

__all__ = ["reduce_keys", "check_tolerance"]

# Elements per block of the (anchors, offsets, columns) edge test: bounds the working memory.
_BLOCK = 1 << 21
# The tolerance is tightened by this relative amount so that rounding in a consumer's own
# interpolation (np.interp, a DCC's evaluator) cannot push a dropped sample just past ``tol``.
_ROUNDING = 1e-9


def check_tolerance(tol, what: str = "reduce") -> float:
    """``tol`` as a finite float >= 0; otherwise a :class:`CrossmapError` naming ``what``."""
    try:
        ok = bool(np.isfinite(tol) and tol >= 0) and not isinstance(tol, bool)
    except TypeError:
        ok = False
    if not ok:
        raise CrossmapError(f"{what} must be a tolerance >= 0 (curve units, e.g. 0.001), got {tol!r}")
    return float(tol)


def _edges(t: np.ndarray, Y: np.ndarray, anchors: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Every edge ``i -> j`` from ``anchors``: (j, i) arrays.

    The window of offsets starts small and doubles for the anchors whose cone is still open at
    its end, so the work per anchor is proportional to how far its cone reaches.
    """
    n, m = Y.shape
    out_j, out_i = [], []
    width = 16
    while len(anchors):
        width = min(width, n - 1 - int(anchors.min()))
        reopen = []
        rows = max(1, _BLOCK // (width * m))
        for a in range(0, len(anchors), rows):
            A = anchors[a:a + rows]
            d = np.arange(1, width + 1)
            idx = np.minimum(A[:, None] + d, n - 1)                          # (b, W)
            inside = A[:, None] + d <= n - 1
            dt = (t[idx] - t[A][:, None])[:, :, None]                        # (b, W, 1)
            dy = Y[idx] - Y[A][:, None, :]                                   # (b, W, m)
            lo = np.maximum.accumulate((dy - tol) / dt, axis=1)              # cone including offset d
            hi = np.minimum.accumulate((dy + tol) / dt, axis=1)
            slope = dy / dt
            # the segment to offset d must fit the cone of the samples strictly between
            lo_before = np.concatenate([np.full_like(lo[:, :1], -np.inf), lo[:, :-1]], axis=1)
            hi_before = np.concatenate([np.full_like(hi[:, :1], np.inf), hi[:, :-1]], axis=1)
            ok = inside & ((lo_before <= slope) & (slope <= hi_before)).all(axis=2)
            rows_ok, cols_ok = np.nonzero(ok)
            out_j.append(A[rows_ok] + d[cols_ok])
            out_i.append(A[rows_ok])
            still_open = (lo[:, -1] <= hi[:, -1]).all(axis=1) & (A + width < n - 1)
            reopen.append(A[still_open])
        anchors = np.concatenate(reopen)
        if len(anchors):
            # redo the open anchors over the doubled window (their short edges come out again;
            # the caller keeps each node's first parent, so duplicates are harmless)
            width *= 2
    return np.concatenate(out_j), np.concatenate(out_i)


def reduce_keys(t, Y, tol: float) -> np.ndarray:
    """Indices of the fewest samples whose linear interpolation is within ``tol`` of every sample.

    Parameters
    ----------
    t : (n,) float, strictly increasing
        Sample times (any unit: frames or seconds give the same keys).
    Y : (n,) or (n, m) float
        One curve, or ``m`` curves that share one key set (every column must be reproduced).
    tol : float >= 0
        Largest allowed ``|interp(t_k) - Y[k]|`` at a dropped sample, in the curve's units.

    Returns
    -------
    keep : (n_keys,) int64, increasing, with ``keep[0] == 0`` and ``keep[-1] == n - 1``
        A minimum set: no smaller subset of the samples (with the first and last) reproduces the
        curves within ``tol`` by linear interpolation.
    """
    tol = check_tolerance(tol, "tol")
    t = np.asarray(t, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    if Y.ndim == 1:
        Y = Y[:, None]
    if t.ndim != 1 or Y.ndim != 2 or len(Y) != len(t):
        raise CrossmapError(f"t must be (n,) and Y (n,) or (n, m); got t {t.shape}, Y {Y.shape}")
    if not (np.isfinite(t).all() and np.isfinite(Y).all()):
        raise CrossmapError("t and Y must be finite (no NaN or infinite values)")
    if (np.diff(t) <= 0).any():
        raise CrossmapError("t must be strictly increasing")
    n = len(t)
    if n == 0:
        raise CrossmapError("no samples to reduce (t is empty)")
    if n <= 2:
        return np.arange(n, dtype=np.int64)
    Y = Y[:, (Y != Y[:1]).any(axis=0)]  # a constant curve never constrains a segment
    if Y.shape[1] == 0:
        return np.array([0, n - 1], dtype=np.int64)
    tol *= 1 - _ROUNDING
    parent = np.full(n, -1, dtype=np.int64)
    parent[0] = 0
    frontier = np.array([0], dtype=np.int64)
    # Breadth first: each layer is one more key. The highest reached sample always has an edge to
    # its successor, so the frontier is never empty before the last sample is reached.
    while parent[-1] < 0:
        j, i = _edges(t, Y, frontier, tol)
        new = parent[j] < 0
        j, first = np.unique(j[new], return_index=True)
        parent[j] = i[new][first]
        frontier = j
    keep = [n - 1]
    while keep[-1] != 0:
        keep.append(int(parent[keep[-1]]))
    return np.array(keep[::-1], dtype=np.int64)
