"""Dominance functions of the DAM, the sparse frame–phone structure they share, and the
normalized concatenation of animemes (:mod:`dam.model.animeme`) they weight.

Pinned formulas (DESIGN.md section 4), for phone occurrence ``j`` with start ``s_j``, duration
``d_j``, local time ``t_j = (t - s_j)/d_j`` and control ``k``:

- animeme ``A(u) = Σ_m a_m u^m`` with ``u`` clamped to ``[-U, 1 + U]``;
- dominance ``D_{j,k}(t) = exp(-|t_j - c|^e / (σ_{p_j,k}² + ε))``, times a magnitude ``α_{p_j,k}``
  where given (``log_magnitude``, Cohen–Massaro's α; 1 in DESIGN.md). Beyond DESIGN.md, as
  Cohen–Massaro's: the width may differ before and after the centre (``sigma_after``:
  anticipation and carry-over), and the distance may be measured partly in seconds,
  ``|t_j − c| (d_j / d_0)^b`` (``timebase`` ``b``, :func:`time_scale`; 0 in DESIGN.md);
- normalized concatenation ``C*_k(t) = Σ_j D_{j,k} A_{j,k}(t_j) / (Σ_j D_{j,k} + δ)``.

A frame sees the phones whose dominance there is at least ``cutoff`` (1e-6), plus the phone it
lies in and that phone's two neighbours (so the sums are never empty); of those it keeps the ones
within ``cutoff`` of its strongest phone, which drop out of the normalized sum anyway. The sums
are sparse, and each truncation changes a normalized weight by at most ``cutoff``.

The normalization is computed relative to the frame's largest dominance (``δ`` is scaled by it):
this equals the pinned formula to a relative ``δ/ΣD`` wherever the dominances are representable,
and where every dominance underflows (a long phone with a small σ, far from its centre) the frame
keeps the animeme of its most dominant phone instead of the ``0/δ`` of the literal formula.

Everything here is numpy, with the compiled synthesis loop (numba) imported lazily by
:func:`concatenation`, so importing it stays light. The training's linear algebra on these
structures (the E-step's design matrix, the σ Jacobian) is :mod:`dam.model.design`.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import log

import numpy as np

from dam.checks import frame_phones
from dam.model.animeme import CLAMP

__all__ = ["CUTOFF", "EPS", "DELTA", "CENTRE", "EXPONENT", "TIME_UNIT", "time_scale", "reach_radius",
           "phone_extents", "Pattern", "frame_pattern", "nearby", "normalize", "Dominance", "log_dominance",
           "dominance", "animeme_values", "concatenate", "concatenation"]

CUTOFF = 1e-6     # dominance below which a phone is ignored at a frame
EPS = 1e-4        # ε: keeps the dominance finite for σ -> 0
DELTA = 1e-12     # δ: keeps the normalization finite
CENTRE = 0.5      # c: dominance peaks at the middle of the phone
EXPONENT = 2.0    # e: Gaussian fall-off
TIME_UNIT = 0.1   # d_0, s: a typical phone's duration, the unit of a dominance measured in seconds


def reach_radius(sigma, *, eps: float = EPS, exponent: float = EXPONENT, cutoff: float = CUTOFF,
                 log_magnitude=0.0) -> np.ndarray:
    """Local-time radius ``r`` with ``D >= cutoff`` exactly where ``|t_j - c| <= r``.

    ``α exp(-r^e / (σ² + ε)) = cutoff``  ->  ``r = ((log α - log(cutoff)) (σ² + ε))^(1/e)``.
    """
    sigma = np.asarray(sigma, dtype=np.float64)
    base = np.maximum(np.asarray(log_magnitude, dtype=np.float64) - log(cutoff), 0.0)
    return (base * (sigma * sigma + eps)) ** (1.0 / exponent)


def time_scale(durations, timebase: float = 0.0) -> np.ndarray:
    """(n_phones,) ``(d_j / d_0)^b``: the dominance's distance is ``|t_j − c|`` times this.

    ``timebase`` ``b = 0`` measures the fall-off in the phone's own duration (the paper's local
    time), ``b = 1`` in seconds (units of ``d_0`` = :data:`TIME_UNIT`), as Cohen–Massaro's does: a
    boundary misplaced by an aligner then moves a short phone's reach no more than a long one's.
    """
    d = np.asarray(durations, dtype=np.float64)
    return np.ones_like(d) if not timebase else (d / TIME_UNIT) ** timebase


def phone_extents(starts, durations, radius, *, radius_after=None, centre: float = CENTRE, first=None,
                  lo_edge=None, hi_edge=None):
    """Time interval ``[lo_j, hi_j]`` over which each phone is seen.

    A phone is seen where its dominance reaches the cut-off (``|t_j - c| <= r_j``) and, always,
    on its own interval and those of its two neighbours, so that every frame sees the phone it
    lies in and the phones on either side. The first phone of a sequence is also seen back to the
    sequence's start and its last one on to the sequence's end; no phone is seen outside its
    sequence, so stacked sequences never mix.

    Parameters
    ----------
    starts, durations : (n_phones,) s_j, d_j in seconds, sorted and contiguous within a sequence
    radius : (n_phones,) local-time radius r_j (:func:`reach_radius`)
    radius_after : (n_phones,), optional
        A different radius after the centre (``radius`` then applies before it).
    centre : float
    first : (n_phones,) bool, optional
        Marks the first phone of each sequence when several are stacked (default: phone 0 only).
    lo_edge, hi_edge : (n_sequences,) float, optional
        Start and end time of each sequence (default: unbounded).

    Returns
    -------
    lo, hi : (n_phones,) float64
    """
    s = np.asarray(starts, dtype=np.float64)
    d = np.asarray(durations, dtype=np.float64)
    r = np.asarray(radius, dtype=np.float64)
    r_after = r if radius_after is None else np.asarray(radius_after, dtype=np.float64)
    n = len(s)
    first = np.zeros(n, bool) if first is None else np.asarray(first, bool).copy()
    first[0] = True
    last = np.r_[first[1:], True]
    n_seq = int(first.sum())
    seq = np.cumsum(first) - 1
    seq_lo = np.full(n_seq, -np.inf) if lo_edge is None else np.asarray(lo_edge, dtype=np.float64)
    seq_hi = np.full(n_seq, np.inf) if hi_edge is None else np.asarray(hi_edge, dtype=np.float64)
    # own interval, extended to the sequence's edges at its ends
    own_lo = np.where(first, seq_lo[seq], s)
    own_hi = np.where(last, seq_hi[seq], np.r_[s[1:], np.inf])
    # ... and the neighbours' intervals, within the sequence
    prev_lo = np.where(first, own_lo, np.r_[-np.inf, own_lo[:-1]])
    next_hi = np.where(last, own_hi, np.r_[own_hi[1:], np.inf])
    lo = np.maximum(np.minimum(s + (centre - r) * d, prev_lo), seq_lo[seq])
    hi = np.minimum(np.maximum(s + (centre + r_after) * d, next_hi), seq_hi[seq])
    return lo, hi


@dataclass(frozen=True)
class Pattern:
    """Which phones each frame sees, row-major (frame by frame), like CSR.

    Frame ``i`` sees phones ``cols[indptr[i]:indptr[i+1]]`` (increasing), always at least one.

    Attributes
    ----------
    rows, cols : (nnz,) int64
    indptr : (n_frames + 1,) int64
    """

    rows: np.ndarray
    cols: np.ndarray
    indptr: np.ndarray

    @property
    def n_frames(self) -> int:
        return len(self.indptr) - 1

    @property
    def nnz(self) -> int:
        return len(self.cols)

    def subset(self, keep) -> "Pattern":
        """The entries where ``keep (nnz,)`` is true (every frame must keep one)."""
        rows = self.rows[keep]
        indptr = np.zeros_like(self.indptr)
        np.cumsum(np.bincount(rows, minlength=self.n_frames), out=indptr[1:])
        return Pattern(rows, self.cols[keep], indptr)


def frame_pattern(times, lo, hi) -> Pattern:
    """Row-major pattern of the frames ``times`` against phone extents ``[lo_j, hi_j]``.

    Frame ``i`` sees exactly the phones whose extent contains ``t_i``, in increasing order.

    Parameters
    ----------
    times : (n_frames,) sorted seconds
    lo, hi : (n_phones,) from :func:`phone_extents`

    Returns
    -------
    Pattern
    """
    from dam.model._kernels import frame_major

    t = np.asarray(times, dtype=np.float64)
    f0 = np.searchsorted(t, lo, side="left")
    f1 = np.maximum(np.searchsorted(t, hi, side="right"), f0)
    rows, cols, indptr = frame_major(f0, f1, len(t))
    counts = np.diff(indptr)
    if len(t) and counts.min() < 1:
        i = int(np.argmin(counts))
        raise ValueError(f"frame at {t[i]:.4f}s sees no phone (extents do not cover it)")
    return Pattern(rows, cols, indptr)


def nearby(pattern: Pattern, times, starts) -> np.ndarray:
    """(nnz,) bool: the entry's phone is the one its frame lies in, or a neighbour of it.

    These phones are seen whatever their dominance; the others only at or above the cut-off.
    """
    cols, indptr = pattern.cols, pattern.indptr
    own = np.clip(np.searchsorted(starts, times, side="right") - 1, cols[indptr[:-1]], cols[indptr[1:] - 1])
    return np.abs(cols - own[pattern.rows]) <= 1


def normalize(logD, pattern: Pattern, delta: float = DELTA, top=None) -> np.ndarray:
    """(n, nnz) ``D / (Σ_row D + δ·max_row D)`` from log-dominances (n, nnz) (``-inf`` = not seen).

    Relative to each frame's largest dominance ``top`` (n, n_frames), so it never divides
    underflowed zeros. Controls come first so that each frame's entries are contiguous.
    """
    starts_of_rows = pattern.indptr[:-1]
    if top is None:
        top = np.maximum.reduceat(logD, starts_of_rows, axis=1)
    w = np.exp(logD - top[:, pattern.rows])
    w /= (np.add.reduceat(w, starts_of_rows, axis=1) + delta)[:, pattern.rows]
    return w


@dataclass(frozen=True)
class Dominance:
    """Normalized dominances on a pattern, and what their derivatives need.

    Attributes
    ----------
    pattern : Pattern
    normalized : (n_controls, nnz) ``D̃_{ij,k} = D_{ij,k} / (Σ_j D_{ij,k} + δ)`` (scaled as the module says)
    u : (nnz,) local time ``t_ij = (t_i - s_j) / d_j`` (not clamped)
    dist : (nnz,) ``|t_ij - c|^e`` (times the phone's :func:`time_scale` to the ``e``)
    after : (nnz,) bool, the entry lies after its phone's centre (where the width after the centre
        applies), or None: one width on both sides
    """

    pattern: Pattern
    normalized: np.ndarray
    u: np.ndarray
    dist: np.ndarray
    after: np.ndarray | None = None


def _extents(starts, durations, sigma, *, eps, centre, exponent, cutoff, first=None, lo_edge=None, hi_edge=None,
             log_magnitude=None, timebase=0.0, sigma_after=None):
    """:func:`phone_extents` of phones whose widths (and magnitudes) are ``sigma`` (``log_magnitude``)
    per occurrence: each reaches as far as its widest control."""
    lm = 0.0 if log_magnitude is None else log_magnitude
    scale = time_scale(durations, timebase)
    r = np.max(reach_radius(sigma, eps=eps, exponent=exponent, cutoff=cutoff, log_magnitude=lm), axis=1) / scale
    r_after = None if sigma_after is None else np.max(
        reach_radius(sigma_after, eps=eps, exponent=exponent, cutoff=cutoff, log_magnitude=lm), axis=1) / scale
    return phone_extents(starts, durations, r, radius_after=r_after, centre=centre, first=first, lo_edge=lo_edge,
                         hi_edge=hi_edge)


def _seen(times, starts, durations, sigma, *, eps, centre, exponent, cutoff, first, lo_edge, hi_edge,
          log_magnitude=None, timebase=0.0, sigma_after=None):
    """The index work shared by every control: pattern, ``u``, ``|u − c|^e``, the nearby flags and
    which entries lie after their phone's centre (None without ``sigma_after``)."""
    t = np.asarray(times, dtype=np.float64)
    s = np.asarray(starts, dtype=np.float64)
    d = np.asarray(durations, dtype=np.float64)
    scale = time_scale(d, timebase)
    pattern = frame_pattern(t, *_extents(s, d, sigma, eps=eps, centre=centre, exponent=exponent, cutoff=cutoff,
                                         first=first, lo_edge=lo_edge, hi_edge=hi_edge,
                                         log_magnitude=log_magnitude, timebase=timebase, sigma_after=sigma_after))
    u = (t[pattern.rows] - s[pattern.cols]) / d[pattern.cols]
    x = np.abs(u - centre)
    if timebase:
        x *= scale[pattern.cols]
    after = None if sigma_after is None else u > centre
    dist = x * x if exponent == 2.0 else x if exponent == 1.0 else x ** exponent
    return pattern, u, dist, nearby(pattern, t, s), after


