"""What the baselines share: every control's statistics per phone, over the training frames."""

from __future__ import annotations

import numpy as np

from dam.checks import frame_phones
from dam.errors import DamError

__all__ = ["phone_stats", "training_phones", "check_array"]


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
