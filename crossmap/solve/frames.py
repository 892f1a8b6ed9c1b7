"""Per-frame mode (no temporal terms): every frame its own small box-constrained QP.

``AᵀM_tA + λ2 I`` is formed once per visibility pattern from per-marker Gram blocks (so a frame
costs ``Aᵀy`` plus a ``K×K`` solve whatever the vertex count); a compiled kernel
(:mod:`crossmap.solve._boxqp`) then runs a primal-dual active-set iteration per frame, in time
order, each frame starting from the previous frame's final working set, and finishes any frame
where that rule cycles with a monotone primal active-set method.
"""

from __future__ import annotations

import warnings

import numpy as np

from crossmap.progress import track
from crossmap.solve._boxqp import solve_frames_kernel
from crossmap.solve.system import (Solution, SolverData, UnderdeterminedWarning, _check_w0, _code, _frames,
                                   _yy)

__all__ = ["solve_frames"]


# -- per-frame mode ------------------------------------------------------------------------------
def solve_frames(data: SolverData, Y, *, w0=None, progress: bool = False) -> Solution:
    """Per-frame solve (no temporal terms): all frames in one compiled pass, no Python loop per frame.

    Parameters
    ----------
    data : SolverData
    Y : (n_frames, 3·n_markers) or (n_frames, n_markers, 3) array_like
        Target displacements, NaN for unseen markers.
    w0 : (n_frames, n_controls) array_like, optional
        Warm start: its held bounds are the first working set.
    progress : bool
        Progress bar over chunks of frames.

    Returns
    -------
    Solution
        Frames that are ``flagged`` raise one :class:`UnderdeterminedWarning`.
    """
    fr = _frames(data, Y)
    sol = _solve_frames(data, fr, _check_w0(w0, fr.c.shape), progress)
    if sol.flagged.any():
        warnings.warn(f"{int(sol.flagged.sum())} of {len(sol.w)} frames (first: frame "
                      f"{int(np.flatnonzero(sol.flagged)[0])}) see too few markers to determine every "
                      "control; they are flagged and get the regularized, bounded solution",
                      UnderdeterminedWarning, stacklevel=2)
    return sol


def _solve_frames(data, fr, w0, progress):
    T, K = fr.c.shape
    lo, hi = data.lo, data.hi
    # Rank-deficient patterns without enough L2 get a tiny ridge: the smallest-norm minimizer.
    eps = 1e-10 * max(float(np.einsum("mii->", data.gram)) / K, np.finfo(float).tiny)
    ridge = fr.flagged_p * max(eps - data.l2, 0.0)
    code = np.zeros((1, K), np.int8) if w0 is None else _code(w0, lo, hi)
    w = np.empty((T, K))
    res, mag, quad = np.empty(T), np.empty(T), np.empty(T)
    iterations = 0
    # Chunks only to show progress; each chunk starts from the last working set of the one before.
    step = T if not progress else max(1000, T // 50)
    for a in track(range(0, T, step), desc="frames", unit="chunk", enabled=progress):
        sl = slice(a, a + step)
        if w0 is None:
            start, use = np.repeat(code[-1:], min(step, T - a), axis=0), False
        else:
            start, use = code[sl], True
        out = solve_frames_kernel(fr.H, ridge, fr.inv[sl], fr.c[sl], lo, hi, start, use, 12, 4 * K + 10)
        w[sl], steps, done, res[sl], mag[sl], quad[sl] = out
        if w0 is None:
            code = _code(w[sl][-1:], lo, hi)
        iterations = max(iterations, int(steps.max()))
        if not done.all():
            warnings.warn(f"the active-set method did not converge in {int((~done).sum())} frames (first: "
                          f"frame {a + int(np.flatnonzero(~done)[0])}); see Solution.kkt_frames",
                          RuntimeWarning, stacklevel=3)
    kkt = np.where(mag > 0, res / np.where(mag > 0, mag, 1.0), res)
    return Solution(w, iterations, float(kkt.max()), kkt, fr.flagged_p[fr.inv], fr.vis.sum(axis=1),
                    0.0, 0.0, float(quad.sum() + _yy(data, fr)))
