"""The ``phone-mean`` baseline: each frame the mean curve of its phone — the floor every lip-sync
model must beat.

It knows which phone a frame lies in and nothing else: no coarticulation, no timing within the
phone, no context. A model that scores worse than it on held-out takes has learned less from the
training curves than their per-phone averages hold.

**Which mean.** The metrics (:mod:`dam.evaluate.metrics`) average squared errors over frames, and the
constant that minimises the squared error over a phone's training frames is their mean, so the
default ``weighting="frame"`` pools every frame of the phone (long occurrences count more, as they
do in the scores). ``"occurrence"`` averages each occurrence's own mean instead (every occurrence
counts once, whatever its length). An occurrence too short to hold a frame contributes the frame
nearest its centre, so at low frame rates short phones still get a mean of their own.

**Rare and unseen phones.** ``prior`` pseudo-counts (frames or occurrences, as weighted) pull
each phone's mean toward its viseme class's mean (:data:`dam.phones.arpabet.VISEME_CLASS`, pooled over
the class's training frames), so a phone seen once is not taken at its word; the default 0 keeps
plain means. A phone never seen in training backs off to the most frequent trained phone of its
viseme class, else to silence, exactly as DAM's synthesis does (:func:`dam.synthesis.request.phone_indices`).
NaN gaps (frames a capture lost) do not count; a phone whose frames of a control all lie in gaps
takes its class's mean there (every phone's, where the gaps hide the whole class).

Model file (kind ``phone_mean``; NPZ, JSON header, no pickle): ``mean (n_phones, n_controls)``,
``counts (n_phones,)`` occurrences and ``frames (n_phones,)`` frames behind each mean.
"""

from __future__ import annotations

from numbers import Real

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils._param_validation import Interval, StrOptions

from crossmap.core.curves import Curves
from crossmap.validation import check_params

from dam.baselines.common import check_array, learn_header, predict_request, training_phones
from dam.checks import check_pairs, frame_phones
from dam.errors import DamError
from dam.model.file import header, register_model
from dam.phones.arpabet import VISEME_CLASS

__all__ = ["PhoneMean", "WEIGHTINGS", "occurrence_frames", "phone_means"]

WEIGHTINGS = ("frame", "occurrence")


def occurrence_frames(times: np.ndarray, starts: np.ndarray, durations: np.ndarray) -> list[np.ndarray]:
    """Frames of each phone occurrence: those in ``[s_j, s_j + d_j)``, or the frame nearest its centre.

    Parameters
    ----------
    times : (n_frames,) seconds
    starts, durations : (n_phones,) s_j, d_j

    Returns
    -------
    list of (n_j,) int arrays, one per occurrence, each non-empty
    """
    own = frame_phones(times, starts)
    out = []
    for j, (s, d) in enumerate(zip(starts, durations)):
        inside = np.flatnonzero(own == j)
        out.append(inside if len(inside) else np.array([int(np.argmin(np.abs(times - (s + 0.5 * d))))]))
    return out


def phone_means(alignments, curves, phones, *, weighting: str = "frame", prior: float = 0.0):
    """Per-phone mean curves, shrunk toward their viseme class by ``prior`` pseudo-counts.

    Parameters
    ----------
    alignments : list of Alignment, one per take
    curves : list of crossmap.Curves (n_frames_i, n_controls), the takes
    phones : sequence of str, the phones to estimate (every label of ``alignments``)
    weighting : "frame" or "occurrence" (see the module docstring)
    prior : float >= 0

    Returns
    -------
    mean : (n_phones, n_controls)
    counts : (n_phones,) int, occurrences
    frames : (n_phones,) int, frames
    """
    index = {p: i for i, p in enumerate(phones)}
    L, K = len(phones), curves[0].n_controls
    total, weight = np.zeros((L, K)), np.zeros((L, K))
    counts, frames = np.zeros(L, np.int64), np.zeros(L, np.int64)
    for a, c in zip(alignments, curves):
        for label, f in zip(a.labels, occurrence_frames(c.times, a.starts, a.durations)):
            i = index[label]
            counts[i] += 1
            frames[i] += len(f)
            x = c.values[f]
            seen = np.isfinite(x)                       # NaN gaps do not count
            v, n = np.where(seen, x, 0.0).sum(axis=0), seen.sum(axis=0)
            if weighting == "frame":
                total[i] += v
                weight[i] += n
            else:
                total[i] += _mean_or(v, n, 0.0)
                weight[i] += n > 0
    # a class's mean, or every phone's where gaps hide the whole class
    every = _mean_or(total.sum(axis=0), weight.sum(axis=0), 0.0)
    classes = np.array([VISEME_CLASS[p] for p in phones])
    pooled = np.zeros((L, K))
    for cls in set(classes):
        same = classes == cls
        pooled[same] = _mean_or(total[same].sum(axis=0), weight[same].sum(axis=0), every)
    return _mean_or(total + prior * pooled, weight + prior, pooled), counts, frames