def _sided(table_before, table_after, cols, after, n: int):
    """A width table over both sides of each phone, ``(before; after)`` stacked on the phone axis
    (axis 0 of ``(n, ...)`` tables), and each entry's row in it (``cols`` or ``cols + n`` after the centre)."""
    if after is None:
        return table_before, cols
    return np.concatenate([table_before, table_after]), cols + n * after


def _log_values(inv_t, width_rows, cols, rows, indptr, dist, near, cutoff: float, dtype, log_magnitude=None):
    """(n_controls, nnz) log-dominances relative to each frame's strongest phone, and that strongest
    (n_controls, n_frames); ``inv_t`` per width row (``width_rows`` of each entry: its phone, or its
    phone's side, :func:`_sided`), ``log_magnitude`` per phone. Entries not seen are ``-inf``: those below the cut-off and not nearby,
    and those below the cut-off relative to the strongest (they change the normalized weights by
    less than the cut-off; the synthesis kernel drops them alike).
    """
    lc = dtype(log(cutoff))
    logD = np.take(inv_t, width_rows, axis=1)
    logD *= -dist.astype(dtype)
    if log_magnitude is not None:        # (n_controls, n_phones) log α
        logD += np.take(log_magnitude.astype(dtype), cols, axis=1)
    unseen = logD < lc
    unseen &= ~near
    logD -= unseen * dtype(1e30)          # arithmetic, not a masked assignment: one fast pass
    top = np.maximum.reduceat(logD, indptr[:-1], axis=1)
    logD -= top[:, rows]
    logD[logD < lc] = -np.inf
    return logD, top


