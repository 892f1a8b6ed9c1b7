"""Training takes on one time line: what every lip-sync estimator's fit works on.

:func:`stack_takes` lays the takes end to end, ``gap`` seconds apart, with the phones' context
classes (the viseme class of the previous and next phone, silence at take edges); the dominance of
a phone never reaches across a take's edge (``first``, ``lo_edge``, ``hi_edge``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dam.model import dominance as dm
from dam.model.modes import CLASSES
from dam.phones.arpabet import SIL, VISEME_CLASS

__all__ = ["Stack", "stack_takes", "CLASS_INDEX"]

#: viseme class -> its index in :data:`dam.model.modes.CLASSES`
CLASS_INDEX = {c: i for i, c in enumerate(CLASSES)}


@dataclass
class Stack:
    """All training takes on one time line (:func:`stack_takes`)."""

    times: np.ndarray       # (n_frames,)
    values: np.ndarray      # (n_frames, n_controls)
    starts: np.ndarray      # (n_phones,)
    durations: np.ndarray   # (n_phones,)
    labels: np.ndarray      # (n_phones,) index into phones
    first: np.ndarray       # (n_phones,) bool, first phone of its take
    lo_edge: np.ndarray     # (n_takes,)
    hi_edge: np.ndarray     # (n_takes,)
    prev_cls: np.ndarray    # (n_phones,) viseme class index of the previous phone (silence at take edges)
    next_cls: np.ndarray    # (n_phones,)
    phones: tuple           # trained phone labels
    frame_bounds: np.ndarray  # (n_takes + 1,) take b holds frames frame_bounds[b]:frame_bounds[b + 1]
    phone_bounds: np.ndarray  # (n_takes + 1,) and phones phone_bounds[b]:phone_bounds[b + 1]
    classes: np.ndarray     # (n_labels,) viseme class index of each trained phone label
    counts: np.ndarray      # (n_labels,) occurrences of each trained phone label

    def dominance(self, log_sigma, s: dict, log_alpha=None) -> dm.Dominance:
        """Dominance of every occurrence, one control: ``log_sigma`` the per-label log widths, (n_labels,),
        or (2 n_labels,) with the widths before the centres, then after (a DAM with ``asymmetric``);
        ``log_alpha (n_labels,)`` the log-magnitudes (default 0)."""
        n = len(self.phones)
        sigma = np.exp(np.asarray(log_sigma, dtype=np.float64))
        before, after = sigma[:n], (sigma[n:] if len(sigma) == 2 * n else None)
        return dm.dominance(self.times, self.starts, self.durations, before[self.labels][:, None], eps=s["eps"],
                            delta=s["delta"], centre=s["centre"], exponent=s["exponent"], cutoff=s["cutoff"],
                            first=self.first, lo_edge=self.lo_edge, hi_edge=self.hi_edge,
                            log_magnitude=None if log_alpha is None else np.asarray(log_alpha)[self.labels][:, None],
                            timebase=s["timebase"], sigma_after=None if after is None else after[self.labels][:, None])


def stack_takes(alignments, curves, gap: float = 1.0) -> Stack:
    """All takes on one time line, ``gap`` seconds apart; the sequence edges keep them from mixing."""
    labels_all = sorted({p for a in alignments for p in a.labels})
    index = {p: i for i, p in enumerate(labels_all)}
    sil = CLASS_INDEX[VISEME_CLASS[SIL]]
    times, values, starts, durs, labels, first, lo_e, hi_e, prev, nxt = ([] for _ in range(10))
    offset = 0.0
    for c, a in zip(curves, alignments):
        shift = offset - min(c.start, a.phones[0].start)
        times.append(c.times + shift)
        values.append(c.values)
        starts.append(a.starts + shift)
        durs.append(a.durations)
        labels.append([index[p] for p in a.labels])
        first.append(np.arange(len(a)) == 0)
        cls = [CLASS_INDEX[VISEME_CLASS[p]] for p in a.labels]
        prev.append([sil] + cls[:-1])
        nxt.append(cls[1:] + [sil])
        end = max(c.start + (c.n_frames - 1) / c.fps, a.end) + shift
        lo_e.append(offset)
        hi_e.append(end)
        offset = end + gap
    cat = np.concatenate
    labels = cat(labels).astype(np.int64)
    return Stack(cat(times), np.vstack(values), cat(starts), cat(durs), labels,
                  cat(first), np.array(lo_e), np.array(hi_e), cat(prev).astype(np.int64),
                  cat(nxt).astype(np.int64), tuple(labels_all), np.r_[0, np.cumsum([len(t) for t in times])],
                  np.r_[0, np.cumsum([len(a) for a in alignments])],
                  np.array([CLASS_INDEX[VISEME_CLASS[p]] for p in labels_all], dtype=np.int64),
                  np.bincount(labels, minlength=len(labels_all)))
