"""Curve and lip metrics of synthesized control curves against the truth.

On *speech frames* (from ``margin`` = 0.1 s before the first non-silent phone to 0.1 s after the
last), pooled over all takes, per control:

- **NRMSE**: RMSE divided by the standard deviation of the truth (NaN for a constant control);
- **correlation**: Pearson's r (NaN for a constant truth; 0 for a constant prediction of a
  varying truth);
- **peak error**: mean absolute error at the truth's prominent extrema (``scipy.signal.find_peaks``
  on the curve and its negation, prominence at least ``prominence`` × the control's range).

For recognized phones, :func:`phone_errors`: the edit distance of two phone sequences (the phone
error rate's numerator).

How sure a comparison on a few takes is, :func:`resampled_nrmse`: the mean NRMSE of several methods
on the same resamples of the takes (a paired bootstrap over takes, :func:`bootstrap_weights`). The
take is the unit: its frames are correlated, so resampling frames would claim a certainty the
takes do not give.

And, given a rig, the **bilabial closure rate**: the fraction of p/b/m intervals inside which the
lip aperture (``rig.lip_aperture``) of the curves falls below 10 % of its range over the take
(the range of the reference take's aperture, when one is given, so every method faces the same bar).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dam.errors import DamError
from dam.phones.arpabet import BILABIALS, SIL

__all__ = ["Scores", "speech_frames", "closure_hits", "score", "phone_errors", "bootstrap_weights", "resampled_nrmse"]


@dataclass
class Scores:
    """Metrics of one method over a set of takes.

    Attributes
    ----------
    controls : tuple of str
    nrmse, correlation, peak_error : (n_controls,) float64
    n_peaks : (n_controls,) int, extrema behind each peak error
    closure_rate : float or None (no rig, or no bilabials)
    n_bilabials : int
    """

    controls: tuple
    nrmse: np.ndarray
    correlation: np.ndarray
    peak_error: np.ndarray
    n_peaks: np.ndarray
    closure_rate: float | None = None
    n_bilabials: int = 0

    def mean(self) -> dict:
        """Averages over the controls where the metric is defined."""
        with np.errstate(invalid="ignore"):
            return {"nrmse": _nanmean(self.nrmse), "correlation": _nanmean(self.correlation),
                    "peak_error": _nanmean(self.peak_error), "closure_rate": self.closure_rate}

    def as_dict(self) -> dict:
        per = {c: {"nrmse": _num(self.nrmse[k]), "correlation": _num(self.correlation[k]),
                   "peak_error": _num(self.peak_error[k]), "n_peaks": int(self.n_peaks[k])}
               for k, c in enumerate(self.controls)}
        return {"mean": {k: _num(v) for k, v in self.mean().items()}, "per_control": per,
                "n_bilabials": self.n_bilabials}


def _nanmean(a) -> float:
    a = np.asarray(a, dtype=np.float64)
    return float(np.nanmean(a)) if np.isfinite(a).any() else float("nan")


def _num(v):
    return None if v is None or not np.isfinite(v) else float(v)


def speech_frames(times, alignment, margin: float = 0.1) -> np.ndarray:
    """(n_frames,) bool: from ``margin`` s before the first non-silent phone to ``margin`` s after the last."""
    speech = [p for p in alignment.phones if p.label != SIL]
    if not speech:
        return np.zeros(len(times), bool)
    return (times >= speech[0].start - margin) & (times <= speech[-1].end + margin)


def closure_hits(rig, curves, alignment, reference=None, fraction: float = 0.1) -> tuple[int, int]:
    """Bilabial intervals in which the lips close, and how many there are.

    Parameters
    ----------
    rig : crossmap.Rig with ``lips_upper``/``lips_lower`` regions
    curves : crossmap.Curves to test
    alignment : Alignment of the take
    reference : crossmap.Curves, optional
        The take's truth: the closure threshold comes from its aperture range.
    fraction : float
        Closed means aperture <= min + fraction·(max − min).

    Returns
    -------
    hits, n_bilabials : int
    """
    aperture = rig.lip_aperture(rig.weights_from(curves))
    ref = aperture if reference is None else rig.lip_aperture(rig.weights_from(reference))
    lo, hi = float(ref.min()), float(ref.max())
    threshold = lo + fraction * (hi - lo)
    times = curves.times
    hits = n = 0
    for p in alignment.phones:
        if p.label in BILABIALS:
            inside = (times >= p.start) & (times < p.end)
            if not inside.any():   # shorter than a frame: the nearest frame
                inside = np.abs(times - 0.5 * (p.start + p.end)) == np.abs(times - 0.5 * (p.start + p.end)).min()
            n += 1
            hits += bool((aperture[inside] <= threshold).any())
    return hits, n


def _peaks(x, prominence: float) -> np.ndarray:
    from scipy.signal import find_peaks

    if prominence <= 0:
        return np.zeros(0, dtype=np.int64)
    top = find_peaks(x, prominence=prominence)[0]
    bottom = find_peaks(-x, prominence=prominence)[0]
    return np.sort(np.r_[top, bottom])


def score(truths, predictions, alignments, *, rig=None, margin: float = 0.1, prominence: float = 0.1) -> Scores:
    """Metrics of ``predictions`` against ``truths`` (the module docstring defines them).

    Parameters
    ----------
    truths, predictions : sequences of crossmap.Curves, one per take; a prediction must have the
        truth's controls (in any order) and frames
    alignments : sequence of Alignment, one per take
    rig : crossmap.Rig, optional
        For the bilabial closure rate.
    margin : float
        Seconds of context around the speech.
    prominence : float
        Peak prominence threshold, as a fraction of each control's range over the truth.

    Returns
    -------
    Scores
    """
    truths, predictions, alignments = list(truths), list(predictions), list(alignments)
    if not (len(truths) == len(predictions) == len(alignments)) or not truths:
        raise DamError(f"score needs as many truths, predictions and alignments (got {len(truths)}, "
                       f"{len(predictions)}, {len(alignments)}), at least one")
    names = truths[0].controls
    T, P = [], []
    for i, (t, p, a) in enumerate(zip(truths, predictions, alignments)):
        if set(p.controls) != set(names) or set(t.controls) != set(names):
            raise DamError(f"take {i}: prediction controls {list(p.controls)} differ from the truth's {list(names)}")
        if p.n_frames != t.n_frames:
            raise DamError(f"take {i}: prediction has {p.n_frames} frames, the truth {t.n_frames}")
        tv, pv = t.select(names).values, p.select(names).values
        m = speech_frames(t.times, a, margin)
        T.append(tv[m])
        P.append(pv[m])
    Tc, Pc = np.vstack(T), np.vstack(P)
    K = len(names)
    with np.errstate(invalid="ignore", divide="ignore"):
        sd = Tc.std(axis=0)
        nrmse = np.where(sd > 1e-12, np.sqrt(((Pc - Tc) ** 2).mean(axis=0)) / sd, np.nan)
        pc, tc = Pc - Pc.mean(axis=0), Tc - Tc.mean(axis=0)
        denom = np.sqrt((pc ** 2).sum(axis=0) * (tc ** 2).sum(axis=0))
        corr = np.where(sd <= 1e-12, np.nan, np.where(denom > 0, (pc * tc).sum(axis=0) / denom, 0.0))
    span = Tc.max(axis=0) - Tc.min(axis=0)
    err_sum, n_peaks = np.zeros(K), np.zeros(K, dtype=np.int64)
    for tv, pv in zip(T, P):
        for k in range(K):
            idx = _peaks(tv[:, k], prominence * span[k])
            err_sum[k] += np.abs(pv[idx, k] - tv[idx, k]).sum()
            n_peaks[k] += len(idx)
    with np.errstate(invalid="ignore"):
        peak = np.where(n_peaks > 0, err_sum / np.maximum(n_peaks, 1), np.nan)
    rate, n_bil = None, 0
    if rig is not None:
        hits = 0
        for t, p, a in zip(truths, predictions, alignments):
            h, n = closure_hits(rig, p, a, reference=t)
            hits, n_bil = hits + h, n_bil + n
        rate = hits / n_bil if n_bil else None
    return Scores(tuple(names), nrmse, corr, peak, n_peaks, rate, n_bil)


def phone_errors(heard, reference) -> int:
    """Substitutions, insertions and deletions that turn ``reference`` into ``heard`` (Levenshtein);
    divided by ``len(reference)`` it is the phone error rate."""
    prev = list(range(len(reference) + 1))
    for i, x in enumerate(heard, 1):
        cur = [i]
        for j, y in enumerate(reference, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y)))
        prev = cur
    return prev[-1]


def bootstrap_weights(n_takes: int, n_resamples: int, seed: int = 0) -> np.ndarray:
    """How often each take is drawn in each resample of ``n_takes`` takes with replacement.

    Parameters
    ----------
    n_takes, n_resamples : int >= 1
    seed : int
        The resamples are the same for the same seed.

    Returns
    -------
    (n_resamples, n_takes) int64, each row summing to ``n_takes``
    """
    if n_takes < 1 or n_resamples < 1:
        raise DamError(f"bootstrap_weights needs n_takes >= 1 and n_resamples >= 1, got {n_takes} and {n_resamples}")
    picks = np.random.default_rng(seed).integers(0, n_takes, (n_resamples, n_takes))
    return np.stack([np.bincount(row, minlength=n_takes) for row in picks])


def resampled_nrmse(truths, predictions: dict, alignments, weights, *, margin: float = 0.1) -> dict:
    """The mean NRMSE over the controls (as ``score(...).mean()["nrmse"]``) of each method on
    resamples of the takes, every method on the same ones (paired).

    Parameters
    ----------
    truths : sequence of crossmap.Curves, one per take
    predictions : {method: sequence of crossmap.Curves}, each one per take, with the truth's controls
        (in any order) and frames
    alignments : sequence of Alignment, one per take
    weights : (n_resamples, n_takes) array_like of counts >= 0, each row a resample
        (:func:`bootstrap_weights`); a row of ones is the takes as given
    margin : float
        Seconds of context around the speech.

    Returns
    -------
    {method: (n_resamples,) float64}
    """
    truths, alignments = list(truths), list(alignments)
    if not truths or len(alignments) != len(truths):
        raise DamError(f"resampled_nrmse needs as many alignments as truths, at least one (got {len(alignments)} "
                       f"and {len(truths)})")
    W = np.asarray(weights, dtype=np.float64)
    if W.ndim != 2 or W.shape[1] != len(truths):
        raise DamError(f"weights must have shape (n_resamples, {len(truths)}), one column per take, got shape "
                       f"{W.shape}")
    if not np.isfinite(W).all() or (W < 0).any() or not (W.sum(axis=1) > 0).all():
        raise DamError("weights must be counts >= 0 (finite), each resample drawing at least one take")
    names = truths[0].controls
    speech, T = [], []
    for i, (t, a) in enumerate(zip(truths, alignments)):
        if set(t.controls) != set(names):
            raise DamError(f"take {i}: truth controls {list(t.controls)} differ from the first take's {list(names)}")
        speech.append(speech_frames(t.times, a, margin))
        T.append(t.select(names).values[speech[-1]])
    # each resample's variance from its takes' means and centred sums of squares: a resample far
    # from the pooled mean (a control still in the takes it drew) keeps its variance exactly 0
    n = np.array([len(tv) for tv in T], dtype=np.float64)
    means = np.stack([tv.mean(axis=0) if len(tv) else np.zeros(len(names)) for tv in T])      # (n_takes, K)
    m2 = np.stack([((tv - mu) ** 2).sum(axis=0) for tv, mu in zip(T, means)])
    N = W @ n
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = (W @ (n[:, None] * means)) / N[:, None]                                             # (n_resamples, K)
        between = sum(W[:, [t]] * n[t] * (means[t] - mu) ** 2 for t in range(len(T)))
        sd = np.sqrt((W @ m2 + between) / N[:, None])
    out = {}
    for method, preds in predictions.items():
        preds = list(preds)
        if len(preds) != len(truths):
            raise DamError(f"predictions[{method!r}]: {len(preds)} takes, the truths {len(truths)}")
        sse = []
        for i, (p, t) in enumerate(zip(preds, truths)):
            if set(p.controls) != set(names) or p.n_frames != t.n_frames:
                raise DamError(f"predictions[{method!r}], take {i}: controls {list(p.controls)} and {p.n_frames} "
                               f"frames, the truth's {list(names)} and {t.n_frames}")
            sse.append(((p.select(names).values[speech[i]] - T[i]) ** 2).sum(axis=0))
        with np.errstate(invalid="ignore", divide="ignore"):
            nrmse = np.where(sd > 1e-12, np.sqrt((W @ np.stack(sse)) / N[:, None]) / sd, np.nan)
            out[method] = np.array([_nanmean(row) for row in nrmse])
    return out
