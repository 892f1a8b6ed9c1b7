"""What the baselines share: every control's statistics per phone, over the training frames."""

from __future__ import annotations

import numpy as np

from sklearn.utils.validation import check_is_fitted

from dam.checks import frame_phones, training_range
from dam.errors import DamError
from dam.synthesis.request import Request, request

__all__ = ["phone_stats", "training_phones", "check_array", "learn_header", "predict_request"]


def learn_header(est, curves, phones, counts) -> None:
    """Set what every baseline learns beside its parameters: ``controls_``, ``phones_``,
    ``counts_``, ``fps_`` and ``training_range_`` (what its synthesis stays inside)."""
    est.controls_, est.phones_, est.counts_, est.fps_ = tuple(curves[0].controls), phones, counts, curves[0].fps
    est.training_range_ = training_range(curves, est.controls_)


def predict_request(est, alignment, fps, *, rig, ranges) -> Request:
    """The fitted baseline ``est``'s prediction set-up for ``alignment`` (:func:`request`)."""
    check_is_fitted(est)
    return request(alignment, fps, trained_fps=est.fps_, controls=est.controls_, phones=est.phones_,
                   counts=est.counts_, rig=rig, ranges=ranges, trained_range=getattr(est, "training_range_", None))


def phone_stats(alignments, curves, phones):
    """Per trained phone: mean and variance of every control over its frames, occurrence count and mean duration."""
    index = {p: i for i, p in enumerate(phones)}
    K = curves[0].n_controls
    s1 = np.zeros((len(phones), K))
    s2 = np.zeros((len(phones), K))
    counts = np.zeros(len(phones), dtype=np.int64)
    dur = np.zeros(len(phones))
    n = np.zeros((len(phones), K))
    for a, c in zip(alignments, curves):
        lab = np.array([index[p] for p in a.labels])
        own = lab[frame_phones(c.times, a.starts)]
        seen = np.isfinite(c.values)                   # NaN gaps do not count
        v = np.where(seen, c.values, 0.0)
        np.add.at(n, own, seen.astype(np.float64))
        np.add.at(s1, own, v)
        np.add.at(s2, own, v ** 2)
        np.add.at(counts, lab, 1)
        np.add.at(dur, lab, a.durations)
    # a phone too short to hold a frame takes the global statistics
    total = np.maximum(n.sum(0), 1.0)
    glob_mean = s1.sum(0) / total
    glob_var = s2.sum(0) / total - glob_mean ** 2
    safe = np.maximum(n, 1)
    mean = np.where(n > 0, s1 / safe, glob_mean)
    var = np.where(n > 1, s2 / safe - (s1 / safe) ** 2, glob_var)
    return mean, np.maximum(var, 0.0), counts, dur / np.maximum(counts, 1), np.maximum(glob_var, 0.0)


def training_phones(alignments) -> tuple[str, ...]:
    return tuple(sorted({p for a in alignments for p in a.labels}))


def check_array(a, shape, name) -> None:
    if a.shape != shape or not np.isfinite(a).all():
        raise DamError(f"{name} must be finite with shape {shape}, got {a.shape}")
