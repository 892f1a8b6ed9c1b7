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
  is the closure, wherever the aligner put the phone; the *key* is the mean of those frames (the
  least closed quarter left out, :data:`OPEN_SHARE`), and the *hold* how long the lips stay shut:
  the median width of the closures in the curves (the frames about each that score at least
  halfway from it to the mean frame) or the phone's median training duration, whichever is longer.
  An aligner gives a bilabial as little as 30 ms; held that long, a closure reached one frame at
  most, and a test phone placed a frame beside its closure stayed open (through the channel at 5-20
  takes 93.1% closed with the median duration, 98.6% with the widths; benchmarks/RESULTS.md).
  The axis is scaled so that a frame's *score* ``axis · (x − key)`` is 0 at the key and −1 at the
  mean frame. A bilabial whose occurrences the trained model fits to the score of all
  the closures' mean in the median (its training phones were timed well enough) gets no key: on
  the clean corpora the DAM closes 96-97% by itself, and holding keys there cost up to 1.2% NRMSE
  (benchmarks/RESULTS.md).
- **Pinned controls**: the key holds only the controls the closures pin, those whose closures lie
  near their keys: their root mean square distance from them below :data:`PIN` times that of all
  frames, over every bilabial at once. Closing the lips pins the lips and the jaw; spreading and
  rounding go on following the phones around (Keating's windows), and a key there would hold each
  occurrence at the mean of the contexts (through the channel at 40 takes mouthSmile 0.706 NRMSE,
  0.730 with every control held; benchmarks/RESULTS.md). The others are NaN in the key and 0 in
  the axis, and synthesis scores frames along the pinned controls only. The two choices made
  before (whether the model closes a bilabial by itself, and the hold) score along the whole axis.
- **Applied** (:func:`close_lips`): an occurrence none of whose frames in its *hold window*,
  ``max(d_j, hold) / 2`` each side of its middle, scores 0 (as closed as the key) takes the key's
  pinned controls over that window; an occurrence that closes already is left alone. A
  looser bar (the score that 90% or 50% of the training closures reach) kept most blurred closures open
  (benchmarks/RESULTS.md, "Bilabial closure"). No rig is needed: the key is in the model's
  controls.
- **The seal** (:func:`lip_seal`, :func:`seal_lips`), for every bilabial, after its key if it has
  one: a bilabial without a key closes in the median, yet beside an open vowel an occurrence can
  stop short, its jaw following the vowel and the lips not closing over it (on prosody-driven
  speech, true phones, 4 to 8% of the test bilabials; benchmarks/RESULTS.md). No control is
  pinned there, but combinations are (on an ARKit rig ``mouthClose`` equals ``jawOpen`` when the
  lips meet), and every frame of a bilabial goes onto the combinations all the training closures
  hold, by the least change in units of each control's spread. A key holds one pose of what it
  pins, and where it pins mouthClose with the jaw left to the vowels the lips can stay apart (on a
  second corpus, 4 of 75 test bilabials at 20 takes). The seal moves the jaw and the lips
  together onto the closure, each by its share of the least change in spread units (on that
  corpus a jaw 0.1 too open is sealed by jawOpen −0.089 and mouthClose +0.011), so no one pose
  is imposed, and the key's hold window is sealed as a whole.
- **On the rig** the lips are brought together by the rig's own geometry instead, over the keys'
  hold windows, for every method (:mod:`dam.synthesis.contact`): the keys and the seal are what
  bare curves have (:func:`dam.synthesis.synth.own_closure`).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh

from dam.phones.arpabet import BILABIALS

__all__ = ["SEARCH", "MIN_COUNT", "OPEN_SHARE", "PIN", "TIGHT", "FLAT", "SEAL_SPARE", "SEAL_MIN", "closure_keys", "hold_windows", "close_lips",
           "lip_seal", "seal_directions", "sealed_phones", "sealed_frames", "seal_lips"]

#: Seconds around an occurrence in which its closure is looked for: twice the measurement
#: channel's 25 ms mean absolute boundary error, so an aligner's typical error still finds it.
SEARCH = 0.05
#: Occurrences a bilabial needs before its closure is learned: one or two would make a key of
#: whatever those few frames held (the 5-take corpora of benchmarks/dam_learning_curve.py have
#: 10-30 of each).
MIN_COUNT = 3
#: Share of the occurrences' closures left out of the key, the least closed: an aligner's error
#: leaves some occurrences no closed frame to find (at 5 takes through the channel two of M's seven
#: picks were open mouths, the key's aperture above every test take's closure threshold). With a
#: quarter left out the DAM closed 93-97% of the bilabials through the channel at 5-80 takes (65-97%
#: with the mean of all; both before the hold became the closures' width) at 0.1-0.5% lower NRMSE;
#: clean, where keys stay on at 10-20 takes, NRMSE 0.8-1.0% higher (benchmarks/RESULTS.md).
OPEN_SHARE = 0.25
#: A control is pinned by the closures when their root mean square distance from their keys is
#: below this share of all frames': the keys then explain at least half its mean square there. On
#: the virtual actor (5-80 takes, clean and through the channel) the lips' closures lie at 0-0.53
#: of it, the jaw's at 0.50-0.66, rounding's at 0.62-0.79 and spreading's at 0.71-0.94, so
#: rounding is held on the smallest corpora only (benchmarks/RESULTS.md).
PIN = 0.5 ** 0.5
#: A combination of the controls is held by the closures when they vary along it less than this
#: share of the training frames' variance, times ``(1 − √(d/n))²`` for ``n`` closures in ``d``
#: dimensions: the smallest share that many would show by chance (Marchenko–Pastur's lower edge),
#: so that a few closures that hold nothing do not make a seal (:func:`lip_seal`; without the
#: factor 3% of 20 random closures in 10 dimensions did). On the virtual actor's corpora
#: (5-80 takes, random and prosody-driven styles) the closures hold five combinations at 0.003 or
#: below, the next at 0.16-0.36, with true curves and phones; through the measurement channel one
#: at 0.007-0.036, the next at 0.058-0.148 (benchmarks/RESULTS.md).
TIGHT = 0.05
#: Directions in which the training frames vary less than this share of their total variance are
#: no dimension of theirs (:func:`lip_seal`): every frame holds them, closed or not.
FLAT = 1e-3
#: Distinct closures the seal needs beyond the frames' dimensions ``d`` (:func:`lip_seal`). With
#: ``d + 3`` closures that hold nothing, drawn from Gaussian frames, 0.2-0.6% of draws made a seal
#: in 2-16 dimensions (4,000 draws each); ``2 d``, the rule before, made 1.1% at d = 2 and 0-0.3%
#: from d = 3 on, and ``d + 2`` 1.5-2.5% at d = 2-16. Three is the least that keeps chance
#: below 1%; it is also what five takes of prosody-driven speech on a second corpus hold (17
#: closures in 14 dimensions, below ``2 d``), where the seal closes 100% of the test bilabials
#: against 93.3% without one (benchmarks/RESULTS.md, "A second corpus").
SEAL_SPARE = 3
#: Seconds a sealed bilabial's window lasts at least, about its middle (:func:`seal_lips`): one frame
#: at 24 fps, so that an aligner's 30 ms phone between two frames still has one to seal.
SEAL_MIN = 1 / 24


def closure_keys(stack, fits=None, *, search: float = SEARCH, min_count: int = MIN_COUNT):
    """Closure key, axis and hold of every bilabial of the training takes that needs them.

    Parameters
    ----------
    stack : dam.model.stack.Stack
        The training takes (NaN gaps are skipped).
    fits : (n_frames, n_controls) float64, optional
        The trained model's curves of the same frames: a bilabial whose fitted occurrences
        reach its key in the median gets none (the model closes it already).
    search : float
        Seconds before and after each occurrence searched for its closure.
    min_count : int
        Occurrences a phone needs for a key.

    Returns
    -------
    (key, axis, hold), or None where no bilabial gets a key (nothing for synthesis to do):
    key : (n_phones, n_controls) float64, NaN rows for the phones without one, NaN entries for
        the controls a closure does not pin
    axis : (n_phones, n_controls) float64, 0 where the key is NaN
    hold : (n_phones,) seconds, 0 for them
    """
    X = stack.values
    P, K = len(stack.phones), X.shape[1]
    key, axis, hold = np.full((P, K), np.nan), np.zeros((P, K)), np.zeros(P)
    seen = _seen(stack)
    if seen is None:            # every frame has a gap somewhere: no closure to learn
        return None
    observed, mean, spread = seen
    X_seen = X[observed]
    bounds = list(zip(stack.frame_bounds[:-1], stack.frame_bounds[1:]))
    period = [float(np.median(np.diff(stack.times[f0:f1]))) if f1 - f0 > 1 else 0.0 for f0, f1 in bounds]
    found, towards = {}, {}    # per keyed phone: the closures found, its direction
    for p, occ, direction, picks in _closures(stack, seen, search, min_count):
        closures = X[[i for _, i in picks]]
        key[p] = closures.mean(axis=0)
        reach = (key[p] - mean) @ (direction / spread)
        if not reach > 0:      # the closures are not farther out than the mean frame: nothing to reach
            key[p] = np.nan
            continue
        axis[p] = direction / spread / reach
        score = np.where(observed, (np.nan_to_num(X) - key[p]) @ axis[p], -np.inf)
        widths = [_closed_width(score, i, *bounds[b]) * period[b] for b, i in picks]
        hold[p] = max(float(np.median(stack.durations[occ])), float(np.median(widths)))
        if fits is not None:
            _, t_lo, t_hi = hold_windows(stack.starts[occ], stack.durations[occ], np.full(len(occ), p), key, hold)
            _, lo, hi = _frame_ranges(stack.times, t_lo, t_hi)
            if np.median(_best_scores(fits, lo, hi, key[p], axis[p])) >= 0:
                key[p], axis[p], hold[p] = np.nan, 0.0, 0.0
                continue
        # what synthesis holds: the closures without their least closed share
        scores = (closures - key[p]) @ axis[p]
        key[p] = closures[scores >= np.quantile(scores, OPEN_SHARE)].mean(axis=0)
        found[p], towards[p] = closures, direction / spread
    if not found:
        return None
    # in the controls the closures pin, judged over every bilabial at once (they close the same
    # lips; a phone's few closures alone would judge by chance at 5 takes), over all the closures
    # found (the closed share is chosen along the axis, which a control that varies with the
    # context leans on by chance)
    to_keys = sum(((c - key[p]) ** 2).sum(axis=0) for p, c in found.items())
    to_all = sum(len(c) * ((X_seen - key[p]) ** 2).mean(axis=0) for p, c in found.items())
    pinned = to_keys < PIN ** 2 * to_all
    for p in found:
        reach = (key[p] - mean)[pinned] @ towards[p][pinned]
        if not reach > 0:      # what the closures pin does not move toward them: nothing to hold
            key[p], axis[p], hold[p] = np.nan, 0.0, 0.0
            continue
        key[p, ~pinned] = np.nan
        axis[p] = np.where(pinned, towards[p] / reach, 0.0)
    return (key, axis, hold) if np.isfinite(key).any() else None


def lip_seal(stack, *, search: float = SEARCH, min_count: int = MIN_COUNT, tight: float = TIGHT,
             flat: float = FLAT):
    """The combinations of the controls that every training closure holds at one value: the lips' seal.

    Closed lips are not one pose: the jaw sits higher or lower with the vowels around, and the lips
    close over it (on an ARKit rig ``mouthClose`` follows ``jawOpen``), so no control is pinned, but
    combinations of them are. In units of each control's spread they are the generalized
    eigenvectors ``Σ_c v = λ Σ v`` of the closures' covariance ``Σ_c`` (the closures of every
    bilabial, :func:`_closures`, pooled: they close the same lips) and all training frames' ``Σ``,
    with ``λ`` below ``tight (1 − √(d/n))²`` (:data:`TIGHT`): the closures vary along them less than
    that share of the frames'.
    Directions in which the frames hardly vary at all (below ``flat`` of their total variance: a
    rig's mirrored pairs) are left out, as every frame holds them.

    Parameters
    ----------
    stack : dam.model.stack.Stack
        The training takes (NaN gaps are skipped).
    search, min_count : as :func:`closure_keys`'s
    tight, flat : float
        The thresholds above.

    Returns
    -------
    (centre, projector), or None where every frame has a gap, there are fewer closures than the
    frames' dimensions and :data:`SEAL_SPARE`, or they hold no combination:
    centre : (n_controls,) float64, the closures' mean
    projector : (n_controls, n_controls) float64
        ``Q``: a frame ``x`` (a row) goes onto the seal by ``x − (x − centre) Q``, the least change
        in units of each control's spread; ``Q Q = Q``.
    """
    seen = _seen(stack)
    if seen is None:
        return None
    observed, mean, spread = seen
    # a frame two occurrences' searches both found is one closure, not two: a repeat would look held
    picks = np.unique(np.array([i for *_, found in _closures(stack, seen, search, min_count) for _, i in found],
                               dtype=np.int64))
    D = seal_directions((stack.values[observed] - mean) / spread, (stack.values[picks] - mean) / spread,
                        tight=tight, flat=flat)
    if D is None:
        return None
    P = D @ np.linalg.solve(D.T @ D, D.T)           # orthogonal projector onto them, spread units
    return stack.values[picks].mean(axis=0), P * spread[None, :] / spread[:, None]


def seal_directions(Z, Z_c, *, tight: float = TIGHT, flat: float = FLAT):
    """The combinations the closures ``Z_c`` hold against the frames ``Z`` (:func:`lip_seal`'s test).

    Parameters
    ----------
    Z : (n_frames, K) float64, the training frames in units of each control's spread
    Z_c : (n, K) float64, the closures alike
    tight, flat : as :func:`lip_seal`'s

    Returns
    -------
    (K, k) float64, k >= 1 directions in those units, or None: fewer closures than the frames' own
    dimensions ``d`` and :data:`SEAL_SPARE`, or none held.
    """
    level, U = np.linalg.eigh(np.atleast_2d(np.cov(Z.T)))
    own = level > flat * level.sum()                # the frames' own dimensions
    d, n = int(own.sum()), len(Z_c)
    if n < d + SEAL_SPARE:
        return None
    U = U[:, own]
    lam, V = eigh(U.T @ np.atleast_2d(np.cov(Z_c.T)) @ U, np.diag(level[own]))
    D = U @ V[:, lam < tight * (1 - np.sqrt(d / n)) ** 2]
    return D if D.shape[1] else None


def sealed_phones(phones) -> np.ndarray:
    """``(n_phones,)`` bool: the bilabials, which the seal keeps closed, keyed or not. A key holds
    what every closure of its phone pins (:func:`close_lips`), but the lips close where a
    combination of controls meets (mouthClose with jawOpen on the virtual actor's rig), which a
    pinned mouthClose with the jaw left to the vowels can miss; the seal, applied after the key,
    brings the two together (benchmarks/RESULTS.md, "A second corpus")."""
    return np.isin(np.asarray(phones), list(BILABIALS))


def sealed_frames(times, starts, durations, sealed, hold=None) -> np.ndarray:
    """The frames of ``times`` (seconds, increasing) in any sealed bilabial's window, ``(n,)`` int:
    ``[s_j, s_j + d_j)``, or the :data:`SEAL_MIN` seconds about its middle if it is shorter, or its
    key's ``hold`` (``(n_phones,)`` seconds, 0 or NaN without a key) about it if that is longer
    (:func:`hold_windows`: no frame a key holds is left unsealed beside sealed ones). The windows
    are in seconds, so a frame's depends on the phones around it only, however streaming cuts the
    frames into parts; ``sealed`` is ``(n_phones,)`` bool (:func:`sealed_phones`)."""
    which = np.flatnonzero(sealed)
    middle = starts[which] + 0.5 * durations[which]
    half = 0.5 * np.maximum(durations[which], SEAL_MIN)
    if hold is not None:
        half = np.fmax(half, 0.5 * hold[which])
    lo = np.searchsorted(times, middle - half - 1e-9)
    hi = np.searchsorted(times, middle + half - 1e-9)
    frames = np.zeros(len(times) + 1, dtype=np.int64)
    np.add.at(frames, lo, 1)
    np.add.at(frames, hi, -1)
    return np.flatnonzero(np.cumsum(frames[:-1]) > 0)


def seal_lips(values, times, starts, durations, sealed, centre, projector, hold=None):
    """Seal the lips over each sealed bilabial's window (:func:`sealed_frames`), in place: each frame
    goes onto the closures' seal by the least change in units of each control's spread
    (:func:`lip_seal`; ``centre``, ``projector`` the model's seal). ``values`` ``(n_frames,
    n_controls)`` are the curves at ``times``; the other arguments are :func:`sealed_frames`'s.
    Returns ``values``."""
    inside = sealed_frames(times, starts, durations, sealed, hold)
    values[inside] -= (values[inside] - centre) @ projector
    return values


def _closed_width(scores, pick: int, f0: int, f1: int) -> int:
    """Frames the lips stay closed around frame ``pick`` of the take ``f0:f1`` of ``scores``: those
    next to it that score at least halfway from its own score down to the mean frame's (−1)."""
    level = 0.5 * (scores[pick] - 1.0)
    a = b = pick
    while a > f0 and scores[a - 1] >= level:
        a -= 1
    while b < f1 - 1 and scores[b + 1] >= level:
        b += 1
    return b - a + 1


def _seen(stack):
    """``(observed, mean, spread)`` of the training frames without gaps (``(n_frames,)`` bool, the
    mean frame and each control's spread, 1 for a constant one), or None if every frame has one."""
    observed = np.isfinite(stack.values).all(axis=1)
    if not observed.any():
        return None
    X_seen = stack.values[observed]
    spread = X_seen.std(axis=0)
    return observed, X_seen.mean(axis=0), np.where(spread > 0, spread, 1.0)


def _closures(stack, seen, search: float, min_count: int):
    """Each bilabial's training closures: ``(p, occ, direction, picks)`` per phone ``p`` with at least
    ``min_count`` occurrences ``occ``, ``direction`` (n_controls,) from the mean frame to the mean of
    its frames in units of each control's spread, and per occurrence ``(take, frame)``: the frame
    farthest along it within ``search`` seconds of the phone."""
    X = stack.values
    observed, mean, spread = seen
    take = np.searchsorted(stack.phone_bounds, np.arange(len(stack.labels)), side="right") - 1
    bounds = list(zip(stack.frame_bounds[:-1], stack.frame_bounds[1:]))
    for p, label in enumerate(stack.phones):
        if label not in BILABIALS:
            continue
        occ = np.flatnonzero(stack.labels == p)
        if len(occ) < min_count:
            continue
        windows = []           # per occurrence: its take, its own frames and those searched
        for j in occ:
            f0, f1 = bounds[take[j]]
            t = stack.times[f0:f1]
            s, e = stack.starts[j], stack.starts[j] + stack.durations[j]
            windows.append((take[j], f0 + np.flatnonzero(observed[f0:f1] & (t >= s) & (t < e)),
                            f0 + np.flatnonzero(observed[f0:f1] & (t >= s - search) & (t < e + search))))
        frames = [X[own] for _, own, _ in windows if len(own)]
        if not frames:
            continue
        direction = (np.vstack(frames).mean(axis=0) - mean) / spread
        if not np.linalg.norm(direction) > 0:
            continue
        yield p, occ, direction, [(b, near[np.argmax((X[near] - mean) / spread @ direction)])
                                  for b, _, near in windows if len(near)]


def hold_windows(starts, durations, idx, key, hold):
    """The bilabials among the phones and their hold windows, in seconds.

    Parameters
    ----------
    starts, durations : (n_phones,) s_j, d_j
    idx : (n_phones,) index into the model's phones
    key, hold : the model's (:func:`closure_keys`)

    Returns
    -------
    which : (n,) positions in the phone sequence of the phones with a closure key
    lo, hi : (n,) seconds: each window, ``max(d_j, hold) / 2`` each side of the phone's middle
    """
    which = np.flatnonzero(np.isfinite(key[idx]).any(axis=1))
    middle = starts[which] + 0.5 * durations[which]
    half = 0.5 * np.maximum(durations[which], hold[idx[which]])
    return which, middle - half, middle + half


def _frame_ranges(times, t_lo, t_hi):
    """Frames ``lo:hi`` of each window ``[t_lo, t_hi]`` over ``times`` (increasing); a window
    between two frames takes the nearer one, and a window before or after them all none.

    Returns
    -------
    inside : (n_windows,) bool, the windows that have frames
    lo, hi : (n_inside,) int
    """
    n = len(times)
    lo = np.searchsorted(times, t_lo - 1e-9)
    hi = np.searchsorted(times, t_hi + 1e-9)
    inside = (lo < hi) | ((lo > 0) & (lo < n))
    lo, hi, middle = lo[inside], hi[inside], 0.5 * (t_lo + t_hi)[inside]
    between = lo == hi
    earlier = between & (middle - times[np.maximum(lo - 1, 0)] < times[np.minimum(lo, n - 1)] - middle)
    lo = np.where(between, lo - earlier, lo)
    return inside, lo, np.where(between, lo + 1, hi)


def _best_scores(values, lo, hi, key, axis):
    """Each window's highest score ``axis · (x − key)`` over its frames ``values[lo:hi]`` (non-empty),
    over the controls the key pins (the others are NaN in it and 0 in the axis)."""
    score = np.r_[(values - np.nan_to_num(key)) @ axis, -np.inf]
    return np.maximum.reduceat(score, np.ravel([lo, hi], order="F"))[::2]


def close_lips(values, times, starts, durations, idx, key, axis, hold, decisions=None):
    """Close every bilabial that does not (in place): its hold window takes the closure key in
    the controls the key pins.

    Parameters
    ----------
    values : (n_frames, n_controls) float64
        Synthesized curves at ``times`` (increasing); changed in place.
    times : (n_frames,) seconds
    starts, durations : (n_phones,) s_j, d_j
    idx : (n_phones,) index into the model's phones
    key, axis, hold : the model's (:func:`closure_keys`)
    decisions : dict, optional
        ``{s_j: closes}`` of occurrences decided before: streaming synthesis sends a window's
        frames in parts, and each part must follow the decision the first was sent with. Windows
        wholly inside ``times`` and not in it yet are added.

    Returns
    -------
    values
    """
    which, t_lo, t_hi = hold_windows(starts, durations, idx, key, hold)
    inside, lo, hi = _frame_ranges(times, t_lo, t_hi)
    which = which[inside]
    if not len(which):
        return values
    p = idx[which]
    best = np.empty(len(which))
    for label in np.unique(p):
        mine = p == label
        best[mine] = _best_scores(values, lo[mine], hi[mine], key[label], axis[label])
    shut = best < 0
    if decisions is not None:
        whole = (t_lo[inside] >= times[0] - 1e-9) & (t_hi[inside] <= times[-1] + 1e-9)
        for k, j in enumerate(which):
            key_j = float(starts[j])
            if key_j in decisions:
                shut[k] = decisions[key_j]
            elif whole[k]:
                decisions[key_j] = bool(shut[k])
    for k in np.flatnonzero(shut):
        pinned = np.isfinite(key[p[k]])
        values[lo[k]:hi[k], pinned] = key[p[k], pinned]
    return values