def log_dominance(times, starts, durations, sigma, *, eps: float = EPS, centre: float = CENTRE,
                  exponent: float = EXPONENT, cutoff: float = CUTOFF, first=None, lo_edge=None, hi_edge=None,
                  dtype=np.float64, log_magnitude=None, timebase: float = 0.0, sigma_after=None):
    """Log-dominances of the phones each frame sees (the module docstring says which).

    Parameters as :func:`dominance`. Returns ``(pattern, logD (n_controls, nnz), u (nnz,),
    dist (nnz,), after (nnz,) or None)`` (``after`` as :class:`Dominance`'s): ``logD`` is relative to each frame's strongest phone (so at most 0, and
    ``-inf`` marks a phone not seen in one control); frames' entries seen in no control are dropped.
    """
    sigma = np.asarray(sigma, dtype=np.float64)
    sa = None if sigma_after is None else np.asarray(sigma_after, dtype=np.float64)
    pattern, u, dist, near, after = _seen(times, starts, durations, sigma, eps=eps, centre=centre,
                                          exponent=exponent, cutoff=cutoff, first=first, lo_edge=lo_edge,
                                          hi_edge=hi_edge, log_magnitude=log_magnitude, timebase=timebase,
                                          sigma_after=sa)
    widths, rows_of = _sided(sigma, sa, pattern.cols, after, len(sigma))
    inv_t = np.ascontiguousarray((1.0 / (widths * widths + eps)).T, dtype=dtype)
    lm = None if log_magnitude is None else np.ascontiguousarray(np.asarray(log_magnitude, dtype=np.float64).T)
    logD, _ = _log_values(inv_t, rows_of, pattern.cols, pattern.rows, pattern.indptr, dist, near, cutoff, dtype, lm)
    keep = np.isfinite(logD).any(axis=0)
    if not keep.all():
        pattern, logD, u, dist = pattern.subset(keep), logD[:, keep], u[keep], dist[keep]
        after = None if after is None else after[keep]
    return pattern, logD, u, dist, after


