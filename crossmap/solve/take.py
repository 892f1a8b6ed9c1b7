"""Whole-take mode: one banded QP over all frames, with the temporal terms.

Primal-dual active-set steps on the banded Hessian (LAPACK banded Cholesky; held variables
become identity rows, or are removed when that narrows the band enough,
:mod:`crossmap.solve._banded`), warm-started from the unconstrained smoother's solution, with a
projected-Newton safeguard against cycling.
"""

from __future__ import annotations

import warnings

import numpy as np

from crossmap.progress import track
from crossmap.solve._banded import TakeSystem, pdas_take, temporal_diagonals
from crossmap.solve.frames import _solve_frames, solve_frames
from crossmap.solve.system import (Solution, SolverData, UnderdeterminedWarning, _check_w0, _code, _frames,
                                   _kkt, _nonneg, _yy, precompute)

__all__ = ["solve_take", "solve"]


# -- whole-take mode -----------------------------------------------------------------------------
def solve_take(data: SolverData, Y, *, mu1: float, mu2: float, w0=None, tol: float = 1e-10,
               max_iter: int = 60, progress: bool = False) -> Solution:
    """Whole-take solve with the temporal terms: one banded QP over all frames.

    Parameters
    ----------
    data : SolverData
    Y : (n_frames, 3·n_markers) or (n_frames, n_markers, 3) array_like
        Target displacements, NaN for unseen markers (all-NaN frames are filled by the
        temporal terms).
    mu1, mu2 : float
        First- and second-difference weights, ``>= 0`` (see :func:`choose_smoothing`).
    w0 : (n_frames, n_controls) array_like, optional
        Warm start (default: the unconstrained whole-take solution clipped to the bounds, or
        the per-frame solution when that does not exist).
    tol : float
        Relative KKT target of the projected-Newton safeguard (the active-set steps stop at an
        exact KKT point).
    max_iter : int
        Most banded factorizations.
    progress : bool
        Progress bar over factorizations.

    Returns
    -------
    Solution
    """
    mu1, mu2 = _nonneg("mu1", mu1), _nonneg("mu2", mu2)
    fr = _frames(data, Y)
    T, K = fr.c.shape
    w0 = _check_w0(w0, (T, K))
    system = TakeSystem(fr.H, fr.inv, fr.c, temporal_diagonals(T, mu1, mu2))
    if w0 is None:
        # Warm start: the unconstrained smoother's solution, clipped; its held bounds are closer
        # to the optimum's than the per-frame solution's (16 against 21 banded factorizations on
        # a 36,000-frame take). The per-frame solution where Q is singular. (A copy of c: with one
        # right-hand side, solve_columns' LAPACK call overwrites it in place.)
        free = system.solve_columns(fr.c.copy())
        ok = free is not None and np.isfinite(free).all()
        w0 = np.clip(free, data.lo, data.hi) if ok else _solve_frames(data, fr, None, False).w
    lo, hi = data.lo, data.hi
    code = _code(w0, lo, hi)
    bar = iter(track(range(max_iter), desc="active-set steps", unit="step", enabled=progress))
    w, iterations, _ = pdas_take(system, lo, hi, code, tol=tol, max_iter=max_iter,
                                 progress=(lambda: next(bar, None)) if progress else None)
    flagged = fr.flagged_p[fr.inv]
    if flagged.any():
        warnings.warn(f"{int(flagged.sum())} of {T} frames (first: frame {int(np.flatnonzero(flagged)[0])}) "
                      "see too few markers to determine every control; they are flagged and filled "
                      "from the temporal terms", UnderdeterminedWarning, stacklevel=2)
    w = np.clip(w, lo, hi)
    kkt, Qw = _kkt(system, w, lo, hi, per_frame=(mu1 == 0 and mu2 == 0))
    objective = float(np.vdot(w, Qw) - 2 * np.vdot(fr.c, w) + _yy(data, fr))
    return Solution(w, int(iterations), float(kkt.max()), kkt, flagged, fr.vis.sum(axis=1), mu1, mu2, objective)


def solve(A, Y, lo=None, hi=None, *, l2: float = 0.0, l1: float = 0.0, mu1: float = 0.0,
          mu2: float = 0.0, marker_confidence=None) -> Solution:
    """One call: :func:`precompute`, then :func:`solve_frames` if ``mu1 = mu2 = 0``, else
    :func:`solve_take`. Arguments as there."""
    data = precompute(A, lo, hi, l2=l2, l1=l1, marker_confidence=marker_confidence)
    if _nonneg("mu1", mu1) == 0 and _nonneg("mu2", mu2) == 0:
        return solve_frames(data, Y)
    return solve_take(data, Y, mu1=mu1, mu2=mu2)
