"""Bilabial closure: the lips meet in every /b m p/, however the phones were timed.

Least squares under timing error blurs: when the training phones come from an aligner (boundaries
off by about 25 ms, an audio-visual offset per take), a bilabial's frames mix closed lips with
the open ones around them, and the curve that fits them best in the mean never closes. On the
virtual actor through the measurement channel (``dam corpus --channel``, 40 takes at 30 fps) the
DAM then closed 62% of the test bilabials (97% trained on the true curves and phones)
(benchmarks/RESULTS.md). A missing closure is the lip-sync error viewers see first, so the DAM
learns, per bilabial phone, what closed looks like on these curves and makes every occurrence
reach it.

- **Learned** (:func:`closure_keys`): the *axis* of a bilabial is the direction, in units of each
  control's spread, from the mean frame of the training curves to the mean of the bilabial's
  frames; in each occurrence the frame farthest along it within ``search`` seconds of the phone
  is the closure, wherever the aligner put the phone; the *key* is the mean of those frames, and
  the *hold* the phone's median training duration. The axis is scaled so that a frame's *score*
  ``axis · (x − key)`` is 0 at the key and −1 at the mean frame.
- **Applied** (:func:`close_lips`): an occurrence none of whose frames in its *hold window*,
  ``max(d_j, hold) / 2`` each side of its middle, scores 0 (as closed as the key) takes the key
  over that window; an occurrence that closes already is left alone. A looser bar (the score
  that 90% or 50% of the training closures reach) kept most blurred closures open
  (benchmarks/RESULTS.md, "Bilabial closure"). No rig is needed: the key is in the model's
  controls.
"""

from __future__ import annotations

import numpy as np

from dam.phones.arpabet import BILABIALS

__all__ = ["SEARCH", "closure_keys", "close_lips"]

#: Seconds around an occurrence in which its closure is looked for: twice the measurement
#: channel's 25 ms mean absolute boundary error, so an aligner's typical error still finds it.
SEARCH = 0.05


def closure_keys(stack, *, search: float = SEARCH):
    """Closure key, axis and hold of every bilabial of the training takes.

    Parameters
    ----------
    stack : dam.model.stack.Stack
        The training takes (NaN gaps are skipped).
    search : float
        Seconds before and after each occurrence searched for its closure.

    Returns
    -------
    key : (n_phones, n_controls) float64, NaN rows for the phones without one
    axis : (n_phones, n_controls) float64, 0 rows for them
    hold : (n_phones,) seconds, 0 for them
    """
    X = stack.values
    P, K = len(stack.phones), X.shape[1]
    key, axis, hold = np.full((P, K), np.nan), np.zeros((P, K)), np.zeros(P)
    observed = np.isfinite(X).all(axis=1)
    mean = X[observed].mean(axis=0)
    spread = X[observed].std(axis=0)
    spread = np.where(spread > 0, spread, 1.0)
    take = np.searchsorted(stack.phone_bounds, np.arange(len(stack.labels)), side="right") - 1
    for p, label in enumerate(stack.phones):
        if label not in BILABIALS:
            continue
        occ = np.flatnonzero(stack.labels == p)
        windows = []
        for j in occ:
            f0, f1 = stack.frame_bounds[take[j]], stack.frame_bounds[take[j] + 1]
            t = stack.times[f0:f1]
            s, e = stack.starts[j], stack.starts[j] + stack.durations[j]
            inside = observed[f0:f1] & (t >= s) & (t < e)
            near = observed[f0:f1] & (t >= s - search) & (t < e + search)
            windows.append((X[f0:f1][inside], X[f0:f1][near]))
        frames = [w for w, _ in windows if len(w)]
        if not frames:
            continue
        direction = (np.vstack(frames).mean(axis=0) - mean) / spread
        if not np.linalg.norm(direction) > 0:
            continue
        closures = np.array([near[np.argmax((near - mean) / spread @ direction)] for _, near in windows if len(near)])
        key[p] = closures.mean(axis=0)
        reach = (key[p] - mean) @ (direction / spread)
        if not reach > 0:      # the closures are not farther out than the mean frame: nothing to reach
            key[p] = np.nan
            continue
        axis[p] = direction / spread / reach
        hold[p] = float(np.median(stack.durations[occ]))
    return key, axis, hold


def close_lips(values, times, starts, durations, idx, key, axis, hold):
    """Close every bilabial that does not (in place): its hold window takes the closure key.

    Parameters
    ----------
    values : (n_frames, n_controls) float64
        Synthesized curves at ``times``; changed in place.
    times : (n_frames,) seconds
    starts, durations : (n_phones,) s_j, d_j
    idx : (n_phones,) index into the model's phones
    key, axis, hold : the model's (:func:`closure_keys`)

    Returns
    -------
    values
    """
    if len(times) == 0:
        return values
    for j in np.flatnonzero(np.isfinite(key[idx, 0])):
        p = idx[j]
        middle = starts[j] + 0.5 * durations[j]
        half = 0.5 * max(durations[j], hold[p])
        lo, hi = np.searchsorted(times, [middle - half - 1e-9, middle + half + 1e-9])
        if lo == hi:            # a window between two frames: the nearer one
            lo = min(lo, len(times) - 1)
            if lo > 0 and middle - times[lo - 1] < times[lo] - middle:
                lo -= 1
            hi = lo + 1
        if ((values[lo:hi] - key[p]) @ axis[p]).max() < 0:
            values[lo:hi] = key[p]
    return values