def dominance(times, starts, durations, sigma, *, eps: float = EPS, delta: float = DELTA, centre: float = CENTRE,
              exponent: float = EXPONENT, cutoff: float = CUTOFF, first=None, lo_edge=None, hi_edge=None,
              dtype=np.float64, log_magnitude=None, timebase: float = 0.0, sigma_after=None) -> Dominance:
    """Normalized dominances of phones over frames.

    Parameters
    ----------
    times : (n_frames,) sorted seconds
    starts, durations : (n_phones,) s_j, d_j
    sigma : (n_phones, n_controls) σ of each occurrence's phone, per control
    log_magnitude : (n_phones, n_controls), optional
        ``log α`` of each occurrence's phone, per control (default 0: α = 1)
    timebase : float in [0, 1]
        Whether the fall-off is measured in the phone's duration (0) or in seconds (1), :func:`time_scale`.
    sigma_after : (n_phones, n_controls), optional
        The widths after each phone's centre (carry-over), ``sigma`` then the ones before it
        (anticipation); default: ``sigma`` on both sides.
    eps, delta, centre, exponent, cutoff : float
        ε, δ, c, e and the cut-off of the module's formulas.
    first, lo_edge, hi_edge
        Stacked sequences, as in :func:`phone_extents`.
    dtype : float type of the weights

    Returns
    -------
    Dominance
    """
    pattern, logD, u, dist, after = log_dominance(
        times, starts, durations, sigma, eps=eps, centre=centre, exponent=exponent, cutoff=cutoff, first=first,
        lo_edge=lo_edge, hi_edge=hi_edge, dtype=dtype, log_magnitude=log_magnitude, timebase=timebase,
        sigma_after=sigma_after)
    return Dominance(pattern, normalize(logD, pattern, delta, np.zeros((len(logD), pattern.n_frames), dtype)),
                     u, dist, after)


