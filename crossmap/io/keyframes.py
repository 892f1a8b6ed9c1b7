"""Keyframe reduction: few samples whose linear interpolation reproduces a curve within a tolerance.

A dense curve sampled every frame becomes a few keys for a DCC or a viewer: sample ``k`` may be
dropped when the straight line between the kept keys around it passes within ``tol`` of it.
:func:`reduce_keyframes` keeps the first sample, then repeatedly the farthest sample that a straight
segment from the last kept one can reach while passing within ``tol`` of every sample between.

Whether a segment ``i -> j`` fits is an interval test: its slope must lie inside the
intersection of the slope intervals ``[(y_k - y_i - tol) / (t_k - t_i), (y_k - y_i + tol) / (t_k - t_i)]``
of the samples ``i < k < j`` (the "cone" from ``i``). A running max/min over ``k`` tests every
``j`` at once, and the cone only shrinks, so the search from ``i`` stops where the cone empties:
the work is linear in the samples. Several curves given as columns share one keyframe set (glTF's
single sampler animates every morph target at the same times): a segment must fit every column.

Farthest-reach is not always the minimum (a nearer key can start a longer next segment; the
tests show a 5-sample case). A breadth-first search over all fitting segments finds the minimum,
but its cost is the square of the length of a flat stretch (a control unused for minutes: 40 s
for a 10-minute take of 16 controls), for 0.5-3.5 % fewer keys on the virtual actor's curves.
"""

from __future__ import annotations

import numpy as np

from crossmap.errors import CrossmapError

__all__ = ["reduce_keyframes", "check_tolerance"]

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


def _farthest(t: np.ndarray, Y: np.ndarray, i: int, tol: float) -> int:
    """The farthest ``j > i`` whose segment ``i -> j`` passes within ``tol`` of every sample between.

    The window of offsets doubles while the cone is still open at its end, so the work is
    proportional to how far the cone reaches.
    """
    n = len(t)
    width = 16
    while True:
        width = min(width, n - 1 - i)
        idx = np.arange(i + 1, i + width + 1)
        dt = (t[idx] - t[i])[:, None]                                        # (W, 1)
        dy = Y[idx] - Y[i]                                                   # (W, m)
        lo = np.maximum.accumulate((dy - tol) / dt, axis=0)                  # cone including offset d
        hi = np.minimum.accumulate((dy + tol) / dt, axis=0)
        slope = dy / dt
        # the segment to offset d must fit the cone of the samples strictly between
        fits = np.ones(width, dtype=bool)
        fits[1:] = ((lo[:-1] <= slope[1:]) & (slope[1:] <= hi[:-1])).all(axis=1)
        if i + width == n - 1 or not (lo[-1] <= hi[-1]).all():
            return i + 1 + int(np.flatnonzero(fits)[-1])
        width *= 2


def reduce_keyframes(t, Y, tol: float) -> np.ndarray:
    """Indices of samples whose linear interpolation is within ``tol`` of every sample.

    Parameters
    ----------
    t : (n,) float, strictly increasing
        Sample times (any unit: frames or seconds give the same keys).
    Y : (n,) or (n, m) float
        One curve, or ``m`` curves that share one keyframe set (every column must be reproduced).
    tol : float >= 0
        Largest allowed ``|interp(t_k) - Y[k]|`` at a dropped sample, in the curve's units.

    Returns
    -------
    keep : (n_keys,) int64, increasing, with ``keep[0] == 0`` and ``keep[-1] == n - 1``
        Each key is the farthest sample the segment from the previous key can reach; a
        piecewise-linear curve comes back as its corners.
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
    Y = Y[:, (Y != Y[:1]).any(axis=0)]  # a constant curve never constrains a segment
    if n <= 2 or Y.shape[1] == 0:
        return np.unique([0, n - 1]).astype(np.int64)
    tol *= 1 - _ROUNDING
    keep = [0]
    while keep[-1] < n - 1:
        keep.append(_farthest(t, Y, keep[-1], tol))
    return np.array(keep, dtype=np.int64)
