"""Bounded regularized least squares: the one solver core of cross-mapping — the problem, its data and its checks.

For a basis ``A (3·n_markers, n_controls)`` (rows marker-major: x, y, z of marker 0, then marker 1,
...) and target displacements ``Y (n_frames, 3·n_markers)`` with NaN for the markers a frame does
not see, the weights ``w (n_frames, n_controls)`` minimize

    Σ_t ‖M_t (A w_t − y_t)‖²_Ω + λ2‖w_t‖² + λ1·1ᵀw_t + μ1‖w_t − w_{t−1}‖² + μ2‖w_{t+1} − 2w_t + w_{t−1}‖²
    subject to  lo ≤ w_t ≤ hi

where ``M_t`` masks the unseen markers and ``Ω`` holds optional per-marker confidences. The L1 term is
linear: with ``lo ≥ 0`` it is ``λ1‖w‖₁``; where a control's ``lo < 0`` it is a constant pull of
``λ1`` towards ``lo`` (it penalizes the signed value, not ``|w|``).

Two modes, a libigl-style precompute/solve pair:

- :func:`solve_frames` (``μ1 = μ2 = 0``): frames are independent. ``AᵀM_tA + λ2 I`` is formed
  once per visibility pattern from per-marker Gram blocks (so a frame costs ``Aᵀy`` plus a ``K×K``
  solve whatever the vertex count); a compiled kernel (:mod:`crossmap.solve._boxqp`) then runs a
  primal-dual active-set iteration per frame, in time order, each frame starting from the
  previous frame's final working set, and finishes any frame where that rule cycles with a
  monotone primal active-set method.
- :func:`solve_take`: one banded QP over the whole take, solved by primal-dual active-set steps on
  the banded Hessian (LAPACK banded Cholesky; held variables become identity rows, or are
  removed when that narrows the band enough), warm-started from the per-frame solution, with a
  projected-Newton safeguard against cycling.

:func:`choose_smoothing` picks ``μ2`` (and ``μ1 = ratio·μ2``) by generalized cross-validation of the
unconstrained whole-take smoother.

KKT residual. With ``g = Qw − c`` the gradient of half the objective (``Q`` its Hessian) and ``d``
the diagonal of ``Q``, the residual of variable ``i`` is ``d_i·|w_i − clip(w_i − g_i/d_i, lo_i, hi_i)|``:
``|g_i|`` for a free variable, the wrong-signed part of ``g_i`` at a bound. The relative residual of
a frame divides its largest entry by the gradient scale ``max(‖c‖∞, ‖Qw‖∞)``: of that frame in
per-frame mode, of the whole take in whole-take mode. Both solvers finish at exact KKT points of
their working sets, typically 1e-14 (the test bound is 1e-8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crossmap.errors import CrossmapError
from crossmap.solve._banded import TakeSystem, scaled_residual, temporal_diagonals

__all__ = ["SolveError", "UnderdeterminedWarning", "SolverData", "Solution", "precompute", "kkt_residual"]


class SolveError(CrossmapError):
    """Bad input to the solver (shapes, non-finite values, bounds, weights)."""


class UnderdeterminedWarning(UserWarning):
    """Some frames see too few markers to determine every control without regularization."""


@dataclass(frozen=True, eq=False)
class SolverData:
    """What :func:`precompute` factors once for a basis; reused for every take.

    Attributes
    ----------
    A : (3·n_markers, n_controls) float64
        The basis.
    lo, hi : (n_controls,) float64
        Bounds (``-inf``/``inf`` allowed, ``lo < hi``).
    l2, l1 : float
        Ridge weight ``λ2`` and linear (L1) weight ``λ1``.
    marker_confidence : (n_markers,) float64
        Per-marker confidence ``Ω`` (ones unless given).
    gram : (n_markers, n_controls, n_controls) float64
        Per-marker blocks ``ω_m A_mᵀA_m``; a visibility pattern's Gram is the sum over its markers.
    rank_tol : float
        Frames whose visible Gram has a column-normalized Cholesky pivot² below this are flagged.
    """

    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    l2: float
    l1: float
    marker_confidence: np.ndarray
    gram: np.ndarray
    rank_tol: float

    @property
    def n_markers(self) -> int:
        return self.gram.shape[0]

    @property
    def n_controls(self) -> int:
        return self.A.shape[1]


@dataclass(frozen=True, eq=False)
class Solution:
    """A solve's result.

    Attributes
    ----------
    w : (n_frames, n_controls) float64
        The weights, inside ``[lo, hi]`` exactly.
    iterations : int
        Active-set steps: per-frame mode, the most any frame took (each is one solve of its
        free block); whole-take mode, the number of banded factorizations.
    kkt : float
        Largest relative KKT residual over the frames (see the module docstring).
    kkt_frames : (n_frames,) float64
        Relative KKT residual per frame.
    flagged : (n_frames,) bool
        Frames whose visible markers do not determine every control (rank-deficient visible
        Gram, including frames with no visible marker). Per-frame mode gives them the regularized
        bounded solution (the smallest-norm one when ``l2 = 0``); whole-take mode fills them from
        the temporal terms.
    n_visible : (n_frames,) int64
        Visible markers per frame.
    mu1, mu2 : float
        Temporal weights used (0 in per-frame mode).
    objective : float
        The objective of the module docstring at ``w``.
    """

    w: np.ndarray
    iterations: int
    kkt: float
    kkt_frames: np.ndarray
    flagged: np.ndarray
    n_visible: np.ndarray
    mu1: float
    mu2: float
    objective: float


# -- validation ----------------------------------------------------------------------------------
def _nonneg(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise SolveError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(value) or value < 0:
        raise SolveError(f"{name} must be finite and >= 0, got {value}")
    return value


def _bounds(lo, hi, K):
    out = []
    for name, v, default in (("lo", lo, 0.0), ("hi", hi, 1.0)):
        v = np.asarray(default if v is None else v, dtype=np.float64)
        if v.ndim > 1 or (v.ndim == 1 and v.shape != (K,)):
            raise SolveError(f"{name} must be a scalar or ({K},) for {K} controls, got shape {v.shape}")
        v = np.broadcast_to(v, (K,)).copy()
        if np.isnan(v).any():
            raise SolveError(f"{name} contains NaN")
        out.append(v)
    lo, hi = out
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        raise SolveError(f"lo must be < hi for every control; control {bad[0]} has lo={lo[bad[0]]}, hi={hi[bad[0]]}")
    return lo, hi


def precompute(A, lo=None, hi=None, *, l2: float = 0.0, l1: float = 0.0, marker_confidence=None,
               rank_tol: float = 1e-13) -> SolverData:
    """Check the basis and bounds and form the per-marker Gram blocks once.

    Parameters
    ----------
    A : (3·n_markers, n_controls) array_like
        Basis, marker-major rows.
    lo, hi : float or (n_controls,) array_like, optional
        Bounds, default ``[0, 1]`` (the rig ranges: ``rig.ranges[:, 0]``, ``rig.ranges[:, 1]``).
    l2, l1 : float
        Ridge and linear (L1) weights, ``>= 0``.
    marker_confidence : (n_markers,) array_like, optional
        Non-negative confidence per marker (squared-residual weight).
    rank_tol : float
        Rank test of :attr:`Solution.flagged`: a squared sine below it, between a control's visible
        column and the span of the preceding ones, counts as dependent (about cond 3e6).

    Returns
    -------
    SolverData
    """
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] % 3 or A.shape[0] == 0 or A.shape[1] == 0:
        raise SolveError(f"A must be (3·n_markers, n_controls) with both > 0, got shape {A.shape}")
    if not np.isfinite(A).all():
        raise SolveError("A contains NaN or infinite values")
    m, K = A.shape[0] // 3, A.shape[1]
    lo, hi = _bounds(lo, hi, K)
    l2, l1 = _nonneg("l2", l2), _nonneg("l1", l1)
    omega = np.ones(m) if marker_confidence is None else np.asarray(marker_confidence, dtype=np.float64)
    if omega.shape != (m,):
        raise SolveError(f"marker_confidence must be ({m},) for {m} markers, got shape {omega.shape}")
    if not np.isfinite(omega).all() or (omega < 0).any():
        raise SolveError("marker_confidence must be finite and >= 0")
    Am = A.reshape(m, 3, K)
    gram = np.einsum("m,mik,mil->mkl", omega, Am, Am)
    return SolverData(A, lo, hi, l2, l1, omega, gram, _nonneg("rank_tol", rank_tol))


def _targets(data: SolverData, Y):
    """Checked ``Y`` → visibility (n_frames, n_markers) and zero-filled (n_frames, 3·n_markers)."""
    Y = np.asarray(Y, dtype=np.float64)
    m = data.n_markers
    if Y.ndim == 3 and Y.shape[1:] == (m, 3):
        Y = Y.reshape(len(Y), 3 * m)
    if Y.ndim != 2 or Y.shape[1] != 3 * m or len(Y) == 0:
        raise SolveError(f"Y must be (n_frames, {3 * m}) or (n_frames, {m}, 3) with n_frames > 0 "
                         f"for {m} markers, got shape {Y.shape}")
    if np.isinf(Y).any():
        raise SolveError("Y contains infinite values (use NaN for unseen markers)")
    nan = np.isnan(Y)
    count = nan.reshape(len(Y), m, 3).sum(axis=2, dtype=np.int8)
    if ((count == 1) | (count == 2)).any():
        t, k = np.argwhere((count == 1) | (count == 2))[0]
        raise SolveError(f"Y frame {t} marker {k} is partly NaN: a marker is seen or not as a whole")
    return count == 0, np.where(nan, 0.0, Y)


def _check_w0(w0, shape):
    if w0 is None:
        return None
    w0 = np.asarray(w0, dtype=np.float64)
    if w0.shape != shape or not np.isfinite(w0).all():
        raise SolveError(f"w0 must be finite with shape {shape}, got shape {w0.shape}")
    return w0


@dataclass(frozen=True, eq=False)
class _Frames:
    vis: np.ndarray          # (T, m) bool
    Y0: np.ndarray           # (T, 3m) zero-filled targets
    c: np.ndarray            # (T, K) AᵀΩy − λ1/2
    inv: np.ndarray          # (T,) pattern of each frame
    H: np.ndarray            # (P, K, K) pattern Gram + λ2 I
    flagged_p: np.ndarray    # (P,) rank-deficient patterns


def _frames(data: SolverData, Y) -> _Frames:
    vis, Y0 = _targets(data, Y)
    K = data.n_controls
    packed = np.packbits(vis, axis=1)
    _, first, inv = np.unique(packed.view(np.dtype((np.void, packed.shape[1]))).ravel(),
                              return_index=True, return_inverse=True)
    patterns = vis[first]
    Cd = (patterns.astype(np.float64) @ data.gram.reshape(data.n_markers, K * K)).reshape(-1, K, K)
    WA = data.A * np.repeat(data.marker_confidence, 3)[:, None]
    c = Y0 @ WA - 0.5 * data.l1
    flagged = _rank_deficient(Cd, data.rank_tol)
    np.einsum("pii->pi", Cd)[...] += data.l2
    return _Frames(vis, Y0, c, inv.ravel(), Cd, flagged)


def _rank_deficient(Cd, tol):
    """(P,) bool: the Gram does not determine every control (see ``rank_tol``).

    A Cholesky pivot² over its diagonal entry is the squared sine between that control's column
    and the span of the ones before it, whatever the columns' scales."""
    P, K, _ = Cd.shape
    dg = np.einsum("pii->pi", Cd)
    scale = np.max(dg, axis=1, keepdims=True)
    seen = dg > 1e-14 * np.maximum(scale, np.finfo(float).tiny)
    shift = np.where(seen, 0.01 * tol * dg, np.maximum(scale, 1.0))
    worst = np.zeros(P)
    step = max(1, (1 << 19) // (K * K))     # chunks of ~4 MB stay in cache
    for a in range(0, P, step):
        N = Cd[a:a + step].copy()
        np.einsum("pii->pi", N)[...] += shift[a:a + step]
        try:
            piv = np.einsum("pii->pi", np.linalg.cholesky(N)) ** 2 / np.where(seen[a:a + step], dg[a:a + step], 1.0)
            worst[a:a + step] = piv.min(axis=1)
        except np.linalg.LinAlgError:   # not positive definite even so: certainly deficient
            worst[a:a + step] = 0.0
    return ~seen.all(axis=1) | (worst < tol)


def _code(w, lo, hi):
    """(n, K) int8 working set of the bounds ``w`` sits on."""
    return np.where(w <= lo, -1, np.where(w >= hi, 1, 0)).astype(np.int8)


def _yy(data, fr):
    return float(np.einsum("tj,tj,j->", fr.Y0, fr.Y0, np.repeat(data.marker_confidence, 3)))


# -- residuals -----------------------------------------------------------------------------------
def _kkt(system, w, lo, hi, per_frame):
    Qw = system.matvec(w)
    res = scaled_residual(system, w, Qw - system.c, lo, hi).max(axis=1)
    mag = np.maximum(np.abs(system.c).max(axis=1), np.abs(Qw).max(axis=1))
    scale = mag if per_frame else np.full_like(mag, mag.max())
    return np.where(scale > 0, res / np.where(scale > 0, scale, 1.0), res), Qw


def kkt_residual(data: SolverData, Y, w, *, mu1: float = 0.0, mu2: float = 0.0) -> np.ndarray:
    """(n_frames,) relative KKT residual of any ``w (n_frames, n_controls)`` (e.g. another solver's),
    as defined in the module docstring; ``w`` is clipped to the bounds first."""
    fr = _frames(data, Y)
    w = _check_w0(w, fr.c.shape)
    system = TakeSystem(fr.H, fr.inv, fr.c, temporal_diagonals(len(w), _nonneg("mu1", mu1), _nonneg("mu2", mu2)))
    return _kkt(system, np.clip(w, data.lo, data.hi), data.lo, data.hi, per_frame=(mu1 == 0 and mu2 == 0))[0]