def concatenation(times, starts, durations, sigma, coef, *, labels=None, units=None, eps: float = EPS,
                  delta: float = DELTA, centre: float = CENTRE, exponent: float = EXPONENT, cutoff: float = CUTOFF,
                  clamp: float = CLAMP, log_magnitude=None, timebase: float = 0.0, sigma_after=None) -> np.ndarray:
    """``C*(t)`` of one sequence in one fused pass (synthesis): the sparse evaluation of
    :func:`dam.model.dense.concatenate_dense`, compiled (:func:`dam.model._kernels.concatenate_frames`).
    Each frame finds the phones it sees as it goes, so no array with an entry per frame and phone
    is made (no :class:`Pattern`: 0.82 of the time it took with one, benchmarks/RESULTS.md).

    Parameters
    ----------
    times : (n_frames,) increasing
    starts, durations : (n_phones,), starts increasing
    sigma : (n_labels, n_controls) widths, row ``labels[j]`` for occurrence ``j``
    coef : (n_units, n_controls, M+1) animemes, row ``units[j]`` for occurrence ``j``
    labels, units : (n_phones,) int, optional
        Default: one row of ``sigma`` and ``coef`` per occurrence. Small tables keep the gathers in cache.
    log_magnitude : (n_labels, n_controls), optional
        ``log α``, rows as ``sigma``'s (default 0).
    timebase, sigma_after
        As in :func:`dominance` (``sigma_after`` with rows as ``sigma``'s).

    Returns
    -------
    (n_frames, n_controls) float64
    """
    from dam.model._kernels import concatenate_frames

    sigma = np.asarray(sigma, dtype=np.float64)
    coef = np.asarray(coef, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    s, d = np.asarray(starts, dtype=np.float64), np.asarray(durations, dtype=np.float64)
    labels = np.arange(len(s)) if labels is None else np.asarray(labels, dtype=np.int64)
    units = np.arange(len(s)) if units is None else np.asarray(units, dtype=np.int64)
    lm = np.zeros_like(sigma) if log_magnitude is None else np.asarray(log_magnitude, dtype=np.float64)
    sa = None if sigma_after is None else np.asarray(sigma_after, dtype=np.float64)
    if (np.diff(s) < 0).any():
        raise ValueError("concatenation: starts must be increasing")
    lo, hi = _extents(s, d, sigma[labels], eps=eps, centre=centre, exponent=exponent, cutoff=cutoff,
                      log_magnitude=lm[labels], timebase=timebase, sigma_after=None if sa is None else sa[labels])
    # the phones that may reach t_i: from the first whose extents so far reach it, to the last
    # whose extents from there on start at or before it
    first = np.searchsorted(np.maximum.accumulate(hi), t, side="left")
    stop = np.searchsorted(np.minimum.accumulate(lo[::-1])[::-1], t, side="right")
    widths = np.concatenate([sigma, sigma if sa is None else sa])     # before each centre, then after it
    return concatenate_frames(t, first, stop, frame_phones(t, s), s, d, time_scale(d, timebase), lo, hi, labels, units,
                              1.0 / (widths * widths + eps), np.ascontiguousarray(lm),
                              np.ascontiguousarray(coef.transpose(0, 2, 1)), float(centre), float(exponent),
                              float(clamp), log(cutoff), float(delta))


def _horner(u, coef, cols, clamp: float, dtype) -> np.ndarray:
    """(n_controls, nnz) animemes of the phones ``cols`` at local times ``u``, coef (n_phones, n_controls, M+1)."""
    per_degree = np.ascontiguousarray(np.asarray(coef, dtype=np.float64).transpose(2, 1, 0), dtype=dtype)
    return _horner_per_degree(u, per_degree, cols, clamp, dtype)


def _horner_per_degree(u, per_degree, cols, clamp: float, dtype) -> np.ndarray:
    """As :func:`_horner` with the coefficients as (M+1, n_controls, n_phones)."""
    uc = np.clip(u, -clamp, 1.0 + clamp).astype(dtype)
    out = np.take(per_degree[-1], cols, axis=1)
    for m in range(len(per_degree) - 2, -1, -1):  # one degree at a time
        out *= uc
        out += np.take(per_degree[m], cols, axis=1)
    return out


def animeme_values(dom: Dominance, coef, *, clamp: float = CLAMP) -> np.ndarray:
    """(n_controls, nnz) ``A_{ij,k}``: each seen phone's animeme at the frame's local time.

    Parameters
    ----------
    dom : Dominance
    coef : (n_phones, n_controls, M+1) coefficients of each occurrence's animeme (its phone and mode)
    """
    return _horner(dom.u, coef, dom.pattern.cols, clamp, dom.normalized.dtype)


def concatenate(dom: Dominance, values) -> np.ndarray:
    """``C*_k(t_i) = Σ_j D̃_{ij,k} A_{ij,k}``: (n_frames, n_controls) from the per-entry animeme values
    (n_controls, nnz)."""
    return np.add.reduceat(dom.normalized * values, dom.pattern.indptr[:-1], axis=1).T.astype(np.float64)