def _mean_or(total, weight, fallback):
    """``total / weight`` where the weight is positive, else ``fallback``."""
    return np.where(weight > 0, total / np.maximum(weight, 1e-300), fallback)


class PhoneMean(BaseEstimator):
    """Each frame the mean curve of its phone (the floor of the comparison; see the module docstring).

    Parameters
    ----------
    weighting : "frame" (default) or "occurrence"
    prior : float >= 0
        Pseudo-counts pulling each phone's mean toward its viseme class's.

    Attributes
    ----------
    controls_, phones_ : tuple of str
    mean_ : (n_phones, n_controls)
    counts_, frames_ : (n_phones,) int, training occurrences and frames of each phone
    fps_ : float
    """

    _parameter_constraints = {
        "weighting": [StrOptions(set(WEIGHTINGS))], "prior": [Interval(Real, 0, None, closed="left")],
    }

    def __init__(self, *, weighting="frame", prior=0.0):
        self.weighting, self.prior = weighting, prior

    def fit(self, X, y, *, progress: bool = False) -> "PhoneMean":
        """Learn each phone's mean from takes: ``X`` their phone alignments, ``y`` their control
        curves (crossmap.Curves) (``progress`` is accepted like the other estimators'; this fit
        takes milliseconds)."""
        check_params(self, DamError)
        alignments, curves = check_pairs(X, y)
        phones = training_phones(alignments)
        self.mean_, self.counts_, self.frames_ = phone_means(alignments, curves, phones, weighting=self.weighting,
                                                             prior=float(self.prior))
        learn_header(self, curves, phones, self.counts_)
        return self

    def predict(self, alignment, fps: float | None = None, *, rig=None, ranges=None) -> Curves:
        """Curves for ``alignment`` at ``fps`` (default: training fps), clipped to ``rig``/``ranges`` if given;
        a rig's lips brought together over every bilabial (:mod:`dam.synthesis.contact`)."""
        req = predict_request(self, alignment, fps, rig=rig, ranges=ranges)
        values = self.mean_[req.phones[frame_phones(req.times, req.alignment.starts)]].copy()
        return req.curves(values, self.controls_)


def _to_arrays(est: PhoneMean):
    meta = {"controls": list(est.controls_), "phones": list(est.phones_), "fps": est.fps_}
    return meta, {"mean": est.mean_, "counts": est.counts_, "frames": est.frames_}


def _from_arrays(est: PhoneMean, meta, a) -> PhoneMean:
    est.controls_, est.phones_ = tuple(header(meta, "controls")), tuple(header(meta, "phones"))
    est.fps_ = float(header(meta, "fps"))
    L, K = len(est.phones_), len(est.controls_)
    check_array(a["mean"], (L, K), "mean")
    check_array(a["counts"], (L,), "counts")
    check_array(a["frames"], (L,), "frames")
    est.mean_ = np.asarray(a["mean"], np.float64)
    est.counts_, est.frames_ = np.asarray(a["counts"], np.int64), np.asarray(a["frames"], np.int64)
    return est


register_model("phone_mean", PhoneMean, _to_arrays, _from_arrays)
